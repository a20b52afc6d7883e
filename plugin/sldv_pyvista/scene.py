"""Scene primitives shared by the plotter component, the renderer and the viewer.

Arrows of a fused ODS, head cones, the isometric camera direction, the text
backend and the atomic screenshot. Inputs are checked here with numpy (the
plugin uses only public ``sldv_core`` names).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv

from sldv_core import (  # noqa: F401 (Pose: doctests)
    Campaign,
    InputError,
    NonFiniteError,
    Placement,
    Pose,
    PoseResult,
    ShapeMismatchError,
    TriangleMesh,
    atomic_file,
)
from sldv_core.validation import as_points

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "add_notes",
    "head_entries",
    "pose_of",
    "AXIS_COLORS",
    "ELLIPSOID_COLOR",
    "NOT_FUSED_COLOR",
    "TARGET_COLOR",
    "to_pyvista",
    "ods_arrows",
    "pose_glyphs",
    "camera_direction",
    "screenshot",
    "prefer_egl_without_display",
    "plain_text_backend",
    "write_text_atomic",
    "SCALAR_NAME",
    "MESH_COLOR",
    "HEAD_COLOR",
    "LINE_COLOR",
    "TEXT_COLOR",
    "WARNING_COLOR",
    "HIDDEN_COLOR",
    "GRAZING_COLOR",
    "ISO_ELEVATION_DEG",
]

#: Name of the arrow colour array, shown as the scalar bar's title.
SCALAR_NAME = "|v| (mm/s)"

MESH_COLOR = (0.83, 0.83, 0.83)  # light grey: unsaturated, so arrows are the only colour in the middle
HEAD_COLOR = (0.25, 0.25, 0.25)
LINE_COLOR = (0.45, 0.45, 0.45)
TEXT_COLOR = "black"
WARNING_COLOR = (0.90, 0.10, 0.10)  # outliers, hidden lines of sight: saturated red
HIDDEN_COLOR = (0.90, 0.10, 0.10)
GRAZING_COLOR = (1.00, 0.55, 0.00)
# Elevation of a true isometric view: atan(1 / sqrt(2)).
ISO_ELEVATION_DEG = math.degrees(math.atan(1.0 / math.sqrt(2.0)))


def _as_vector(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric: {exc}") from None
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise InputError(f"{name} must be 3 finite numbers (mm); got {np.asarray(value).tolist()!r}")
    return arr


def _positive(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise InputError(f"{name} must be positive and finite; got {value!r}")
    return x


def to_pyvista(mesh: TriangleMesh) -> pv.PolyData:
    """A :class:`sldv_core.TriangleMesh` as a triangle :class:`pyvista.PolyData` (same vertices, mm).

    VTK's flat face array prefixes every cell with its vertex count, so each
    triangle ``(a, b, c)`` becomes ``3, a, b, c``.

    Parameters
    ----------
    mesh : TriangleMesh
        The core mesh, mm.

    Returns
    -------
    pyvista.PolyData
        Its vertices, in order, and its triangles.

    Raises
    ------
    InputError
        ``mesh`` is not a ``TriangleMesh``.

    Examples
    --------
    >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> poly = to_pyvista(m)
    >>> poly.n_points, poly.n_cells, poly.faces.tolist()
    (3, 1, [3, 0, 1, 2])
    """
    if not isinstance(mesh, TriangleMesh):
        raise InputError(f"mesh must be a sldv_core.TriangleMesh; got {type(mesh).__name__}")
    faces = np.hstack([np.full((mesh.n_faces, 1), 3, dtype=np.int64), mesh.faces]).ravel()
    return pv.PolyData(np.array(mesh.vertices, dtype=float), faces)


def _velocity(velocity, n: int) -> np.ndarray:
    """(n, 3) complex array; NaN allowed (points not fused), other bad input rejected."""
    try:
        vel = np.asarray(velocity, dtype=complex)
    except (TypeError, ValueError) as exc:
        raise InputError(f"velocity must be numeric (mm/s): {exc}") from None
    if vel.ndim == 3 and vel.shape[2] == 1:  # one frequency line of a fusion result
        vel = vel[:, :, 0]
    if vel.shape != (n, 3):
        raise ShapeMismatchError(f"velocity must have shape (n_points, 3) = ({n}, 3); got {vel.shape}")
    return vel


def ods_arrows(
    points: ArrayLike,
    velocity: ArrayLike,
    *,
    phase_deg: float = 0.0,
    scale: float | None = None,
    reference_mm: float | None = None,
) -> tuple[pv.PolyData, float, int]:
    """Arrow glyphs of ``Re(velocity * exp(i phase))`` at the points.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Measurement points, structure frame mm.
    velocity : array_like, shape (n, 3)
        Complex velocity amplitudes (mm/s); rows with NaN are skipped.
    phase_deg : float
        Phase of the snapshot, degrees.
    scale : float, optional
        Arrow length per velocity, mm per (mm/s). Default: the longest arrow is
        20 % of ``reference_mm``.
    reference_mm : float, optional
        Size of the scene (the structure's diagonal); default: the points'
        bounding-box diagonal (or 100 mm for a single point).

    Returns
    -------
    arrows : pyvista.PolyData
        The glyphs, with the point array :data:`SCALAR_NAME` (arrow length in
        mm/s); empty when no point has a finite velocity.
    scale : float
        The scale used, mm per (mm/s).
    n_drawn : int
        Points with a finite velocity.

    Examples
    --------
    >>> arrows, s, n = ods_arrows([[0, 0, 0], [10, 0, 0]], [[0, 0, 1j], [np.nan, 0, 0]], phase_deg=90)
    >>> n, round(s, 6), round(float(arrows[SCALAR_NAME].max()), 6)
    (1, 2.0, 1.0)
    """
    pts = as_points(points, "points")
    vel = _velocity(velocity, len(pts))
    snap = (vel * np.exp(1j * math.radians(float(phase_deg)))).real
    ok = np.isfinite(snap).all(axis=1)
    snap, at = snap[ok], pts[ok]
    mag = np.linalg.norm(snap, axis=1)
    if reference_mm is None:
        span = float(np.linalg.norm(np.ptp(pts, axis=0))) if len(pts) > 1 else 0.0
        reference_mm = span if span > 0 else 100.0
    vmax = float(mag.max()) if mag.size else 0.0
    if scale is None:
        scale = 0.2 * reference_mm / vmax if vmax > 0 else 1.0
    elif not (np.isfinite(scale) and scale > 0):
        raise InputError(f"scale must be a positive number (mm per mm/s); got {scale!r}")
    if not ok.any():
        return pv.PolyData(), float(scale), 0
    cloud = pv.PolyData(at)
    cloud["vectors"] = snap
    cloud[SCALAR_NAME] = mag
    # Arrow length = |v| * scale; zero velocity gives a zero-size (invisible) glyph.
    arrows = cloud.glyph(
        orient="vectors",
        scale=SCALAR_NAME,
        factor=float(scale),
        geom=pv.Arrow(tip_length=0.3, tip_radius=0.09, shaft_radius=0.03),
    )
    return arrows, float(scale), int(ok.sum())


def pose_glyphs(heads: Sequence[Pose], target_mm: ArrayLike, *, size_mm: float) -> tuple[pv.PolyData, pv.PolyData]:
    """A cone at each head origin pointing at ``target_mm``, and the lines of sight.

    Parameters
    ----------
    heads : list of sldv_core.Pose
        Head poses (head to structure); the origin is ``pose.translation`` (mm).
    target_mm : array_like, shape (3,)
        Where the lines of sight end (the structure's centre).
    size_mm : float
        Cone height, mm.

    Returns
    -------
    cones : pyvista.PolyData
        One cone per head, at its origin.
    lines : pyvista.PolyData
        One line per head, from its origin to ``target_mm``.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> cones, lines = pose_glyphs([Pose(Rotation.identity(), [0, 0, 1000.0])], [0, 0, 0], size_mm=50)
    >>> lines.n_cells, round(float(cones.bounds[5]), 3)
    (1, 1025.0)
    """
    target = _as_vector(target_mm, "target_mm")
    size = _positive(size_mm, "size_mm")
    cones, lines = [], []
    for k, head in enumerate(heads):
        if not hasattr(head, "translation"):
            raise InputError(f"heads[{k}] must be a sldv_core.Pose; got {type(head).__name__}")
        origin = _as_vector(head.translation, f"heads[{k}].translation")
        d = target - origin
        if np.linalg.norm(d) == 0:
            raise InputError(f"heads[{k}] stands at the structure centre")
        cones.append(pv.Cone(center=origin, direction=d, height=size, radius=0.35 * size, resolution=24))
        lines.append(pv.Line(origin, target))
    if not cones:
        return pv.PolyData(), pv.PolyData()
    return pv.merge(cones), pv.merge(lines)


def camera_direction(centre_mm: ArrayLike, heads: Sequence[Pose] | None = None) -> np.ndarray:
    """Unit vector from the scene centre toward the camera: isometric, from the heads' side.

    The azimuth is that of the mean direction toward the heads; when the heads
    stand all around (their mean is nearly vertical) or there are none, the
    classic isometric azimuth (+x, -y). The elevation is the isometric 35.26
    degrees.

    Parameters
    ----------
    centre_mm : array_like, shape (3,)
        The scene centre, mm.
    heads : list of sldv_core.Pose, optional
        The head poses (their translations are what counts).

    Returns
    -------
    numpy.ndarray
        The unit vector, shape (3,).

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> camera_direction([0, 0, 0], [Pose(Rotation.identity(), [-1000.0, 0, 500])]).round(3).tolist()
    [-0.816, 0.0, 0.577]
    """
    centre = _as_vector(centre_mm, "centre_mm")
    azimuth = math.radians(-45.0)
    if heads:
        u = np.array([np.asarray(h.translation, float) - centre for h in heads])
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        mean = u.mean(axis=0)
        if math.hypot(mean[0], mean[1]) > 0.15:
            azimuth = math.atan2(mean[1], mean[0])
    el = math.radians(ISO_ELEVATION_DEG)
    return np.array([math.cos(el) * math.cos(azimuth), math.cos(el) * math.sin(azimuth), math.sin(el)])


def prefer_egl_without_display() -> None:
    """Without an X display, ask VTK for its EGL window directly.

    VTK would try X first and print "bad X server connection" before falling
    back; the variable is read when the render window is created.
    """
    if os.name == "posix" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def plain_text_backend():
    """Have VTK draw text with plain FreeType; returns the function that restores the previous backend.

    VTK 9.7's default backend sends text containing "|" to its matplotlib
    math-text renderer, which lays "|" out as a table column separator: the
    label "|v| (mm/s)" would lose its bars.
    """
    import vtkmodules.vtkRenderingFreeType  # noqa: F401  (registers the text renderer)
    from vtkmodules.vtkRenderingCore import vtkTextRenderer

    renderer = vtkTextRenderer.GetInstance()
    if renderer is None:
        return lambda: None
    before = renderer.GetDefaultBackend()
    renderer.SetDefaultBackend(renderer.FreeType)
    return lambda: renderer.SetDefaultBackend(before)


def screenshot(plotter, path, *, suffix: str = ".png") -> Path:
    """Write the plotter's picture to ``path`` atomically (:func:`sldv_core.atomic_file`)."""
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise InputError(f"the picture is written as {suffix[1:].upper()}; the path must end in {suffix}: {path}")
    with atomic_file(path, suffix=suffix) as tmp:
        plotter.screenshot(str(tmp))
    return path


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`sldv_core.atomic_file`)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a directory; give a file name")
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


#: Head frame axes x, y, z.
AXIS_COLORS = ("red", "green", "blue")


ELLIPSOID_COLOR = (1.0, 0.6, 0.0)


NOT_FUSED_COLOR = (0.0, 0.0, 0.0)


TARGET_COLOR = (0.0, 0.45, 0.85)


def head_entries(placements) -> list[tuple[str, object]]:
    """``(label, pose-or-placement)`` pairs from a campaign, a dict of placements or a list.

    Entries without a pose (placements not registered yet) are left out.
    """
    if isinstance(placements, Campaign):
        placements = placements.placements
    if isinstance(placements, dict):
        items = list(placements.items())
    elif isinstance(placements, (Pose, PoseResult, Placement)):
        items = [("head", placements)]
    else:
        try:
            seq = list(placements)
        except TypeError:
            raise InputError(
                f"placements must be a Campaign, a dict or a list; got {type(placements).__name__}"
            ) from None
        items = [(getattr(p, "placement_id", f"H{k + 1}"), p) for k, p in enumerate(seq)]
    out = []
    for label, item in items:
        pose = item.pose if isinstance(item, Placement) else item
        if pose is None:
            continue
        if not hasattr(pose, "rotation") or not hasattr(pose, "translation"):
            raise InputError(f"placement {label!r} must be a Placement, Pose or PoseResult; got {type(item).__name__}")
        out.append((str(label), item))
    return out


def pose_of(item):
    """The pose of a head entry: a Placement's pose, or the Pose or PoseResult itself."""
    return item.pose if isinstance(item, Placement) else item


def add_notes(plotter, notes, *, font_size: int = 9) -> None:
    """What the shown result rests on (:attr:`sldv_core.FusionResult.notes`), in red along the lower edge.

    Nothing is drawn (and an earlier text is removed) when there are no notes.
    """
    plotter.remove_actor("sldv notes", render=False)
    if notes:
        text = "\n".join(f"note: {n}" for n in notes)
        plotter.add_text(text, position="lower_edge", font_size=font_size, color=WARNING_COLOR, name="sldv notes")
