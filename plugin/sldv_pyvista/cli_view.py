"""Open the viewer on a campaign (the fused ODS playing live) or on a geometry file.

Campaign: play/pause (or the space bar), scale and phase sliders, the
frequency line, arrows or warped surface, heads and lines of sight on/off,
labels when hovering over a point. Geometry (.unv/.uff or any mesh): the
structure. With --controller, the controller's mirror feedback is read twice
a second and written in the window (with --placement, the beam is drawn from
that registered head).

With --controller the beam can be driven from the window: the arrow keys jog
the mirrors (--jog-step, shift+arrow --fine-step); with --placement a click on
the mesh aims the beam at that point and a red dot shows where it hits; with
--targets FILE.csv (name,x,y,z) Return records the next target of the list at
the settled mirror feedback, written to --out when the window closes (the
format of `sldv register-targets`, for `campaign add-placement --targets`).

examples:
  sldv view run.sldv
  sldv view plate.unv
  sldv view run.sldv --controller 127.0.0.1:5020 --placement P1
  sldv view run.sldv --controller 127.0.0.1:5020 --placement P1 --targets plate_targets.csv --out P2_targets.csv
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
FILE_ROLES = (("file", "targets"), ("screenshot", "out"))


def add_arguments(p) -> None:
    p.add_argument("file", metavar="FILE", help="campaign (.sldv) or geometry (.unv, .uff, .stl, .vtk ...)")
    p.add_argument("--controller", metavar="HOST:PORT", help="show the controller's live mirror feedback")
    p.add_argument("--units", choices=("mm", "m", "in"), help="units of a geometry file (overrides the file)")
    p.add_argument("--placement", help="draw the live beam from this registered placement (with --controller)")
    p.add_argument("--window-size", default="1280x800", metavar="WxH", help="window size, pixels")
    p.add_argument("--screenshot", metavar="PNG", help="save the window's picture when it closes")
    p.add_argument("--off-screen", action="store_true", help="no window: render once (for --screenshot)")
    from .beam_drive import add_drive_arguments

    add_drive_arguments(p)
    p.add_argument("--out", metavar="CSV", help="with --targets: the recorded targets, written when the window closes")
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
    known = _check_drive(args)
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
    controller, beam, drive = None, None, None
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
            drive = _drive(plotter, args, controller, placement, known)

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
    if known is not None:
        _write_recorded(args.out, drive)
    return 0


def _check_drive(args):
    """The drive's options, checked before the window opens; returns the known targets (or None)."""
    from sldv_core.validation import output_file

    from .beam_drive import drive_options, read_known_targets

    if (args.targets or args.out) and not args.controller:
        raise InputError("--targets and --out record from the controller; they need --controller HOST:PORT")
    if bool(args.targets) != bool(args.out):
        raise InputError("--targets (the list Return records) and --out (the file it is written to) go together")
    if args.controller:
        drive_options(args)
    if args.out:
        output_file(args.out, "targets file")
    return read_known_targets(args.targets) if args.targets else None


def _drive(plotter, args, controller, placement, known):
    from .beam_drive import BeamDrive, drive_options

    if args.off_screen:
        return None
    return BeamDrive(
        plotter,
        controller,
        None if placement is None else placement.scanner,
        pose=None if placement is None else placement.pose,
        targets=known,
        timer=False,  # the live feedback's 500 ms timer ticks it
        options=drive_options(args),
    )


def _write_recorded(out, drive) -> None:
    from .scene import write_text_atomic

    got = drive.recorded_targets if drive is not None else None
    if got is None or len(got) == 0:
        raise InputError(f"no target was recorded: {out} not written")
    write_text_atomic(out, "# sldv view: inputs = settled mirror feedback, V\n" + got.to_csv())
    print(f"{len(got)} targets written to {out}")
