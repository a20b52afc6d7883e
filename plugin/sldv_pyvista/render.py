"""Off-screen PyVista pictures of a fused 3D operational deflection shape (ODS).

The renderer registered for ``sldv`` under the entry-point group
``sldv.renderers`` (name ``pyvista``): :func:`render_ods` draws the structure
mesh in light grey, one arrow per measurement point for the real part of the
complex velocity at a chosen phase (coloured by its length in mm/s), the
scanner head placements with their lines of sight, and writes a PNG.

This module imports sldv_core; sldv_core never imports it (it finds
:func:`render_ods` through the entry point), so the core stays free of VTK.
Off-screen rendering needs no display: VTK 9.4+ falls back to EGL or OSMesa.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pyvista as pv

from sldv_core import validation as v
from sldv_core.exceptions import InputError, ShapeMismatchError
from sldv_core.mesh import TriangleMesh
from sldv_core.pose import Pose

__all__ = ["render_ods", "to_pyvista", "ods_arrows", "pose_glyphs", "camera_direction", "SCALAR_NAME"]

#: Name of the arrow colour array, shown as the scalar bar's title.
SCALAR_NAME = "|v| (mm/s)"

_MESH_COLOR = (0.83, 0.83, 0.83)  # light grey: unsaturated, so arrows are the only colour in the middle
_HEAD_COLOR = (0.25, 0.25, 0.25)
_LINE_COLOR = (0.45, 0.45, 0.45)
_TEXT_COLOR = "black"
# Elevation of a true isometric view: atan(1 / sqrt(2)).
_ISO_ELEVATION_DEG = math.degrees(math.atan(1.0 / math.sqrt(2.0)))


def to_pyvista(mesh: TriangleMesh) -> pv.PolyData:
    """A :class:`sldv_core.TriangleMesh` as a triangle :class:`pyvista.PolyData` (same vertices, mm).

    VTK's flat face array prefixes every cell with its vertex count, so each
    triangle ``(a, b, c)`` becomes ``3, a, b, c``.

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


def ods_arrows(points, velocity, *, phase_deg: float = 0.0, scale: float | None = None,
               reference_mm: float | None = None) -> tuple[pv.PolyData, float, int]:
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
    pts = v.as_points(points, "points")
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
    arrows = cloud.glyph(orient="vectors", scale=SCALAR_NAME, factor=float(scale),
                         geom=pv.Arrow(tip_length=0.3, tip_radius=0.09, shaft_radius=0.03))
    return arrows, float(scale), int(ok.sum())


def pose_glyphs(heads, target_mm, *, size_mm: float) -> tuple[pv.PolyData, pv.PolyData]:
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
    cones, lines : pyvista.PolyData

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> cones, lines = pose_glyphs([Pose(Rotation.identity(), [0, 0, 1000.0])], [0, 0, 0], size_mm=50)
    >>> lines.n_cells, round(float(cones.bounds[5]), 3)
    (1, 1025.0)
    """
    target = v.as_array(target_mm, "target_mm")
    size = v.positive(size_mm, "size_mm")
    cones, lines = [], []
    for k, head in enumerate(heads):
        if not hasattr(head, "translation"):
            raise InputError(f"heads[{k}] must be a sldv_core.Pose; got {type(head).__name__}")
        origin = v.as_array(head.translation, f"heads[{k}].translation")
        d = target - origin
        if np.linalg.norm(d) == 0:
            raise InputError(f"heads[{k}] stands at the structure centre")
        cones.append(pv.Cone(center=origin, direction=d, height=size, radius=0.35 * size, resolution=24))
        lines.append(pv.Line(origin, target))
    if not cones:
        return pv.PolyData(), pv.PolyData()
    return pv.merge(cones), pv.merge(lines)


def camera_direction(centre_mm, heads=None) -> np.ndarray:
    """Unit vector from the scene centre toward the camera: isometric, from the heads' side.

    The azimuth is that of the mean direction toward the heads; when the heads
    stand all around (their mean is nearly vertical) or there are none, the
    classic isometric azimuth (+x, -y). The elevation is the isometric 35.26
    degrees.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> camera_direction([0, 0, 0], [Pose(Rotation.identity(), [-1000.0, 0, 500])]).round(3).tolist()
    [-0.816, 0.0, 0.577]
    """
    centre = v.as_array(centre_mm, "centre_mm")
    azimuth = math.radians(-45.0)
    if heads:
        u = np.array([np.asarray(h.translation, float) - centre for h in heads])
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        mean = u.mean(axis=0)
        if math.hypot(mean[0], mean[1]) > 0.15:
            azimuth = math.atan2(mean[1], mean[0])
    el = math.radians(_ISO_ELEVATION_DEG)
    return np.array([math.cos(el) * math.cos(azimuth), math.cos(el) * math.sin(azimuth), math.sin(el)])


def _prefer_egl_without_display() -> None:
    """Without an X display, ask VTK for its EGL window directly.

    VTK would try X first and print "bad X server connection" before falling
    back; the variable is read when the render window is created.
    """
    if os.name == "posix" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _plain_text_backend():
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


def _overview_inset(plotter, poly, cones, lines, heads, labels, centre, direction) -> pv.Renderer:
    """Lower-left inset: the whole rig (structure, heads, lines of sight) at true scale.

    The heads stand metres away from a structure of a few hundred mm, so the
    main view is framed on the structure and this inset shows where they are.
    The caller keeps the returned renderer until the screenshot: pyvista
    empties a Renderer when its Python object is collected.
    """
    inset = pv.Renderer(plotter, border=True, border_color=(0.6, 0.6, 0.6), border_width=1.0)
    inset.SetViewport(0.0, 0.0, 0.27, 0.36)
    inset.set_background("white")
    plotter.ren_win.AddRenderer(inset)
    parts = [(cones, _HEAD_COLOR, {}), (lines, _LINE_COLOR, {"line_width": 1})]
    if poly is not None:
        parts.insert(0, (poly, _MESH_COLOR, {}))
    for data, color, style in parts:
        mapper = pv.DataSetMapper(data)
        mapper.scalar_visibility = False  # pv.Line carries a "Distance" array: plain colours, not a colormap
        actor = pv.Actor(mapper=mapper)
        actor.prop.color = color
        for key, value in style.items():
            setattr(actor.prop, key, value)
        inset.add_actor(actor, render=False)
    if labels is not None:
        for head, text in zip(heads, labels):
            label = pv.Label(text, position=np.asarray(head.translation, float), size=14)
            label.prop.color = _TEXT_COLOR
            label.prop.justification_vertical = "bottom"
            inset.add_actor(label, render=False, name=f"label {text}")
    extent = max(float(np.linalg.norm(np.asarray(h.translation, float) - centre)) for h in heads)
    inset.camera_position = [tuple(centre + direction * 10.0 * extent), tuple(centre), (0.0, 0.0, 1.0)]
    inset.reset_camera(render=False)
    inset.camera.zoom(1.15)
    return inset


def render_ods(path, *, mesh, points, velocity, frequency_hz=None, heads=None, phase_deg: float = 0.0,
               scale: float | None = None, window_size=(1280, 800), title: str | None = None,
               head_labels=None) -> Path:
    """Render a 3D ODS off-screen to a PNG file.

    Parameters
    ----------
    path : str or Path
        PNG file to write (atomically: a temporary file then a rename).
    mesh : sldv_core.TriangleMesh or None
        Structure geometry (mm), drawn undeformed in light grey.
    points : array_like, shape (n, 3)
        Measurement points, structure frame mm.
    velocity : array_like, shape (n, 3) (or (n, 3, 1))
        Complex velocity amplitudes (mm/s), e.g. ``FusionResult.velocity``;
        rows with NaN (not fused) are skipped. Real input is taken as is.
    frequency_hz : float, optional
        Shown in the default title.
    heads : list of sldv_core.Pose, optional
        Head placements, drawn in an overview inset (lower left, whole rig to
        scale): a dark cone at each head origin pointing at the structure
        centre and a thin line of sight. The main view stays framed on the
        structure and its arrows (heads usually stand metres away); its camera
        looks from the heads' side (see :func:`camera_direction`).
    phase_deg : float
        The arrows show ``Re(velocity * exp(i phase))``, degrees.
    scale : float, optional
        Arrow length per velocity, mm per (mm/s); default: the longest arrow
        is 20 % of the structure's diagonal.
    window_size : (int, int)
        Image width and height, pixels.
    title : str, optional
        Default: the frequency and phase.
    head_labels : list of str, optional
        Names written next to the heads (e.g. placement ids).

    Returns
    -------
    pathlib.Path
        The PNG written.

    Examples
    --------
    >>> import tempfile
    >>> m = TriangleMesh([[0, 0, 0], [100, 0, 0], [0, 100, 0]], [[0, 1, 2]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     out = render_ods(Path(d) / "ods.png", mesh=m, points=[[30, 30, 0]], velocity=[[0, 0, 5 + 1j]],
    ...                      frequency_hz=50.0, window_size=(320, 200))
    ...     out.name, pv.read(out).dimensions[:2]
    ('ods.png', (320, 200))
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"render_ods writes PNG; the path must end in .png: {path}")
    pts = v.as_points(points, "points")
    try:
        width, height = (int(x) for x in window_size)
    except (TypeError, ValueError):
        raise InputError(f"window_size must be (width, height) in pixels; got {window_size!r}") from None
    if width < 16 or height < 16:
        raise InputError(f"window_size must be at least 16 x 16 pixels; got {window_size!r}")
    heads = list(heads) if heads is not None else []
    for k, head in enumerate(heads):
        if not hasattr(head, "translation"):
            raise InputError(f"heads[{k}] must be a sldv_core.Pose; got {type(head).__name__}")
    poly = to_pyvista(mesh) if mesh is not None else None

    # The scene's size: the structure (or the points) sets arrow and head sizes.
    box = mesh.bounds() if mesh is not None else np.stack([pts.min(axis=0), pts.max(axis=0)])
    diag = float(np.linalg.norm(box[1] - box[0])) or 100.0
    centre = box.mean(axis=0)
    arrows, _, n_drawn = ods_arrows(pts, velocity, phase_deg=phase_deg, scale=scale, reference_mm=diag)

    _prefer_egl_without_display()
    plotter = pv.Plotter(off_screen=True, window_size=(width, height))
    inset = None  # the overview renderer; held here until the screenshot is taken
    restore_text_backend = _plain_text_backend()
    try:
        plotter.set_background("white")
        if poly is not None:
            plotter.add_mesh(poly, color=_MESH_COLOR, smooth_shading=False, show_edges=False)
        if n_drawn:
            top = float(arrows[SCALAR_NAME].max()) if arrows.n_points else 0.0
            plotter.add_mesh(arrows, scalars=SCALAR_NAME, cmap="viridis", clim=(0.0, top if top > 0 else 1.0),
                             scalar_bar_args={"title": SCALAR_NAME, "color": _TEXT_COLOR, "vertical": True,
                                              "position_x": 0.86, "position_y": 0.18, "height": 0.62,
                                              "width": 0.06, "fmt": "%.3g", "n_labels": 5,
                                              "title_font_size": 16, "label_font_size": 14})
        scene_box = np.stack([box[0], box[1]])
        if arrows.n_points:
            b = np.asarray(arrows.bounds).reshape(3, 2).T
            scene_box = np.stack([np.minimum(box[0], b[0]), np.maximum(box[1], b[1])])
        if heads:
            far = max(float(np.linalg.norm(np.asarray(h.translation, float) - centre)) for h in heads)
            cones, lines = pose_glyphs(heads, centre, size_mm=0.05 * max(diag, far))
            # The main view is framed on the structure; the inset shows the heads and lines of sight.
            labels = None
            if head_labels is not None:
                labels = [str(s) for s in head_labels]
                if len(labels) != len(heads):
                    raise ShapeMismatchError(f"head_labels has {len(labels)} names for {len(heads)} heads")
            inset = _overview_inset(plotter, poly, cones, lines, heads, labels, centre, camera_direction(centre, heads))
        if title is None:
            at = f" at {float(frequency_hz):g} Hz" if frequency_hz is not None else ""
            title = f"ODS{at}: real part at phase {float(phase_deg):g} deg ({n_drawn} of {len(pts)} points)"
        # About 1.2 font-size units of pixels per character: shrink long titles to fit the width.
        font_size = max(6, min(12, int(0.95 * width / (1.2 * max(len(title), 1)))))
        plotter.add_text(title, position="upper_edge", font_size=font_size, color=_TEXT_COLOR)
        # Fixed camera: isometric from the heads' side, z up, fitted to the structure and its arrows.
        direction = camera_direction(centre, heads)
        plotter.camera_position = [tuple(centre + direction * 10.0 * diag), tuple(centre), (0.0, 0.0, 1.0)]
        plotter.reset_camera(bounds=scene_box.T.ravel().tolist())
        plotter.camera.zoom(1.15)  # reset_camera fits the bounding sphere: leaves wide margins
        path.parent.mkdir(parents=True, exist_ok=True)
        # Atomic write: screenshot to a temporary PNG beside the target, then rename over it.
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
        os.close(fd)
        try:
            plotter.screenshot(tmp)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    finally:
        plotter.close()
        del inset
        restore_text_backend()
    return path
