"""Off-screen PyVista pictures of a fused 3D operational deflection shape (ODS).

The renderer registered for ``sldv`` under the entry-point group
``sldv.renderers`` (name ``pyvista``): :func:`render_ods` draws the structure
mesh in light grey, one arrow per measurement point for the real part of the
complex velocity at a chosen phase (coloured by its length in mm/s), the
scanner head placements with their lines of sight, and writes a PNG. It is a
thin wrapper over the ``plotter.sldv`` component (:mod:`sldv_pyvista.plotter`).

This module imports sldv_core; sldv_core never imports it (it finds
:func:`render_ods` through the entry point), so the core stays free of VTK.
Off-screen rendering needs no display: VTK 9.4+ falls back to EGL or OSMesa.
"""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv

from sldv_core import InputError, ShapeMismatchError, TriangleMesh
from sldv_core.pose import Pose  # (docstring examples and hints)
from sldv_core.validation import as_points

from . import plotter as _component  # noqa: F401  (registers plotter.sldv)
from .scene import SCALAR_NAME, camera_direction, ods_arrows, pose_glyphs, prefer_egl_without_display, to_pyvista

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["render_ods", "to_pyvista", "ods_arrows", "pose_glyphs", "camera_direction", "SCALAR_NAME"]


def render_ods(
    path: str | PathLike[str],
    *,
    mesh: TriangleMesh | None,
    points: ArrayLike,
    velocity: ArrayLike,
    frequency_hz: float | None = None,
    heads: Sequence[Pose] | None = None,
    phase_deg: float = 0.0,
    scale: float | None = None,
    window_size: tuple[int, int] = (1280, 800),
    title: str | None = None,
    head_labels: Sequence[str] | None = None,
) -> Path:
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
    pts = as_points(points, "points")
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
    labels = None
    if heads and head_labels is not None:
        labels = [str(s) for s in head_labels]
        if len(labels) != len(heads):
            raise ShapeMismatchError(f"head_labels has {len(labels)} names for {len(heads)} heads")
    if mesh is not None and not isinstance(mesh, TriangleMesh):
        raise InputError(f"mesh must be a sldv_core.TriangleMesh; got {type(mesh).__name__}")
    ods_arrows(pts, velocity, phase_deg=phase_deg, scale=scale)  # checks velocity and scale before any window

    prefer_egl_without_display()
    plotter = pv.Plotter(off_screen=True, window_size=(width, height))
    try:
        plotter.set_background("white")
        scene = plotter.sldv
        if mesh is not None:
            scene.add_structure(mesh)
        vel = np.asarray(velocity, dtype=complex)
        if vel.ndim == 3 and vel.shape[2] == 1:
            vel = vel[:, :, 0]
        finite = np.isfinite(vel).all(axis=1)
        n_drawn = int(finite.sum())
        if n_drawn:
            scene.add_ods(vel, pts, phase_deg=phase_deg, scale=scale, show_not_fused=False)
        if heads:
            scene.add_overview(heads, labels=labels)
        if title is None:
            at = f" at {float(frequency_hz):g} Hz" if frequency_hz is not None else ""
            title = f"ODS{at}: real part at phase {float(phase_deg):g} deg ({n_drawn} of {len(pts)} points)"
        # About 1.2 font-size units of pixels per character: shrink long titles to fit the width.
        font_size = max(6, min(12, int(0.95 * width / (1.2 * max(len(title), 1)))))
        plotter.add_text(title, position="upper_edge", font_size=font_size, color="black")
        scene.view_isometric(heads or None, points=pts)
        scene.screenshot(path)
    finally:
        plotter.close()
    return path
