"""The interactive viewer of ``sldv view``: the ODS playing live, as modal engineers expect it.

Controls (VTK widgets in the window, each also a method for scripts and tests):

- play / pause (checkbox lower left, or the space bar): the phase advances on a timer;
- sliders: deformation scale (times the default) and phase (degrees);
- frequency line selector (a slider snapping to the lines; the title names the frequency);
- arrows or warped surface coloured by |v| (checkbox);
- heads and lines of sight on and off (checkboxes);
- hovering over a measurement point labels it (id, |v|, fused or why not).
"""

from __future__ import annotations

import numpy as np
import pyvista as pv

from sldv_core import Campaign, FusionResult, InputError, read_geometry
from sldv_core.cli import note as cli_note

from . import plotter as _component  # noqa: F401  (registers plotter.sldv)
from .scene import add_notes

__all__ = ["Viewer", "HOVER_PIXELS"]

#: A measurement point within this many pixels of the mouse gets its label.
HOVER_PIXELS = 12
_CHECK = {"size": 28, "color_on": "green", "color_off": "grey", "background_color": "white"}


class Viewer:
    """The viewer's state on a plotter.

    Parameters
    ----------
    plotter : pyvista.Plotter
    campaign : sldv_core.Campaign
    fusion : sldv_core.FusionResult, optional
        Default: the campaign fused (``sldv_vtk.campaign_fusion``).
    frequency_hz : array_like, optional
        Frequency of each line (for the title).
    widgets : bool
        Add the sliders and buttons (off for scripted pictures).
    """

    def __init__(
        self,
        plotter,
        campaign: Campaign,
        fusion: FusionResult | None = None,
        *,
        frequency_hz=None,
        widgets: bool = True,
        step_deg: float = 10.0,
        period_ms: int = 50,
    ):
        from .campaign_scene import frequency_lines, load_fused

        if not isinstance(campaign, Campaign):
            raise InputError(f"the viewer shows a Campaign; got {type(campaign).__name__}")
        if fusion is None:
            campaign, fusion, freq = load_fused(campaign)
        else:
            freq = frequency_lines(campaign, fusion) if frequency_hz is None else np.atleast_1d(frequency_hz)
        self.plotter, self.campaign, self.fusion = plotter, campaign, fusion
        self.frequency_hz = np.asarray(freq, dtype=float)
        self.scene = plotter.sldv
        self.line, self.phase_deg, self.scale_factor, self.style = 0, 0.0, 1.0, "arrows"
        self.step_deg, self.period_ms = float(step_deg), int(period_ms)
        self.playing = False
        self._timer_observer = None
        self._timer_id = None
        if campaign.mesh is not None:
            self.scene.add_structure(campaign.mesh)
        self._base_scale = None
        self._draw()
        self.placements = {pid: p for pid, p in campaign.placements.items() if p.pose is not None}
        if self.placements:
            self.scene.add_heads(self.placements)
            index = {p: i for i, p in enumerate(campaign.point_ids)}
            for pid, pl in self.placements.items():
                rows = sorted(index[p] for p in campaign.measured_points(pid) if p in index)
                if rows:
                    self.scene.add_lines_of_sight(pl.pose, campaign.points[rows], name=f"sldv lines {pid}")
        self.hover_label = ""
        self.show_lines(False)  # metres of lines hide the shape: off until asked for
        self.scene.view_isometric(None)
        if widgets:
            self._add_widgets()
        if plotter.iren is not None:
            plotter.iren.add_observer("MouseMoveEvent", self._on_move)
            plotter.add_key_event("space", self.toggle_play)

    # ---------------------------------------------------------------- drawing
    def _draw(self) -> None:
        scale = None if self._base_scale is None else self._base_scale * self.scale_factor
        info = self.scene.add_ods(
            self.fusion, self.campaign.points, phase_deg=self.phase_deg, line=self.line, style=self.style, scale=scale
        )
        if self._base_scale is None:
            self._base_scale = info["scale"]
            add_notes(self.plotter, self.fusion.notes)  # what the file holds, or why this is not it
        if self.style == "arrows" and "sldv structure" in self.plotter.actors:
            self.plotter.actors["sldv structure"].prop.opacity = 1.0
        self._draw_title()

    def set_phase(self, phase_deg: float) -> None:
        """Draw the ODS at ``phase_deg``: one step of the play loop.

        The arrows are GPU-instanced glyphs whose vectors alone change (``plotter.sldv.set_phase``), and
        the title's text is replaced in place: nothing is rebuilt, so a frame is a render of the same
        scene, the path ``sldv render``'s movies take too.
        """
        self.phase_deg = float(phase_deg)
        self.scene.set_phase(self.phase_deg)
        self._draw_title()

    def _draw_title(self) -> None:
        f = self.frequency_hz[self.line] if self.line < len(self.frequency_hz) else float("nan")
        text = (
            f"{f:g} Hz (line {self.line + 1} of {len(self.frequency_hz)}), phase "
            f"{self.phase_deg % 360:.0f} deg, scale x {self.scale_factor:.2g}"
        )
        title = self.plotter.actors.get("sldv title")
        if isinstance(title, pv.CornerAnnotation):
            title.set_text("upper_edge", text)
        else:
            self.plotter.add_text(text, position="upper_edge", font_size=10, color="black", name="sldv title")

    def set_scale(self, factor: float) -> None:
        """Deformation scale, times the default (arrow length or surface displacement)."""
        factor = float(factor)
        if not (np.isfinite(factor) and factor > 0):
            raise InputError(f"the scale factor must be positive; got {factor!r}")
        self.scale_factor = factor
        self._draw()

    def set_line(self, line) -> None:
        k = int(round(float(line)))
        if not 0 <= k < len(self.frequency_hz):
            raise InputError(f"line {k} does not exist: {len(self.frequency_hz)} lines")
        if k != self.line:
            self.line = k
            self._base_scale = None  # each line has its own amplitude
            self._draw()

    def set_style(self, surface: bool) -> None:
        """True: the warped surface coloured by |v|; False: arrows."""
        style = "surface" if surface else "arrows"
        if style == "surface" and self.scene.structure is None:
            raise InputError("the campaign has no mesh to warp: arrows only")
        if style != self.style:
            self.style = style
            self._draw()

    def _toggle(self, prefix: str, on: bool) -> int:
        n = 0
        for name, actor in self.plotter.actors.items():
            if name.startswith(prefix):
                actor.SetVisibility(bool(on))
                n += 1
        return n

    def show_heads(self, on: bool) -> int:
        """Heads (glyphs, ellipsoids, labels) on or off; returns the actors switched."""
        return self._toggle("sldv head", on)

    def show_lines(self, on: bool) -> int:
        """Lines of sight on or off; returns the actors switched."""
        return self._toggle("sldv lines", on)

    # ---------------------------------------------------------------- animation
    def step(self) -> None:
        self.set_phase(self.phase_deg + self.step_deg)

    def _on_timer(self, *_):
        if self.playing:
            self.step()
            self.plotter.render()

    def play(self, on: bool = True) -> None:
        self.playing = bool(on)
        iren = self.plotter.iren
        if iren is None:
            return
        if self._timer_observer is None:
            self._timer_observer = iren.interactor.AddObserver("TimerEvent", self._on_timer)
        if self.playing and self._timer_id is None:
            self._timer_id = iren.interactor.CreateRepeatingTimer(self.period_ms)
        elif not self.playing and self._timer_id is not None:
            iren.interactor.DestroyTimer(self._timer_id)
            self._timer_id = None

    def toggle_play(self) -> None:
        self.play(not self.playing)

    # ---------------------------------------------------------------- hover
    def _project(self, points) -> np.ndarray:
        """World points to display pixels (VTK origin lower left)."""
        ren = self.plotter.renderer
        w, h = self.plotter.window_size
        m = ren.GetActiveCamera().GetCompositeProjectionTransformMatrix(ren.GetTiledAspectRatio(), -1, 1)
        mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        hom = np.c_[points, np.ones(len(points))] @ mat.T
        ndc = hom[:, :2] / hom[:, 3:4]
        vx0, vy0, vx1, vy1 = ren.GetViewport()
        x = (vx0 + (ndc[:, 0] + 1) / 2 * (vx1 - vx0)) * w
        y = (vy0 + (ndc[:, 1] + 1) / 2 * (vy1 - vy0)) * h
        return np.c_[x, y]

    def hover(self, x: float, y: float) -> str:
        """Label the measurement point nearest display pixel (x, y) within :data:`HOVER_PIXELS`; returns the text."""
        pts = self.campaign.points
        if not len(pts):
            return ""
        d = np.linalg.norm(self._project(pts) - [x, y], axis=1)
        k = int(np.argmin(d))
        if d[k] > HOVER_PIXELS:
            text = ""
            self.plotter.remove_actor("sldv hover-labels", render=False)
        else:
            vel = self.scene.ods["velocity"][k]
            reason = self.fusion.reason[k]
            mag = float(np.sqrt((np.abs(vel) ** 2).sum())) if np.isfinite(vel).all() else float("nan")
            text = (
                f"{self.campaign.point_ids[k]}: |v| {mag:.3g} mm/s"
                if not reason
                else f"{self.campaign.point_ids[k]}: not fused ({reason})"
            )
            self.plotter.add_point_labels(
                pts[k : k + 1],
                [text],
                font_size=12,
                text_color="black",
                shape="rounded_rect",
                shape_color="white",
                shape_opacity=0.8,
                show_points=False,
                always_visible=True,
                name="sldv hover",
                pickable=False,
            )
        self.hover_label = text
        return text

    def _on_move(self, *_):
        x, y = self.plotter.iren.interactor.GetEventPosition()
        before = self.hover_label
        if self.hover(x, y) != before:
            self.plotter.render()

    # ---------------------------------------------------------------- widgets
    def _add_widgets(self) -> None:
        p = self.plotter
        p.add_checkbox_button_widget(lambda on: self.play(on), value=False, position=(10, 10), **_CHECK)
        p.add_text("play", position=(44, 14), font_size=9, color="black", name="sldv w play")
        p.add_checkbox_button_widget(self.set_style, value=False, position=(10, 46), **_CHECK)
        p.add_text("surface", position=(44, 50), font_size=9, color="black", name="sldv w surface")
        p.add_checkbox_button_widget(self.show_heads, value=True, position=(10, 82), **_CHECK)
        p.add_text("heads", position=(44, 86), font_size=9, color="black", name="sldv w heads")
        p.add_checkbox_button_widget(self.show_lines, value=False, position=(10, 118), **_CHECK)
        p.add_text("lines of sight", position=(44, 122), font_size=9, color="black", name="sldv w lines")
        style = {"color": "black", "style": "modern", "title_height": 0.02, "fmt": "%.2g"}
        p.add_slider_widget(
            self.set_scale,
            (0.1, 5.0),
            value=1.0,
            title="scale",
            pointa=(0.25, 0.1),
            pointb=(0.45, 0.1),
            interaction_event="end",
            **style,
        )
        p.add_slider_widget(
            self.set_phase,
            (0.0, 360.0),
            value=0.0,
            title="phase (deg)",
            pointa=(0.5, 0.1),
            pointb=(0.7, 0.1),
            interaction_event="always",
            **{**style, "fmt": "%.0f"},
        )
        if len(self.frequency_hz) > 1:
            p.add_slider_widget(
                self.set_line,
                (0, len(self.frequency_hz) - 1),
                value=0,
                title="line",
                pointa=(0.75, 0.1),
                pointb=(0.95, 0.1),
                interaction_event="end",
                **{**style, "fmt": "%.0f"},
            )


def show_geometry(plotter, geometry_or_mesh) -> None:
    """The viewer on a geometry file (no ODS yet): the structure with its node ids on hover-free labels."""
    plotter.sldv.add_structure(geometry_or_mesh, show_edges=True)
    plotter.sldv.view_isometric(None)


def open_file(plotter, path, *, units: str | None = None, follow: bool = False):
    """Show a campaign (a Viewer) or a geometry file (in ``units``, else its own) on the plotter.

    ``follow``: a campaign opened read-only and followed as a scan appends to it
    (:class:`~sldv_pyvista.follow.CampaignFollower`). A campaign that cannot be fused yet
    opens as one look of the follower: its heads, lines of sight, measured points and what
    fusing still needs.
    """
    from pathlib import Path

    from .follow import CampaignFollower, open_follow

    path = Path(path)
    if path.suffix.lower() == ".sldv" and follow:
        return open_follow(plotter, path)
    if path.suffix.lower() == ".sldv":
        campaign = Campaign.load(path)
        try:
            return Viewer(plotter, campaign)
        except InputError as exc:  # nothing fused yet (refused before anything is drawn): a campaign in progress
            cli_note(f"{path.name}: {exc}: showing the scan's progress")
            return CampaignFollower(plotter, campaign, follow=False)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give a campaign or geometry file")
    # The core's geometry reader: UFF/UNV and the mesh formats, VTK's own logging silenced, one-line errors.
    geometry = read_geometry(path, units=units)
    show_geometry(plotter, geometry)
    for n in geometry.notes:  # no units declared, an implausible size: said by the command line
        cli_note(n.text)
    return None
