"""The ``plotter.sldv`` component: structure, heads, lines of sight, targets, the ODS and its animation.

Registered through pyvista's ``pyvista.plotter_components`` entry point
(name ``sldv``, value this module's path): pyvista imports this module the
first time a plotter's ``.sldv`` is looked up. Every picture sldv draws with
PyVista (``sldv demo``, ``sldv render``, ``sldv view``) goes through here.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pyvista as pv

from sldv_core import (
    Campaign,
    FusionResult,
    InputError,
    Placement,
    PoseResult,
    TargetSet,
    TriangleMesh,
    aim,
    atomic_file,
)
from sldv_vtk import (
    LOS_GRAZING,
    LOS_HIDDEN,
    LOS_VISIBLE,
    head_polydata,
    lines_of_sight_polydata,
    position_ellipsoid_polydata,
    velocity_line,
)

from . import accessor as _accessor  # noqa: F401  (registers mesh.sldv, used for the warped surface)
from .overview import draw_overview
from .plan_view import draw_plan
from .scene import (
    AXIS_COLORS,
    ELLIPSOID_COLOR,
    GRAZING_COLOR,
    HIDDEN_COLOR,
    LINE_COLOR,
    MESH_COLOR,
    NOT_FUSED_COLOR,
    SCALAR_NAME,
    TARGET_COLOR,
    TEXT_COLOR,
    WARNING_COLOR,
    camera_direction,
    head_entries,
    ods_arrows,
    plain_text_backend,
    pose_of,
    screenshot,
    to_pyvista,
)

__all__ = ["SLDVPlotter", "head_entries", "AXIS_COLORS", "ELLIPSOID_COLOR", "NOT_FUSED_COLOR"]


def _nice_factor(x: float) -> float:
    """The 1-2-5 number at or below ``x`` (at least 1): a readable exaggeration factor."""
    if not np.isfinite(x) or x <= 1:
        return 1.0
    e = 10 ** math.floor(math.log10(x))
    return float(max(m * e for m in (1, 2, 5) if m * e <= x))


@pv.register_plotter_component("sldv")
class SLDVPlotter:
    """sldv scenes on a PyVista plotter: ``plotter.sldv.add_structure(mesh)`` and friends.

    Examples
    --------
    >>> from sldv_core.sim import plate_mesh
    >>> p = pv.Plotter(off_screen=True, window_size=(64, 48))
    >>> _ = p.sldv.add_structure(plate_mesh(nx=2, ny=2, clamp_mm=None))
    >>> round(p.sldv.size_mm, 1)
    360.6
    >>> p.close()
    """

    def __init__(self, plotter):
        self.plotter = plotter
        self.structure: pv.PolyData | None = None
        self.node_ids: np.ndarray | None = None
        self.ods: dict | None = None
        self.registration = None
        self._overview = None
        self._restore_text = plain_text_backend()

    def __plotter_close__(self):
        if self.registration is not None:
            self.registration.detach()
        self._overview = None
        self._restore_text()

    # ---------------------------------------------------------------- scene size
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
        if self.structure is not None and self.structure.n_points:
            return np.asarray(self.structure.center, dtype=float)
        if self.ods is not None:
            return self.ods["points"].mean(axis=0)
        return np.zeros(3)

    # ---------------------------------------------------------------- structure
    def add_structure(
        self,
        mesh,
        *,
        color=MESH_COLOR,
        opacity: float = 1.0,
        show_edges: bool = False,
        node_ids=None,
        name: str = "sldv structure",
        **kwargs,
    ):
        """Draw the structure; it becomes the surface that clicks pick and that sets sizes.

        ``mesh``: a ``TriangleMesh``, a PyVista data set, a ``Campaign`` (its
        mesh) or a geometry with ``mesh``, ``nodes``, ``node_ids`` and ``lines``
        (``sldv_core.read_geometry``; its node ids are kept for snapping).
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

    def _core_mesh(self) -> TriangleMesh | None:
        if self.structure is None or self.structure.n_cells == 0:
            return None
        try:
            return self.structure.sldv.to_core()
        except InputError:
            return None

    # ---------------------------------------------------------------- heads
    def add_heads(
        self,
        placements,
        *,
        size_mm: float | None = None,
        labels: bool = True,
        confidence: float = 0.95,
        exaggeration: float | None = None,
        legend: bool = True,
        prefix: str = "sldv head",
    ) -> dict:
        """Head glyphs (box and frame axes x red, y green, z blue), labels and position ellipsoids.

        ``exaggeration``: semi-axes factor of the ``confidence`` ellipsoid
        from the pose covariance; default: a 1-2-5 number making the largest
        ellipsoid about a third of the glyph. The factor is written in the
        legend line. Returns ``{"labels", "size_mm", "exaggeration"}``.
        """
        entries = head_entries(placements)
        size = float(size_mm) if size_mm is not None else max(10.0, 0.08 * self.size_mm)
        if exaggeration is None:
            largest = 0.0
            for _, item in entries:
                cov = getattr(pose_of(item), "covariance", None)
                if cov is not None:
                    w = np.linalg.eigvalsh(np.asarray(cov, float)[3:, 3:])
                    largest = max(largest, 2.8 * math.sqrt(max(float(w[-1]), 0.0)))
            exaggeration = _nice_factor(0.33 * size / largest) if largest > 0 else 1.0
        has_cov = False
        for label, item in entries:
            pose = pose_of(item)
            glyph = pv.wrap(head_polydata(pose, size_mm=size))
            self.plotter.add_mesh(
                glyph,
                scalars="part",
                cmap=["#404040", *AXIS_COLORS],
                clim=(0, 3),
                show_scalar_bar=False,
                line_width=4,
                name=f"{prefix} {label}",
                pickable=False,
            )
            ell = position_ellipsoid_polydata(pose, confidence=confidence, exaggeration=exaggeration)
            if ell is not None:
                has_cov = True
                self.plotter.add_mesh(
                    pv.wrap(ell),
                    color=ELLIPSOID_COLOR,
                    opacity=0.45,
                    pickable=False,
                    name=f"{prefix} {label} ellipsoid",
                )
            if labels:
                self.plotter.add_point_labels(
                    np.asarray(pose.translation, float)[None, :] + [0, 0, 0.6 * size],
                    [label],
                    font_size=14,
                    text_color=TEXT_COLOR,
                    shape=None,
                    show_points=False,
                    always_visible=True,
                    name=f"{prefix} {label} label",
                )
        if legend and has_cov:
            self.plotter.add_text(
                f"{100 * confidence:g} % position ellipsoids x {exaggeration:g}",
                position="lower_right",
                font_size=9,
                color=TEXT_COLOR,
                name=f"{prefix} legend",
            )
        return {"labels": [label for label, _ in entries], "size_mm": size, "exaggeration": exaggeration}

    # ---------------------------------------------------------------- lines of sight
    def add_lines_of_sight(
        self,
        placement,
        points,
        *,
        visible=None,
        incidence_deg=None,
        normals=None,
        name: str | None = None,
        line_width: float = 1.5,
    ) -> dict:
        """Lines from the head to ``points``: visible grey, hidden red, grazing orange.

        Without ``visible``, a ``Placement`` (scanner and pose) is aimed at the
        points against the drawn structure (``sldv_core.aim``) to find them.
        Returns the counts ``{"visible", "hidden", "grazing"}``.
        """
        pose = pose_of(placement)
        if pose is None or not hasattr(pose, "translation"):
            raise InputError(
                f"placement must be a Placement with a pose, a Pose or a PoseResult; got {type(placement).__name__}"
            )
        pts = np.asarray(points, dtype=float)
        if visible is None and isinstance(placement, Placement):
            mesh = self._core_mesh()
            if mesh is not None:
                res = aim(placement.scanner, pose, pts, normals=normals, mesh=mesh)
                visible = res.visible
                incidence_deg = res.incidence_deg if normals is not None else incidence_deg
        los = pv.wrap(lines_of_sight_polydata(pose.translation, pts, visible=visible, incidence_deg=incidence_deg))
        label = name or f"sldv lines {getattr(placement, 'placement_id', id(placement))}"
        counts = {}
        for state, color, key in (
            (LOS_VISIBLE, LINE_COLOR, "visible"),
            (LOS_HIDDEN, HIDDEN_COLOR, "hidden"),
            (LOS_GRAZING, GRAZING_COLOR, "grazing"),
        ):
            sel = np.flatnonzero(los.cell_data["state"] == state)
            counts[key] = int(sel.size)
            if sel.size:
                part = los.extract_cells(sel)
                self.plotter.add_mesh(
                    part, color=color, line_width=line_width, pickable=False, scalars=None, name=f"{label} {key}"
                )
            else:
                self.plotter.remove_actor(f"{label} {key}", render=False)
        return counts

    # ---------------------------------------------------------------- placement plans
    def add_plan(
        self, plan, *, lines: bool = True, point_size: float = 14.0, scalar_bar: bool = True, name: str = "sldv plan"
    ) -> dict:
        """A ``PlacementPlan``: heads, their lines of sight, points by predicted 1-sigma.

        See :func:`sldv_pyvista.plan_view.draw_plan`.
        """
        return draw_plan(self, plan, lines=lines, point_size=point_size, scalar_bar=scalar_bar, name=name)

    # ---------------------------------------------------------------- targets
    def add_targets(
        self,
        pose_result: PoseResult,
        *,
        targets: TargetSet | None = None,
        name: str = "sldv targets",
        font_size: int = 12,
    ) -> dict:
        """Target markers labelled with their residual in mm; outliers in :data:`WARNING_COLOR`.

        Positions: ``targets.points`` when given, else the targets as the fit
        places them (``head_to_structure(head_points)``).
        """
        if not isinstance(pose_result, PoseResult):
            raise InputError(f"add_targets takes a PoseResult; got {type(pose_result).__name__}")
        pts = (
            np.asarray(targets.points, float)
            if targets is not None
            else pose_result.head_to_structure(pose_result.head_points)
        )
        out = np.asarray(pose_result.outlier, dtype=bool)
        labels = [
            f"{n}: {r:.2f} mm" + (" OUTLIER" if o else "")
            for n, r, o in zip(pose_result.names, pose_result.residual_mm, out)
        ]
        for flag, color, key in ((False, TARGET_COLOR, "ok"), (True, WARNING_COLOR, "outlier")):
            sel = np.flatnonzero(out == flag)
            if sel.size:
                self.plotter.add_point_labels(
                    pts[sel],
                    [labels[i] for i in sel],
                    font_size=font_size,
                    text_color=color,
                    point_color=color,
                    point_size=12,
                    render_points_as_spheres=True,
                    shape=None,
                    always_visible=True,
                    name=f"{name} {key}",
                )
            else:
                self.plotter.remove_actor(f"{name} {key}-labels", render=False)
        return {"n_targets": len(pts), "outliers": [pose_result.names[i] for i in np.flatnonzero(out)]}

    # ---------------------------------------------------------------- ODS
    def add_ods(
        self,
        fusion,
        points=None,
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

        ``fusion``: a ``FusionResult`` (then ``points`` are the measurement
        points) or a complex (n, 3) velocity array. ``style``: ``"arrows"`` or
        ``"surface"`` (the drawn structure warped, needs :meth:`add_structure`).
        Returns the state used by :meth:`set_phase` (scale, counts).
        """
        if style not in ("arrows", "surface"):
            raise InputError(f"style must be 'arrows' or 'surface'; got {style!r}")
        if isinstance(fusion, Campaign):
            from sldv_vtk import campaign_fusion

            points = fusion.points if points is None else points
            fusion = campaign_fusion(fusion)
        if points is None:
            raise InputError("add_ods needs the measurement points: add_ods(fusion, points)")
        pts = np.asarray(points, dtype=float)
        vel = velocity_line(fusion, line) if isinstance(fusion, FusionResult) else np.asarray(fusion, complex)
        if vel.shape != pts.shape:
            raise InputError(f"velocity has shape {vel.shape} for points of shape {pts.shape}")
        finite = np.isfinite(vel).all(axis=1)
        if not finite.any():
            raise InputError("no point was fused: nothing to draw (the campaign has no fused results)")
        top = float(np.sqrt((np.abs(vel[finite]) ** 2).sum(axis=1)).max())
        reference = self.size_mm if self.structure is not None else None
        arrows, used, n_drawn = ods_arrows(pts, vel, phase_deg=phase_deg, scale=scale, reference_mm=reference)
        if scale is None:  # from the amplitude, not the snapshot, so the scale stays put over a cycle
            used = 0.2 * (reference or float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0) / top if top > 0 else 1.0
            arrows, used, n_drawn = ods_arrows(pts, vel, phase_deg=phase_deg, scale=used, reference_mm=reference)
        bar = {
            "title": SCALAR_NAME,
            "color": TEXT_COLOR,
            "vertical": True,
            "position_x": 0.86,
            "position_y": 0.18,
            "height": 0.62,
            "width": 0.06,
            "fmt": "%.3g",
            "n_labels": 5,
            "title_font_size": 16,
            "label_font_size": 14,
        }
        state = {
            "points": pts,
            "velocity": vel,
            "scale": float(used),
            "phase_deg": float(phase_deg),
            "style": style,
            "name": name,
            "clim": (0.0, top if top > 0 else 1.0),
            "n_drawn": int(n_drawn),
            "n_points": len(pts),
            "n_not_fused": int((~finite).sum()),
            "scalar_bar": scalar_bar,
        }
        self.plotter.remove_actor([f"{name} arrows", f"{name} surface"], render=False)
        if style == "arrows":
            state["mesh"] = arrows if arrows.n_points else pv.PolyData()
            if arrows.n_points:
                self.plotter.add_mesh(
                    state["mesh"],
                    scalars=SCALAR_NAME,
                    cmap="viridis",
                    clim=state["clim"],
                    show_scalar_bar=scalar_bar,
                    scalar_bar_args=bar,
                    name=f"{name} arrows",
                    pickable=False,
                )
        else:
            if self.structure is None:
                raise InputError("style='surface' warps the structure: call add_structure(mesh) first")
            fusion_like = fusion if isinstance(fusion, FusionResult) else None
            surf = self.structure.copy()
            if fusion_like is not None:
                surf.sldv.attach(fusion_like, points=pts, line=line)
            else:
                from .accessor import interpolate_to

                both = interpolate_to(surf.points, pts, np.hstack([vel.real, vel.imag]))
                surf.point_data["ods_real"], surf.point_data["ods_imag"] = both[:, :3], both[:, 3:]
                surf.point_data["magnitude"] = np.sqrt((both**2).sum(axis=1))
            surface_scale = 0.5 * used  # half the arrow scale: the surface moves, arrows sit on top
            state["surface_source"], state["surface_scale"] = surf, surface_scale
            state["mesh"] = surf.sldv.warp_ods(phase_deg, scale=surface_scale)
            state["mesh"].point_data[SCALAR_NAME] = state["mesh"].point_data["magnitude"]
            self.plotter.add_mesh(
                state["mesh"],
                scalars=SCALAR_NAME,
                cmap="viridis",
                clim=state["clim"],
                show_scalar_bar=scalar_bar,
                scalar_bar_args=bar,
                name=f"{name} surface",
                smooth_shading=False,
                pickable=False,
            )
            if "sldv structure" in self.plotter.actors:
                self.plotter.actors["sldv structure"].prop.opacity = 0.15  # the undeformed shape as a ghost
        if show_not_fused and (~finite).any():
            self.plotter.add_points(
                pts[~finite],
                color=NOT_FUSED_COLOR,
                point_size=9,
                render_points_as_spheres=True,
                name=f"{name} not fused",
                pickable=False,
            )
        else:
            self.plotter.remove_actor(f"{name} not fused", render=False)
        self.ods = state
        return {k: state[k] for k in ("scale", "n_drawn", "n_points", "n_not_fused", "style", "phase_deg")}

    def set_phase(self, phase_deg: float) -> None:
        """Redraw the ODS of :meth:`add_ods` at another phase (same scale and colour range)."""
        st = self.ods
        if st is None:
            raise InputError("no ODS drawn: call add_ods(fusion, points) first")
        if st["style"] == "arrows":
            arrows, _, _ = ods_arrows(st["points"], st["velocity"], phase_deg=phase_deg, scale=st["scale"])
            st["mesh"].copy_from(arrows if arrows.n_points else pv.PolyData(), deep=False)
        else:
            warped = st["surface_source"].sldv.warp_ods(phase_deg, scale=st["surface_scale"])
            st["mesh"].points = warped.points
        st["phase_deg"] = float(phase_deg)

    def animate_ods(self, path, frames: int = 36, *, fps: int = 12, progress=True) -> Path:
        """Write one ODS cycle (``frames`` phases from 0 to 360 deg) as a GIF or MP4, with a progress bar.

        ``progress``: True (a bar on stderr), False, or a callable ``(done, total)``.
        GIF needs ``imageio``, MP4 ``imageio-ffmpeg`` (the ``pyvista`` extra).
        """
        path = Path(path)
        kind = path.suffix.lower()
        if kind not in (".gif", ".mp4"):
            raise InputError(f"animate_ods writes .gif or .mp4; got {path.name}")
        n = int(frames)
        if n < 2:
            raise InputError(f"frames must be at least 2; got {frames!r}")
        if self.ods is None:
            raise InputError("no ODS drawn: call add_ods(fusion, points) first")
        start = self.ods["phase_deg"]
        report = progress if callable(progress) else (_bar if progress else None)
        try:
            with atomic_file(path, suffix=kind) as tmp:
                if kind == ".gif":
                    self.plotter.open_gif(str(tmp), fps=int(fps), loop=0)
                else:
                    self.plotter.open_movie(str(tmp), framerate=int(fps), quality=7)
                try:
                    for k in range(n):
                        self.set_phase(start + 360.0 * k / n)
                        self.plotter.write_frame()
                        if report is not None:
                            report(k + 1, n)
                finally:  # the movie is complete (or abandoned) before the file is renamed or removed
                    self.plotter.mwriter.close()
                    self.plotter.mwriter = None
        finally:
            self.set_phase(start)
        return path

    # ---------------------------------------------------------------- views and files
    def view_isometric(self, heads=None, *, points=None, zoom: float = 1.15) -> None:
        """Isometric camera from the heads' side (z up), fitted to the structure and the ODS (or ``points``)."""
        centre, diag = self.centre_mm, self.size_mm
        if self.structure is None and self.ods is None and points is not None and len(points):
            pts = np.asarray(points, float)
            centre = pts.mean(axis=0)
            diag = float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0
        poses = [pose_of(item) for _, item in head_entries(heads)] if heads is not None else None
        direction = camera_direction(centre, poses)
        self.plotter.camera_position = [tuple(centre + direction * 10.0 * diag), tuple(centre), (0.0, 0.0, 1.0)]
        bounds = None
        boxes = [
            b for b in (self.structure, self.ods.get("mesh") if self.ods else None) if b is not None and b.n_points
        ]
        if not boxes and points is not None and len(points):
            boxes = [pv.PolyData(np.asarray(points, float))]
        if boxes:
            lo = np.min([np.asarray(b.bounds)[0::2] for b in boxes], axis=0)
            hi = np.max([np.asarray(b.bounds)[1::2] for b in boxes], axis=0)
            bounds = np.c_[lo, hi].ravel().tolist()
        self.plotter.reset_camera(bounds=bounds)
        self.plotter.camera.zoom(zoom)

    def add_overview(self, heads, *, labels=None, viewport=(0.0, 0.0, 0.27, 0.36)) -> pv.Renderer:
        """An inset (lower left by default): the whole rig to scale.

        See :func:`sldv_pyvista.overview.draw_overview`.
        """
        return draw_overview(self, heads, labels=labels, viewport=viewport)

    def screenshot(self, path) -> Path:
        """The current picture as a PNG, written atomically."""
        return screenshot(self.plotter, path)

    # ---------------------------------------------------------------- registration
    def register(self, scanner, *, inputs=None, names=None, on_change=None, **options):
        """Interactive registration: click targets on the structure, see the pose live.

        See :class:`sldv_pyvista.registration.Registration` for the options.
        """
        from .registration import Registration

        if self.registration is not None:
            self.registration.detach()
        self.registration = Registration(self, scanner, inputs=inputs, names=names, on_change=on_change, **options)
        return self.registration


def _bar(done: int, total: int) -> None:
    width = 30
    fill = int(width * done / total)
    sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} frames")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()
