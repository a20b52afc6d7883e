"""Open the viewer on a campaign (the fused ODS playing live) or on a geometry file.

Campaign: play/pause (or the space bar), scale and phase sliders, the
frequency line, arrows or warped surface, heads and lines of sight on/off,
labels when hovering over a point. Geometry (.unv/.uff or any mesh): the
structure. With --controller, the controller's mirror feedback is read twice
a second and written in the window (with --placement, the beam is drawn from
that registered head).

examples:
  sldv view run.sldv
  sldv view plate.unv
  sldv view run.sldv --controller 127.0.0.1:5020 --placement P1
  sldv view run.sldv --screenshot view.png --off-screen      # a picture of the first view, no window
  sldv view run.sldv --follow         # read-only, refreshed once a second while a scan appends to it

With --follow (or a campaign not fused yet) each point shows its status for one
placement (to measure, measured, failed, hidden, out of range; key p: the next
placement, r: its readings as a colour), with the progress, the time left, the
last reading and its signal level; each refresh that changed a count prints one
line `follow {json counts}`.
"""

from __future__ import annotations

import numpy as np

from sldv_core import InputError
from sldv_core.cli import KNOWN_PLUGIN_COMMANDS

NAME = "view"
HELP = KNOWN_PLUGIN_COMMANDS[NAME].help  # the one text of it, also shown without the plugin
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("file",), ("screenshot",))


def add_arguments(p) -> None:
    p.add_argument("file", metavar="FILE", help="campaign (.sldv) or geometry (.unv, .uff, .stl, .vtk ...)")
    p.add_argument("--controller", metavar="HOST:PORT", help="show the controller's live mirror feedback")
    p.add_argument("--units", choices=("mm", "m", "in"), help="units of a geometry file (overrides the file)")
    p.add_argument("--placement", help="draw the live beam from this registered placement (with --controller)")
    p.add_argument("--window-size", default="1280x800", metavar="WxH", help="window size, pixels")
    p.add_argument("--screenshot", metavar="PNG", help="save the window's picture when it closes")
    p.add_argument("--off-screen", action="store_true", help="no window: render once (for --screenshot)")
    p.add_argument(
        "--follow", action="store_true", help="open read-only and show the scan's progress as it appends (1 s)"
    )


class LiveBeam:
    """Reads the controller's mirror feedback on a timer; draws the beam from a registered head."""

    def __init__(self, plotter, controller, *, placement=None):
        self.plotter, self.controller, self.placement = plotter, controller, placement
        self.last = None

    def update(self, *_):
        from sldv_core import SLDVError, line_of_sight

        try:
            snap = self.controller.read(["mirror_x_feedback", "mirror_y_feedback"])
        except SLDVError as exc:
            text = f"controller {self.controller.where}: {type(exc).__name__}: {exc}"
        else:
            x, y = float(snap["mirror_x_feedback"]), float(snap["mirror_y_feedback"])
            self.last = (x, y)
            text = f"controller {self.controller.where}: mirrors x {x:.4f}, y {y:.4f}"
            if self.placement is not None:
                pose = self.placement.pose
                e = line_of_sight(self.placement.scanner, pose, [[x, y]])[0]  # from the point toward the head
                start = np.asarray(pose.translation, float)
                end = start - e * 3.0 * float(np.linalg.norm(start - self.plotter.sldv.centre_mm))
                structure = self.plotter.sldv.structure
                if structure is not None and structure.n_cells:
                    hits, _ = structure.ray_trace(start, end, first_point=True)
                    if len(hits):
                        end = np.asarray(hits, float).reshape(3)
                self.plotter.add_lines(np.array([start, end]), color="red", width=2, name="sldv beam")
        self.plotter.add_text(text, position="upper_left", font_size=9, color="black", name="sldv controller")
        self.plotter.render()


def run(args) -> int:
    from pathlib import Path

    import pyvista as pv

    from sldv_core import FileFormatError

    from .cli_render import window_size
    from .feedback import connect_controller
    from .scene import prefer_egl_without_display
    from .viewer import open_file

    size = window_size(args.window_size)
    path = Path(args.file)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if args.off_screen:
        prefer_egl_without_display()
    plotter = pv.Plotter(window_size=size, off_screen=args.off_screen, title=f"sldv view {path.name}")
    plotter.set_background("white")
    if args.follow and path.suffix.lower() != ".sldv":
        raise InputError(f"--follow follows a campaign file being scanned; {path.name} is not one (.sldv)")
    viewer = open_file(plotter, path, units=args.units, follow=args.follow)
    controller, beam = None, None
    try:
        placement = None
        if args.placement:  # checked with or without --controller: a wrong id is never ignored
            if viewer is None:
                raise InputError("--placement needs a campaign file")
            placement = viewer.campaign.placements.get(args.placement)
            if placement is None or placement.pose is None:
                raise InputError(f"no registered placement {args.placement!r} in {path.name}")
            if not args.controller:
                raise InputError("--placement draws the live beam; it needs --controller HOST:PORT")
        if args.controller:
            controller = connect_controller(args.controller)
            beam = LiveBeam(plotter, controller, placement=placement)
            beam.update()
            if plotter.iren is not None and not args.off_screen:
                plotter.iren.interactor.AddObserver("TimerEvent", beam.update)
                plotter.iren.interactor.CreateRepeatingTimer(500)

        def finish(p):
            if args.screenshot:
                p.sldv.screenshot(args.screenshot)

        if args.off_screen:
            plotter.render()
            finish(plotter)
            plotter.close()
        else:
            plotter.show(before_close_callback=finish)
    finally:
        if controller is not None:
            controller.close()
        if args.follow and viewer is not None:
            viewer.close()  # the follower's timer and its read-only handle
    if args.screenshot:
        print(args.screenshot)
    return 0
