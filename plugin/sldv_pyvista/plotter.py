"""The ``plotter.sldv`` component: structure, heads, lines of sight, targets, the ODS and its animation.

Registered through pyvista's ``pyvista.plotter_components`` entry point
(name ``sldv``, value this module's path): pyvista imports this module the
first time a plotter's ``.sldv`` is looked up. Every picture sldv draws with
PyVista (``sldv demo``, ``sldv render``, ``sldv view``) goes through here.

:class:`SLDVPlotter` holds the scene (the structure, which sets the sizes and is what
clicks pick) and composes the parts that draw on it: :mod:`sldv_pyvista.rig_view`
(heads, lines of sight, targets), :mod:`sldv_pyvista.ods_view` (the ODS, its phase and
animation), :mod:`sldv_pyvista.plan_view`, :mod:`sldv_pyvista.overview` and
:mod:`sldv_pyvista.registration`.
"""

from __future__ import annotations

from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv

from sldv_core import Campaign, InputError, PoseResult, TargetSet, TriangleMesh

from . import accessor as _accessor  # noqa: F401  (registers mesh.sldv, used for the warped surface)
from .antialiasing import DEFAULT_ANTI_ALIASING, anti_aliasing_of, set_anti_aliasing
from .ods_view import ODSLayer
from .overview import draw_overview
from .plan_view import draw_plan
from .rig_view import draw_heads, draw_lines_of_sight, draw_targets
from .scene import (
    AXIS_COLORS,
    ELLIPSOID_COLOR,
    MESH_COLOR,
    NOT_FUSED_COLOR,
    camera_direction,
    head_entries,
    plain_text_backend,
    pose_of,
    screenshot,
    to_pyvista,
)

if TYPE_CHECKING:
    from sldv_core import Scanner

    from .registration import Registration

__all__ = ["SLDVPlotter", "head_entries", "AXIS_COLORS", "ELLIPSOID_COLOR", "NOT_FUSED_COLOR"]


@pv.register_plotter_component("sldv")
class SLDVPlotter:
    """The ``plotter.sldv`` of a PyVista plotter: ``plotter.sldv.add_structure(mesh)`` and friends.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter whose ``.sldv`` this is (pyvista makes it on first use).

    Examples
    --------
    >>> from sldv_core.sim import plate_mesh
    >>> p = pv.Plotter(off_screen=True, window_size=(64, 48))
    >>> _ = p.sldv.add_structure(plate_mesh(nx=2, ny=2, clamp_mm=None))
    >>> round(p.sldv.size_mm, 1)
    360.6
    >>> p.close()
    """

    def __init__(self, plotter: pv.Plotter) -> None:
        self.plotter = plotter
        self.structure: pv.PolyData | None = None
        self.node_ids: np.ndarray | None = None
        self.registration: Registration | None = None
        self._ods_layer = ODSLayer(self)
        self._overview = None
        self._restore_text = plain_text_backend()
        set_anti_aliasing(plotter, DEFAULT_ANTI_ALIASING)  # FXAA: a fraction of MSAA's cost on llvmpipe

    def __plotter_close__(self) -> None:
        if self.registration is not None:
            self.registration.detach()
        self._overview = None
        self._restore_text()

    @property
    def anti_aliasing(self) -> str:
        """The plotter's anti-aliasing: ``"fxaa"`` (set when ``plotter.sldv`` is first used), ``"msaa"`` or ``"none"``.

        Set it to change it, also after the first frame (:mod:`sldv_pyvista.antialiasing`).
        """
        return anti_aliasing_of(self.plotter)

    @anti_aliasing.setter
    def anti_aliasing(self, kind: str) -> None:
        set_anti_aliasing(self.plotter, kind)

    # ---------------------------------------------------------------- scene size
    @property
    def ods(self) -> dict | None:
        """The ODS drawn by :meth:`add_ods` (points, velocity, scale, phase, style, ``mesh``...), or None.

        ``mesh`` is the warped surface, or for arrows the glyphs' points with their vectors (the arrows
        themselves are instanced on the GPU; :meth:`ods_geometry` builds them).
        """
        return self._ods_layer.state

    @property
    def size_mm(self) -> float:
        """The structure's diagonal (or the ODS points'), mm; 100 when nothing is drawn yet."""
        if self.structure is not None and self.structure.n_points:
            return float(self.structure.length) or 100.0
        if self.ods is not None and len(self.ods["points"]) > 1:
            return float(np.linalg.norm(np.ptp(self.ods["points"], axis=0))) or 100.0
        return 100.0

    @property
    def centre_mm(self) -> np.ndarray:
        """The centre of the structure's bounds (or the ODS points' mean), mm; the origin when nothing is drawn."""
        if self.structure is not None and self.structure.n_points:
            return np.asarray(self.structure.center, dtype=float)
        if self.ods is not None:
            return self.ods["points"].mean(axis=0)
        return np.zeros(3)

    # ---------------------------------------------------------------- structure
    def add_structure(
        self,
        mesh: Any,
        *,
        color: Any = MESH_COLOR,
        opacity: float = 1.0,
        show_edges: bool = False,
        node_ids: Any = None,
        name: str = "sldv structure",
        **kwargs: Any,
    ) -> pv.Actor:
        """Draw the structure; it becomes the surface that clicks pick and that sets sizes.

        Parameters
        ----------
        mesh : TriangleMesh, pyvista.DataSet, Campaign or Geometry
            A core mesh, a PyVista data set (its outer surface), a campaign (its embedded
            mesh) or a geometry with ``mesh``, ``nodes``, ``node_ids`` and ``lines``
            (:func:`sldv_core.read_geometry`; its node ids are kept for snapping).
        color : color_like, optional
            The surface colour.
        opacity : float, default 1.0
            The surface opacity.
        show_edges : bool, default False
            Draw the mesh edges.
        node_ids : array_like, optional
            One id per point, for registration's snapping (default: the geometry's, or
            the point array ``node_id``).
        name : str, default "sldv structure"
            The actor's name (drawing again under it replaces it).
        **kwargs : dict, optional
            Passed on to ``pyvista.Plotter.add_mesh``.

        Returns
        -------
        pyvista.Actor
            The structure's actor.

        Raises
        ------
        InputError
            A campaign without a mesh, a mesh with no points, or another type.
        """
        if isinstance(mesh, Campaign):
            if mesh.mesh is None:
                raise InputError("the campaign has no embedded mesh to draw")
            mesh = mesh.mesh
        if hasattr(mesh, "node_ids") and hasattr(mesh, "nodes"):
            from .geometry import geometry_polydata

            node_ids = mesh.node_ids if node_ids is None else node_ids
            mesh = geometry_polydata(mesh)
        if isinstance(mesh, TriangleMesh):
            poly = to_pyvista(mesh)
        elif isinstance(mesh, pv.DataSet):
            poly = mesh if isinstance(mesh, pv.PolyData) else mesh.extract_surface()
        else:
            raise InputError(
                f"add_structure takes a TriangleMesh, a PyVista mesh, a Campaign or a Geometry; got "
                f"{type(mesh).__name__}"
            )
        if poly.n_points == 0:
            raise InputError("the structure mesh has no points")
        if node_ids is None and "node_id" in poly.point_data:
            node_ids = poly.point_data["node_id"]
        self.structure = poly
        self.node_ids = None if node_ids is None else np.asarray(node_ids)
        return self.plotter.add_mesh(
            poly,
            color=color,
            opacity=opacity,
            show_edges=show_edges,
            name=name,
            smooth_shading=False,
            pickable=True,
            **kwargs,
        )

    def core_mesh(self) -> TriangleMesh | None:
        """The drawn structure as a core ``TriangleMesh`` (for aiming), or None without faces.

        Returns
        -------
        TriangleMesh or None
            Its triangles, or None when nothing is drawn or the structure has no faces.
        """
        if self.structure is None or self.structure.n_cells == 0:
            return None
        try:
            return self.structure.sldv.to_core()
        except InputError:
            return None

    # ---------------------------------------------------------------- the rig
    def add_heads(
        self,
        placements: Any,
        *,
        size_mm: float | None = None,
        labels: bool = True,
        confidence: float = 0.95,
        exaggeration: float | None = None,
        legend: bool = True,
        prefix: str = "sldv head",
    ) -> dict:
        """Head glyphs (box and frame axes x red, y green, z blue), labels and position ellipsoids.

        Parameters
        ----------
        placements : Campaign, dict or list
            The heads: a campaign, a dict of placements, or a list of placements, poses
            or pose results. Placements without a pose are left out.
        size_mm : float, optional
            The glyph size; default 8 % of the scene (at least 10 mm).
        labels : bool, default True
            Label each head with its id.
        confidence : float, default 0.95
            The confidence level of the position ellipsoids (from the pose covariance).
        exaggeration : float, optional
            Semi-axes factor of the ellipsoids; default a 1-2-5 number making the largest
            about a third of the glyph.
        legend : bool, default True
            Write the level and the factor in the lower right corner.
        prefix : str, default "sldv head"
            The start of the actors' names.

        Returns
        -------
        dict
            ``{"labels", "size_mm", "exaggeration"}``: what was drawn.
        """
        return draw_heads(
            self,
            placements,
            size_mm=size_mm,
            labels=labels,
            confidence=confidence,
            exaggeration=exaggeration,
            legend=legend,
            prefix=prefix,
        )

    def add_lines_of_sight(
        self,
        placement: Any,
        points: Any,
        *,
        visible: Any = None,
        incidence_deg: Any = None,
        normals: Any = None,
        name: str | None = None,
        line_width: float = 1.5,
    ) -> dict:
        """Draw the lines from the head to ``points``: visible grey, hidden red, grazing orange.

        Parameters
        ----------
        placement : Placement, Pose or PoseResult
            The head. Without ``visible``, a ``Placement`` (scanner and pose) is aimed at
            the points against the drawn structure (:func:`sldv_core.aim`) to find which
            are seen.
        points : (n, 3) array_like
            The points, mm.
        visible : (n,) array_like of bool, optional
            Which lines reach their point.
        incidence_deg : (n,) array_like, optional
            The incidence angles; above 75 degrees a line is grazing.
        normals : (n, 3) array_like, optional
            Surface normals at the points, for the incidence when aiming.
        name : str, optional
            The start of the actors' names (default from the placement id).
        line_width : float, default 1.5
            The lines' width in pixels.

        Returns
        -------
        dict
            The counts ``{"visible", "hidden", "grazing"}``.

        Raises
        ------
        InputError
            ``placement`` has no pose.
        """
        return draw_lines_of_sight(
            self,
            placement,
            points,
            visible=visible,
            incidence_deg=incidence_deg,
            normals=normals,
            name=name,
            line_width=line_width,
        )

    def add_plan(
        self,
        plan: Any,
        *,
        lines: bool = True,
        point_size: float = 14.0,
        scalar_bar: bool = True,
        name: str = "sldv plan",
    ) -> dict:
        """A ``PlacementPlan``: heads, their lines of sight, points by predicted 1-sigma.

        Parameters
        ----------
        plan : PlacementPlan
            What :func:`sldv_core.plan_placements` returns.
        lines : bool, default True
            Draw each head's lines of sight to the points it sees.
        point_size : float, default 14.0
            The points' size in pixels.
        scalar_bar : bool, default True
            Show the scalar bar of the predicted 1-sigma (mm/s).
        name : str, default "sldv plan"
            The start of the actors' names.

        Returns
        -------
        dict
            ``{"heads", "covered", "not_covered", "sigma_range"}``; see
            :func:`sldv_pyvista.plan_view.draw_plan`.
        """
        return draw_plan(self, plan, lines=lines, point_size=point_size, scalar_bar=scalar_bar, name=name)

    def add_targets(
        self,
        pose_result: PoseResult,
        *,
        targets: TargetSet | None = None,
        name: str = "sldv targets",
        font_size: int = 12,
    ) -> dict:
        """Target markers labelled with their residual in mm; outliers in :data:`WARNING_COLOR`.

        Parameters
        ----------
        pose_result : PoseResult
            The fit whose targets, residuals and outliers are drawn.
        targets : TargetSet, optional
            Where to draw the markers (``targets.points``); default where the fit places
            the targets (``head_to_structure(head_points)``).
        name : str, default "sldv targets"
            The start of the actors' names.
        font_size : int, default 12
            The labels' font size.

        Returns
        -------
        dict
            ``{"n_targets", "outliers"}`` (the outliers' names).

        Raises
        ------
        InputError
            ``pose_result`` is not a ``PoseResult``.
        """
        return draw_targets(self, pose_result, targets=targets, name=name, font_size=font_size)

    # ---------------------------------------------------------------- ODS
    def add_ods(
        self,
        fusion: Any,
        points: Any = None,
        *,
        phase_deg: float = 0.0,
        scale: float | None = None,
        line: int = 0,
        style: str = "arrows",
        scalar_bar: bool = True,
        show_not_fused: bool = True,
        name: str = "sldv ods",
    ) -> dict:
        """The fused ODS: arrows coloured by |v| (scalar bar in mm/s), or the warped surface; not-fused points in black.

        Parameters
        ----------
        fusion : FusionResult, Campaign or (n, 3) array_like of complex
            The velocities: a fusion (then ``points`` are the measurement points), a
            campaign (its fusion and points) or complex velocities, mm/s.
        points : (n, 3) array_like, optional
            The measurement points, mm (a campaign's by default).
        phase_deg : float, default 0.0
            The phase of the displacement ``Re(v exp(i phase))`` drawn.
        scale : float, optional
            Millimetres of arrow per mm/s; default from the amplitude, the longest arrow 20 % of
            the structure's diagonal, so that it holds still over a cycle.
        line : int, default 0
            The frequency line of a fusion.
        style : {"arrows", "surface"}, default "arrows"
            Arrows, or the drawn structure warped (needs :meth:`add_structure`) with the
            undeformed shape as a ghost.
        scalar_bar : bool, default True
            Show the scalar bar.
        show_not_fused : bool, default True
            Draw the points not fused as black dots.
        name : str, default "sldv ods"
            The start of the actors' names.

        Returns
        -------
        dict
            ``{"scale", "n_drawn", "n_points", "n_not_fused", "style", "phase_deg"}``.

        Raises
        ------
        InputError
            An unknown style, no points, shapes that differ, nothing fused, or
            ``style="surface"`` without a structure.
        """
        return self._ods_layer.add(
            fusion,
            points,
            phase_deg=phase_deg,
            scale=scale,
            line=line,
            style=style,
            scalar_bar=scalar_bar,
            show_not_fused=show_not_fused,
            name=name,
        )

    def set_phase(self, phase_deg: float) -> None:
        """Redraw the ODS of :meth:`add_ods` at another phase (same scale and colour range).

        Parameters
        ----------
        phase_deg : float
            The phase, degrees.

        Raises
        ------
        InputError
            No ODS drawn yet.
        """
        self._ods_layer.set_phase(phase_deg)

    def animate_ods(
        self, path: str | PathLike[str], frames: int = 36, *, fps: int = 12, progress: bool | Callable = True
    ) -> Path:
        """Write one ODS cycle (``frames`` phases from 0 to 360 deg) as a GIF or MP4, with a progress bar.

        Parameters
        ----------
        path : str or PathLike
            The ``.gif`` (needs ``imageio``) or ``.mp4`` (``imageio-ffmpeg``) to write,
            atomically.
        frames : int, default 36
            The number of phases, at least 2.
        fps : int, default 12
            Frames per second.
        progress : bool or callable, default True
            A bar on stderr, none, or a callable ``(done, total)``.

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        InputError
            Another suffix, fewer than 2 frames, or no ODS drawn yet.
        """
        return self._ods_layer.animate(path, frames, fps=fps, progress=progress)

    def ods_geometry(self) -> pv.PolyData:
        """The drawn ODS as a mesh: the arrows at the current phase built on the CPU, or the warped surface.

        Returns
        -------
        pyvista.PolyData
            The arrows (point array ``|v| (mm/s)``) or the warped surface; empty with no ODS.
        """
        return self._ods_layer.geometry()

    # ---------------------------------------------------------------- views and files
    def view_isometric(self, heads: Any = None, *, points: Any = None, zoom: float = 1.15) -> None:
        """Isometric camera from the heads' side (z up), fitted to the structure and the ODS (or ``points``).

        Parameters
        ----------
        heads : Campaign, dict or list, optional
            The heads whose side the camera looks from (as for :meth:`add_heads`).
        points : (n, 3) array_like, optional
            What to fit when neither a structure nor an ODS is drawn.
        zoom : float, default 1.15
            The camera zoom after fitting.
        """
        centre, diag = self.centre_mm, self.size_mm
        if self.structure is None and self.ods is None and points is not None and len(points):
            pts = np.asarray(points, float)
            centre = pts.mean(axis=0)
            diag = float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0
        poses = [pose_of(item) for _, item in head_entries(heads)] if heads is not None else None
        direction = camera_direction(centre, poses)
        self.plotter.camera_position = [tuple(centre + direction * 10.0 * diag), tuple(centre), (0.0, 0.0, 1.0)]
        bounds = None
        boxes = [b for b in (self.structure, self._ods_layer.geometry()) if b is not None and b.n_points]
        if not boxes and points is not None and len(points):
            boxes = [pv.PolyData(np.asarray(points, float))]
        if boxes:
            lo = np.min([np.asarray(b.bounds)[0::2] for b in boxes], axis=0)
            hi = np.max([np.asarray(b.bounds)[1::2] for b in boxes], axis=0)
            bounds = np.c_[lo, hi].ravel().tolist()
        self.plotter.reset_camera(bounds=bounds)
        self.plotter.camera.zoom(zoom)

    def add_overview(
        self, heads: Any, *, labels: list[str] | None = None, viewport: tuple = (0.0, 0.0, 0.27, 0.36)
    ) -> pv.Renderer:
        """An inset (lower left by default): the whole rig to scale.

        Parameters
        ----------
        heads : Campaign, dict or list
            The heads (as for :meth:`add_heads`).
        labels : list of str, optional
            Their labels.
        viewport : tuple of 4 float, default (0.0, 0.0, 0.27, 0.36)
            The inset's viewport (xmin, ymin, xmax, ymax) in the window.

        Returns
        -------
        pyvista.Renderer
            The inset; see :func:`sldv_pyvista.overview.draw_overview`.
        """
        return draw_overview(self, heads, labels=labels, viewport=viewport)

    def screenshot(self, path: str | PathLike[str]) -> Path:
        """The current picture as a PNG, written atomically.

        Parameters
        ----------
        path : str or PathLike
            The ``.png`` to write.

        Returns
        -------
        Path
            ``path``.
        """
        return screenshot(self.plotter, path)

    # ---------------------------------------------------------------- registration
    def register(
        self,
        scanner: Scanner,
        *,
        inputs: Any = None,
        names: list[str] | None = None,
        on_change: Callable | None = None,
        **options: Any,
    ) -> Registration:
        """Interactive registration: click targets on the structure, see the pose live.

        Parameters
        ----------
        scanner : sldv_core.Scanner
            The head's scanner model.
        inputs : array_like, TargetSet, str, PathLike or callable
            Where each target's scanner inputs come from.
        names : list of str, optional
            Target names in pick order.
        on_change : callable, optional
            Called with the registration after every change.
        **options : dict, optional
            ``input_sigma``, ``snap_tolerance_mm``, ``method``.

        Returns
        -------
        Registration
            The registration (also ``plotter.sldv.registration``); see
            :class:`sldv_pyvista.registration.Registration`.
        """
        from .registration import Registration

        if self.registration is not None:
            self.registration.detach()
        self.registration = Registration(self, scanner, inputs=inputs, names=names, on_change=on_change, **options)
        return self.registration
