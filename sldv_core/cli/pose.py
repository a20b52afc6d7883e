"""Estimate a head's pose from registration targets.

TARGETS.csv has '#' comment lines and a header name,x,y,z,vx,vy[,range0]:
coordinates in mm, vx and vy in the scanner's input unit, range0 a tape-measured
range guess in mm (used by chen-zhu-2016 and zeng-1996 only).

Exit status: 0 a pose, 1 an error, 2 a pose that is implausible (the beams
miss their targets by more than 20 mrad rms, or most targets disagree): the
result is still printed, with the reason, and the reason goes to stderr.

Examples:
  sldv pose targets.csv --preset chen-zhu-2016 --separation 34.5
  sldv pose targets.csv --scanner head.toml --format json
"""

from __future__ import annotations

import json
import math
import sys
import warnings

from ..exceptions import InputError
from ..pose import METHODS, PRESETS, PoseOptions, Scanner, estimate_pose, read_targets
from ._options import positive

NAME = "pose"
HELP = "estimate a head pose from a registration-target CSV file"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("targets", "scanner"), ())


def add_arguments(p) -> None:
    p.add_argument("targets", metavar="TARGETS.csv", help="registration targets")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", choices=sorted(PRESETS), help="scanner preset")
    src.add_argument("--scanner", metavar="FILE.toml", help="scanner description file")
    p.add_argument(
        "--separation", type=positive("mm"), metavar="MM", help="mirror separation (%(type)s; with --preset)"
    )
    p.add_argument("--method", choices=METHODS, default="ml", help="pose method (default: ml)")
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format")
    p.add_argument(
        "--input-sigma",
        type=positive("scanner input units"),
        metavar="UNITS",
        help="input noise std (%(type)s; default: estimated from residuals)",
    )
    p.add_argument("--target-sigma", type=positive("mm"), metavar="MM", help="target coordinate std (%(type)s; ml)")
    p.add_argument("--no-outliers", action="store_true", help="keep every target in the ml fit")
    p.add_argument(
        "--calibrate",
        default="",
        metavar="LIST",
        help="comma-separated scanner parameters to self-calibrate (ml): separation,gain_x,gain_y,offset_x,offset_y",
    )


def run(args) -> int:
    if args.separation is not None and args.scanner:
        raise InputError("--separation goes with --preset; a scanner file carries its own separation")
    if args.preset:
        scanner = Scanner.from_preset(args.preset, separation_mm=args.separation)
    else:
        scanner = Scanner.load(args.scanner)
    targets = read_targets(args.targets)
    calibrate = tuple(c.strip() for c in args.calibrate.split(",") if c.strip())
    for flag, value in (("--input-sigma", args.input_sigma), ("--target-sigma", args.target_sigma)):
        # named by the flag the user typed, not by the PoseOptions field it fills
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(f"{flag} must be a positive number; got {value:g}")
    try:
        options = PoseOptions(input_sigma=args.input_sigma, detect_outliers=not args.no_outliers, calibrate=calibrate)
    except InputError as exc:  # named by the flag the user typed, not by the PoseOptions field it fills
        text = str(exc)
        for field, flag in (("PoseOptions.calibrate", "--calibrate"), ("PoseOptions.input_sigma", "--input-sigma")):
            if text.startswith(field):
                text = flag + text[len(field) :]
        raise InputError(text) from None
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        result = estimate_pose(
            scanner,
            targets.points,
            targets.inputs,
            names=targets.names,
            method=args.method,
            initial_ranges=targets.initial_ranges,
            target_sigma_mm=args.target_sigma,
            options=options,
        )
    if args.format == "json":
        json.dump(result.to_dict(), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(f"targets: {args.targets} ({len(targets)} targets)")
        print(result.summary())
    if not result.plausible:
        print(f"sldv pose: warning: implausible pose: {result.implausible_reason}", file=sys.stderr)
        return 2
    return 0
