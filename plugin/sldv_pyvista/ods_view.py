"""The ODS on a plotter: arrows coloured by |v| or the warped structure, its phase and its animation.

:class:`ODSLayer` is the part of :class:`sldv_pyvista.plotter.SLDVPlotter` that holds the
drawn ODS (``plotter.sldv.ods``): ``add_ods``, ``set_phase`` and ``animate_ods`` are its
``add``, ``set_phase`` and ``animate``.

The arrows are GPU-instanced glyphs (``vtkGlyph3DMapper``): one arrow (:func:`arrow_source`)
and the fused points are uploaded once, and a phase step writes the new vectors (the point array
:data:`VECTORS`) in place, which orient, scale and colour every instance. Nothing is rebuilt on the
CPU, where ``pyvista.glyph`` made 101 vertices per arrow for every frame. The picture is the
one the glyph filter's mesh gave (the same arrow, the same rotation; tested by pixels). The
viewer's play loop and ``animate_ods`` (``sldv render``'s movies) take this path.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv
from vtkmodules.vtkRenderingCore import vtkGlyph3DMapper

from sldv_core import Campaign, FusionResult, InputError, atomic_file
from sldv_core.validation import finite
from sldv_vtk import velocity_line

from .scene import NOT_FUSED_COLOR, SCALAR_NAME, TEXT_COLOR, ods_arrows

if TYPE_CHECKING:
    from .plotter import SLDVPlotter

__all__ = ["ODSLayer", "arrow_source", "arrows_as_mesh", "VECTORS"]

#: The point array of the glyphs' input: ``Re(v exp(i phase))``, mm/s; the only data a phase step changes.
VECTORS = "ods vectors"


def arrow_source() -> pv.PolyData:
    """The arrow every ODS glyph is a copy of: length 1 along +x, the shape of ``scene.ods_arrows``.

    Returns
    -------
    pyvista.PolyData
        The arrow.
    """
    return pv.Arrow(tip_length=0.3, tip_radius=0.09, shaft_radius=0.03)


def arrows_as_mesh(plotter: pv.Plotter, *, name: str = "sldv ods") -> bool:
    """Draw the ODS arrows as one mesh built on the CPU instead of GPU-instanced glyphs.

    For exporters that do not draw a ``vtkGlyph3DMapper`` as VTK does: vtk.js (``export_html``)
    leaves the instanced arrows out. The picture is the same; a phase step after this rebuilds
    nothing, so call it last.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter whose ``plotter.sldv`` drew the ODS.
    name : str, default "sldv ods"
        The ``name`` the ODS was drawn under.

    Returns
    -------
    bool
        Whether instanced arrows were replaced.
    """
    ods = plotter.sldv.ods
    actor = plotter.actors.get(f"{name} arrows")
    if ods is None or actor is None or not isinstance(actor.GetMapper(), vtkGlyph3DMapper):
        return False
    mesh = plotter.sldv.ods_geometry()
    plotter.remove_actor(actor, render=False)
    plotter.add_mesh(
        mesh,
        scalars=SCALAR_NAME,
        cmap="viridis",
        clim=ods["clim"],
        show_scalar_bar=False,
        name=f"{name} arrows",
        pickable=False,
    )
    return True


def _snapshot(velocity: np.ndarray, phase_deg: float) -> np.ndarray:
    return (velocity * np.exp(1j * np.radians(finite(phase_deg, "phase_deg")))).real


class ODSLayer:
    """The ODS drawn on a scene's plotter, and what redrawing it at another phase needs.

    Parameters
    ----------
    component : SLDVPlotter
        The scene: its plotter, and its structure for the sizes and the warped surface.
    """

    def __init__(self, component: SLDVPlotter) -> None:
        self.component = component
        #: the drawn ODS (points, velocity, scale, phase, style, mesh...), None before ``add``
        self.state: dict | None = None

    @property
    def plotter(self) -> pv.Plotter:
        """The plotter the ODS is drawn on."""
        return self.component.plotter

    def add(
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
        """:meth:`SLDVPlotter.add_ods <sldv_pyvista.plotter.SLDVPlotter.add_ods>`."""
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
        reference = self.component.size_mm if self.component.structure is not None else None
        if scale is None:  # from the amplitude, not the snapshot, so the scale stays put over a cycle
            used = 0.2 * (reference or float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0) / top if top > 0 else 1.0
        elif not (np.isfinite(scale) and scale > 0):
            raise InputError(f"scale must be a positive number (mm per mm/s); got {scale!r}")
        else:
            used = float(scale)
        n_drawn = int(finite.sum())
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
        if SCALAR_NAME in self.plotter.scalar_bars:  # the arrows' bar is not tied to an actor pyvista removes
            self.plotter.remove_scalar_bar(SCALAR_NAME, render=False)
        if style == "arrows":
            state.update(self._add_arrows(finite, phase_deg, state, bar if scalar_bar else None))
        else:
            if self.component.structure is None:
                raise InputError("style='surface' warps the structure: call add_structure(mesh) first")
            fusion_like = fusion if isinstance(fusion, FusionResult) else None
            surf = self.component.structure.copy()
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
        self.state = state
        return {k: state[k] for k in ("scale", "n_drawn", "n_points", "n_not_fused", "style", "phase_deg")}

    def _add_arrows(self, finite: np.ndarray, phase_deg: float, state: dict, bar: dict | None) -> dict:
        """The arrows as GPU-instanced glyphs: the arrow and the points uploaded once, the vectors per phase."""
        cloud = pv.PolyData(state["points"][finite])
        cloud.point_data[VECTORS] = _snapshot(state["velocity"][finite], phase_deg)
        source = arrow_source()
        mapper = vtkGlyph3DMapper()
        mapper.SetInputData(cloud)
        mapper.SetSourceData(source)
        # Oriented along the vectors and scaled by their length, as pyvista's glyph filter does on the CPU
        # (scene.ods_arrows): the same rotation, so the same pixels.
        mapper.SetOrientationArray(VECTORS)
        mapper.SetOrientationModeToDirection()
        mapper.SetScaleArray(VECTORS)
        mapper.SetScaleModeToScaleByMagnitude()
        mapper.SetScaleFactor(state["scale"])
        mapper.ClampingOff()
        # Coloured by |v| through the lookup table's vector magnitude: no second array to update per phase.
        lut = pv.LookupTable(cmap="viridis", n_values=256, scalar_range=state["clim"])
        lut.SetVectorModeToMagnitude()
        mapper.SetLookupTable(lut)
        mapper.SetScalarModeToUsePointFieldData()
        mapper.SelectColorArray(VECTORS)
        mapper.SetColorModeToMapScalars()
        mapper.SetUseLookupTableScalarRange(True)
        mapper.ScalarVisibilityOn()
        actor = pv.Actor(mapper=mapper)
        self.plotter.add_actor(actor, name=f"{state['name']} arrows", pickable=False, render=False)
        if bar is not None:
            self.plotter.add_scalar_bar(lookup_table=lut, **bar)
        return {"mesh": cloud, "arrow_source": source, "mapper": mapper, "actor": actor, "finite": finite}

    def set_phase(self, phase_deg: float) -> None:
        """:meth:`SLDVPlotter.set_phase <sldv_pyvista.plotter.SLDVPlotter.set_phase>`."""
        st = self.state
        if st is None:
            raise InputError("no ODS drawn: call add_ods(fusion, points) first")
        if st["style"] == "arrows":
            # Only the vectors change, in place: the glyph mapper re-reads them; no arrow is rebuilt.
            vectors = st["mesh"].point_data[VECTORS]
            vectors[:] = _snapshot(st["velocity"][st["finite"]], phase_deg)
            st["mesh"].GetPointData().GetArray(VECTORS).Modified()
        else:
            warped = st["surface_source"].sldv.warp_ods(phase_deg, scale=st["surface_scale"])
            st["mesh"].points = warped.points
        st["phase_deg"] = float(phase_deg)

    def geometry(self) -> pv.PolyData:
        """The drawn ODS as geometry: the arrows built on the CPU at the current phase, or the warped surface.

        Drawing never needs it (the arrows are instanced on the GPU); it gives their exact bounds and a
        mesh to save or export.

        Returns
        -------
        pyvista.PolyData
            The arrows (as :func:`sldv_pyvista.scene.ods_arrows` makes them, point array
            :data:`SCALAR_NAME`) or the warped surface; empty before :meth:`add`.
        """
        st = self.state
        if st is None:
            return pv.PolyData()
        if st["style"] != "arrows":
            return st["mesh"]
        arrows, _, _ = ods_arrows(st["points"], st["velocity"], phase_deg=st["phase_deg"], scale=st["scale"])
        return arrows

    def animate(
        self, path: str | PathLike[str], frames: int = 36, *, fps: int = 12, progress: bool | Callable = True
    ) -> Path:
        """:meth:`SLDVPlotter.animate_ods <sldv_pyvista.plotter.SLDVPlotter.animate_ods>`."""
        path = Path(path)
        kind = path.suffix.lower()
        if kind not in (".gif", ".mp4"):
            raise InputError(f"animate_ods writes .gif or .mp4; got {path.name}")
        n = int(frames)
        if n < 2:
            raise InputError(f"frames must be at least 2; got {frames!r}")
        if self.state is None:
            raise InputError("no ODS drawn: call add_ods(fusion, points) first")
        start = self.state["phase_deg"]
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


def _bar(done: int, total: int) -> None:
    width = 30
    fill = int(width * done / total)
    sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} frames")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()
