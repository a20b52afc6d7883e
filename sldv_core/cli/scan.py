"""Scan one head placement through the scanner/LDV controller (Modbus TCP).

Drives aim -> settle -> measure for every point of SCANLIST.csv (as written by
the aiming step: order,point_id,vx,vy) and appends each measurement to OUT as
it arrives: a campaign file (sldv_core.campaign; the placement and the points
must already be in it) or, for OUT ending in .jsonl, a JSON-lines file. Points
already in OUT for this placement are skipped, so re-running an interrupted
scan resumes it. Into a campaign whose placement has a pose, each point is
checked as it is stored: the beam of the mirror feedback through the pose must
pass within the tolerance of the point (5 sigma of the pose and input
uncertainty, at least 2 mm, or --beam-tolerance). A point whose beam misses is
stored all the same, flagged (meta beam_miss) and named: the reading is real,
and it is the pose or the scan list that is wrong, which `sldv fuse` and
`sldv report` name again. Exit status: 0 all measured, 1 error (the link
failed; run again to resume), 3 some points gave unusable readings or beams
that miss their points (listed).

Examples:
  sldv scan head1.scan.csv --out test.sldv --placement P1 --port 5020
  sldv scan head1.scan.csv --out head1.jsonl --placement P1 --host 192.168.0.10 --port 502
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ._options import at_least, between, positive

NAME = "scan"
HELP = "scan one head's scan list through the Modbus controller into a campaign file (resumable)"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("scan_list", "map"), ("out",))
# the extra, and the packages that it installs that this command imports when it runs
EXTRA, REQUIRES = "modbus", ("pymodbus",)


def add_link_arguments(p) -> None:
    """Options shared by the subcommands that talk to the controller."""
    p.add_argument("--host", default="127.0.0.1", help="controller address (default: 127.0.0.1)")
    p.add_argument(
        "--port",
        type=between(1, 65535, kind=int),
        default=5020,
        help="controller Modbus TCP port (%(type)s; default: 5020)",
    )
    p.add_argument("--serial", metavar="DEVICE", help="use Modbus RTU on this serial device instead of TCP")
    p.add_argument(
        "--baudrate",
        type=positive("bits/s", kind=int),
        default=19200,
        help="serial baud rate with --serial (%(type)s; default: 19200)",
    )
    p.add_argument("--map", metavar="FILE.toml", help="register map (default: the built-in default map)")
    p.add_argument("--word-order", choices=("big", "little"), help="override the map's 32-bit word order")
    p.add_argument(
        "--device-id", type=between(0, 255, kind=int), help="Modbus device id (%(type)s; default: the map's)"
    )
    p.add_argument(
        "--timeout",
        type=positive("s"),
        default=1.0,
        metavar="S",
        help="reply timeout per request (%(type)s; default: 1)",
    )
    p.add_argument(
        "--retries",
        type=at_least(0),
        default=3,
        help="retries of a failed request, with reconnect (%(type)s; default: 3)",
    )


def controller_from(args, **options):
    """The ScannerController the link options ask for; ``options`` are more ControllerOptions fields."""
    from ..exceptions import InputError
    from ..modbus.client import ScannerController  # imported here: `sldv --help` starts without pymodbus
    from ..modbus.options import ControllerOptions
    from ..modbus.regmap import RegisterMap

    if not 1 <= args.port <= 65535:
        raise InputError(f"--port must be 1..65535; got {args.port}")
    if args.device_id is not None and not 0 <= args.device_id <= 255:
        raise InputError(f"--device-id must be 0..255; got {args.device_id}")
    if args.baudrate <= 0:
        raise InputError(f"--baudrate must be a positive number of bits/s; got {args.baudrate}")
    # named by their options here; ControllerOptions checks the same and names its fields
    if not 0 < args.timeout < math.inf:
        raise InputError(f"--timeout must be a positive number of seconds; got {args.timeout:g}")
    if args.retries < 0:
        raise InputError(f"--retries must be an integer >= 0; got {args.retries}")
    for flag, key in (
        ("--tolerance", "tolerance_v"),
        ("--settle-timeout", "settle_timeout_s"),
        ("--measure-timeout", "measure_timeout_s"),
    ):
        if key in options and not 0 < options[key] < math.inf:
            raise InputError(f"{flag} must be a positive number; got {options[key]:g}")
    rmap = RegisterMap.load(args.map) if args.map else RegisterMap.default()
    if args.word_order:
        rmap = rmap.with_word_order(args.word_order)
    return ScannerController(
        args.host,
        args.port,
        register_map=rmap,
        device_id=args.device_id,
        serial_port=args.serial,
        options=ControllerOptions(timeout_s=args.timeout, retries=args.retries, baudrate=args.baudrate, **options),
    )


def add_arguments(p) -> None:
    p.add_argument("scan_list", metavar="SCANLIST.csv", help="scan list of the head (order,point_id,vx,vy)")
    p.add_argument("--out", required=True, metavar="FILE", help="campaign file, or FILE.jsonl")
    p.add_argument("--placement", required=True, metavar="ID", help="placement id the measurements belong to")
    add_link_arguments(p)
    p.add_argument(
        "--tolerance",
        type=positive("V"),
        default=0.01,
        metavar="V",
        help="aim tolerance of the feedback (%(type)s; default: 0.01)",
    )
    p.add_argument(
        "--settle-timeout",
        type=positive("s"),
        default=5.0,
        metavar="S",
        help="longest wait to settle (%(type)s; default: 5)",
    )
    p.add_argument(
        "--measure-timeout",
        type=positive("s"),
        default=5.0,
        metavar="S",
        help="longest wait for a new measurement (%(type)s; default: 5)",
    )
    p.add_argument(
        "--on-bad", choices=("skip", "raise"), default="skip", help="unusable reading: skip the point (default) or stop"
    )
    p.add_argument(
        "--beam-tolerance",
        type=positive("mm"),
        metavar="MM",
        help="flag a point whose beam misses it by more than MM (%(type)s; default: 5 sigma of the pose and input "
        "uncertainty, at least 2 mm)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def open_sink(path):
    """A JsonLinesSink for *.jsonl, else the campaign file opened for appends."""
    from ..validation import output_file

    p = Path(path)
    if p.suffix == ".jsonl":
        from ..modbus.runner import JsonLinesSink

        return JsonLinesSink(output_file(p, "JSON-lines file", atomic=False))  # appended in place
    from ..campaign import Campaign
    from ..exceptions import FileFormatError

    if p.is_dir():
        raise FileFormatError(f"{p}: is a folder, not a campaign file")
    campaign = Campaign.open(p)
    try:
        campaign.check_writable()  # before the mirrors move: a read-only or locked file fails now
    except BaseException:
        campaign.close()
        raise
    return campaign


def run(args) -> int:
    from ..aiming import read_scan_list
    from ..exceptions import InputError
    from ..modbus.runner import run_scan

    if args.beam_tolerance is not None and not 0 < args.beam_tolerance < math.inf:  # before the file is opened
        raise InputError(f"--beam-tolerance must be a positive number of mm; got {args.beam_tolerance:g}")
    scan_list = read_scan_list(args.scan_list)
    if scan_list.placement_id is not None and scan_list.placement_id != args.placement:
        raise InputError(
            f"{args.scan_list}: was aimed for placement {scan_list.placement_id}, not {args.placement}: its readings "
            f"would be stored as {args.placement}'s; give --placement {scan_list.placement_id}, or aim {args.placement}"
        )
    sink = open_sink(args.out)
    identity = getattr(sink, "identity", None)
    if scan_list.campaign is not None and callable(identity) and identity() != scan_list.campaign:
        sink.close()
        raise InputError(
            f"{args.scan_list}: was aimed in the campaign {scan_list.campaign}, not in {args.out} ({identity()})"
        )
    n = len(scan_list)
    try:
        check = _beam_check(args, sink)
    except BaseException:
        sink.close()
        raise

    def progress(k, total, pid, m):
        if not args.quiet:
            print(
                f"[{k}/{total}] {pid}: {m.amplitude_mm_s:.4g} mm/s at {m.phase_deg:.1f} deg "
                f"(signal {m.signal_level:.0f} %)",
                file=sys.stderr,
                flush=True,
            )

    try:
        with controller_from(
            args,
            tolerance_v=args.tolerance,
            settle_timeout_s=args.settle_timeout,
            measure_timeout_s=args.measure_timeout,
        ) as ctl:
            report = run_scan(ctl, scan_list, sink, args.placement, progress=progress, on_bad=args.on_bad, check=check)
    finally:
        close = getattr(sink, "close", None)
        if close:
            close()
    print(report.summary())
    if n and not args.quiet:
        print(f"{report.points_per_s:.1f} points/s", file=sys.stderr)
    return 0 if report.complete and not report.beam_misses else 3


def _beam_check(args, sink):
    """The check of each stored point's beam against its point, or None (said) when there is nothing to check."""
    from ..campaign import Campaign, beam_checker

    if not isinstance(sink, Campaign):
        return None  # a JSON-lines file holds no pose: `sldv fuse` checks the beams once they are in a campaign
    if args.placement not in sink.placements:
        return None  # the store names the unknown placement on the first append
    found = beam_checker(sink, args.placement, tolerance_mm=args.beam_tolerance)
    if found is None:
        print(
            f"sldv scan: note: placement {args.placement} has no pose yet: the beams are not checked against "
            "their points (`sldv fuse` checks them once it is registered)",
            file=sys.stderr,
        )
        return None

    def check(point_id, feedback):
        miss = found(point_id, feedback)
        if miss is None:
            return None
        why = (
            f"its beam passes {miss.miss_mm:.3g} mm from the point (tolerance {miss.tolerance_mm:.3g} mm): "
            "stored, flagged"
        )
        if not args.quiet:
            print(f"sldv scan: {args.placement} point {point_id}: {why}", file=sys.stderr, flush=True)
        return why

    return check


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.scan``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
