"""Register a head interactively: click the targets on the geometry, see the pose live, write the targets.

Aim the laser at a physical target with the controller's own means, then
left-click the same spot on the mesh: the controller's mirror feedback is
recorded as that target's inputs (clicks snap to named nodes of a UFF
geometry). From the 4th target on the pose is estimated and drawn after every
click. "u" undoes the last target; closing the window ("q") writes the
targets (name,x,y,z,vx,vy) to --out and prints the pose. With --inputs the
inputs come from a CSV's rows in order instead of the controller (a rehearsal).
Against ``sldv controller-sim`` the whole registration runs with no hardware.

Driving the beam (with --controller): the arrow keys jog the mirrors
(--jog-step, shift+arrow --fine-step); with --targets FILE.csv (name,x,y,z,
the known targets) Return records the NEXT target of that list not yet
recorded, at the settled mirror feedback, and a click on the mesh aims the
beam at the clicked point once the head has a pose (4 targets); without
--targets a click records the clicked point as above.

examples:
  sldv controller-sim --port 5020 &
  sldv register --geometry plate.unv --scanner head.toml --controller 127.0.0.1:5020 --out P1_targets.csv
  sldv register --geometry run.sldv --preset chen-zhu-2016 --inputs P1_inputs.csv --out P1_targets.csv
  sldv register --geometry plate.unv --scanner head.toml --controller 127.0.0.1:5020 \
      --targets plate_targets.csv --out P1_targets.csv       # jog with the arrows, Return records
"""

from __future__ import annotations

import sys

from sldv_core import InputError, Scanner
from sldv_core.cli import KNOWN_PLUGIN_COMMANDS, note, positive

NAME = "register"
HELP = KNOWN_PLUGIN_COMMANDS[NAME].help  # the one text of it, also shown without the plugin
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("geometry", "scanner", "inputs", "targets"), ("out", "screenshot"))


def add_arguments(p) -> None:
    p.add_argument(
        "--geometry",
        required=True,
        metavar="FILE",
        help="structure: .unv/.uff (nodes snap), .sldv (its mesh), or any mesh file PyVista reads",
    )
    head = p.add_mutually_exclusive_group(required=True)
    head.add_argument("--scanner", metavar="HEAD.toml", help="scanner model file (Scanner.save)")
    head.add_argument("--preset", help="scanner preset (chen-zhu-2016, zeng-1996)")
    p.add_argument("--separation", type=positive("mm"), metavar="MM", help="mirror separation for --preset (%(type)s)")
    p.add_argument("--units", choices=("mm", "m", "in"), help="units of the geometry file (overrides the file)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--controller", metavar="HOST:PORT", help="Modbus TCP controller: inputs = mirror feedback")
    src.add_argument("--inputs", metavar="CSV", help="targets CSV whose inputs are taken in click order")
    p.add_argument("--names", nargs="+", metavar="NAME", help="target names in click order (default: node ids or T1..)")
    p.add_argument("--out", required=True, metavar="CSV", help="targets file to write when the window closes")
    p.add_argument("--window-size", default="1280x800", metavar="WxH", help="window size, pixels")
    p.add_argument("--view", choices=("iso", "top"), default="iso", help="initial camera: isometric or from +z")
    p.add_argument("--screenshot", metavar="PNG", help="save the window's picture when it closes")
    from .beam_drive import add_drive_arguments

    add_drive_arguments(p)


def scanner_from(args) -> Scanner:
    if args.scanner:
        return Scanner.load(args.scanner)
    options = {} if args.separation is None else {"separation_mm": args.separation}
    return Scanner.from_preset(args.preset, **options)


def top_view(plotter) -> None:
    """Straight down the z axis (y up), parallel projection, fitted to the structure."""
    s = plotter.sldv.structure
    lo, hi = s.bounds[0::2], s.bounds[1::2]
    c = [(a + b) / 2 for a, b in zip(lo, hi)]
    plotter.camera_position = [(c[0], c[1], hi[2] + 10 * s.length), tuple(c), (0, 1, 0)]
    plotter.camera.parallel_projection = True
    w, h = plotter.window_size
    plotter.camera.parallel_scale = 0.6 * max(hi[1] - lo[1], (hi[0] - lo[0]) * h / w)


def build(plotter, args, scanner):
    """The registration scene on ``plotter``; returns (registration, feedback controller or None)."""
    from .feedback import MirrorFeedback, connect_controller
    from .geometry import load_structure

    poly, node_ids = load_structure(args.geometry, units=args.units)
    if "sldv_notes" in poly.field_data:
        kinds = poly.field_data["sldv_note_kinds"]
        for text, kind in zip(poly.field_data["sldv_notes"], kinds):
            note(str(text), with_errors=str(kind) == "implausible-size")  # most likely wrong units: join errors
    plotter.set_background("white")
    plotter.sldv.add_structure(poly, node_ids=node_ids, show_edges=True, edge_color=(0.7, 0.7, 0.7))
    controller = None
    if args.controller:
        controller = connect_controller(args.controller)
        source = MirrorFeedback(controller)
    else:
        source = args.inputs
    reg = plotter.sldv.register(scanner, inputs=source, names=args.names)
    if controller is not None:
        reg.drive = _drive(plotter, args, scanner, controller, reg)
    if args.view == "top":
        top_view(plotter)
    else:
        plotter.sldv.view_isometric(None)
    return reg, controller


def _check_drive(args) -> None:
    if args.targets and not args.controller:
        raise InputError("--targets is the list Return records from the controller; it needs --controller HOST:PORT")
    if args.targets and args.names:
        raise InputError("--targets names the targets itself: give --targets or --names, not both")
    from .beam_drive import read_known_targets

    # read before the window opens: a bad list is a one-line error, not a window to close
    args.known_targets = read_known_targets(args.targets) if args.targets else None


def _drive(plotter, args, scanner, controller, reg):
    """The beam drive of the window; with known targets, clicks aim the beam instead of recording."""
    from .beam_drive import BeamDrive, drive_options

    known = getattr(args, "known_targets", None)
    if known is not None:
        reg.detach()  # a click aims now; Return records the next known target
        reg.set_next_step("jog the beam onto it, Return records target")
    return BeamDrive(
        plotter,
        controller,
        scanner,
        pose=lambda: reg.result,
        targets=known,
        on_record=reg.add_recorded,
        recorded_names=lambda: reg.targets.names,
        aim_clicks=known is not None,
        options=drive_options(args),
    )


def run(args) -> int:
    import pyvista as pv

    from sldv_core.validation import output_file

    from .cli_render import window_size
    from .scene import write_text_atomic

    # Before the window opens: the clicks of a session must not be lost to a folder that refuses the file.
    output_file(args.out, "targets file")
    if args.screenshot:
        output_file(args.screenshot, "screenshot")
    size = window_size(args.window_size)
    _check_drive(args)
    if args.controller:
        from .beam_drive import drive_options

        drive_options(args)  # a bad step is said before the window opens
    scanner = scanner_from(args)
    plotter = pv.Plotter(window_size=size, title="sldv register")
    reg, controller = build(plotter, args, scanner)

    def finish(p):  # before the window closes: the picture, then the targets
        if args.screenshot:
            p.sldv.screenshot(args.screenshot)

    try:
        plotter.show(before_close_callback=finish)
    finally:
        if controller is not None:
            controller.close()
    if len(reg) == 0:
        raise InputError("no target was recorded: nothing written")
    write_text_atomic(args.out, reg.targets.to_csv())
    print(f"{len(reg)} targets written to {args.out}")
    if reg.result is not None:
        print(reg.result.summary())
    else:
        print(reg.status, file=sys.stderr)
    return 0
