"""Fill a registration-target list from the mirror feedback while you aim at each target.

For each target (--target NAME X Y Z, repeatable, or --targets FILE.csv with
name,x,y,z columns), aim the beam at it with the controller's own means
(joystick, vendor software) and press Enter; the helper then averages
--samples readings of the mirror feedback with the settled bit set and writes
TARGETS.csv (name,x,y,z,vx,vy) for `sldv pose`. Prompts go to stderr. With
--interval S it does not wait for Enter but records every S seconds.

Examples:
  sldv register-targets --targets plate_targets.csv --out head1_targets.csv --port 5020
  sldv register-targets --target T1 0 0 0 --target T2 300 0 0 --target T3 0 200 0 --out t.csv
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

from ..exceptions import FileFormatError, InputError
from ._options import at_least, between
from .scan import add_link_arguments, controller_from

NAME = "register-targets"
HELP = "record the mirror feedback on each registration target into a target CSV for `sldv pose`"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("targets", "map"), ("out",))
EXTRA, REQUIRES = "modbus", ("pymodbus",)


def add_arguments(p) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--target",
        nargs=4,
        action="append",
        metavar=("NAME", "X", "Y", "Z"),
        help="a target and its structure coordinates, mm (repeatable)",
    )
    src.add_argument("--targets", metavar="FILE.csv", help="CSV with name,x,y,z columns ('#' comments)")
    p.add_argument("--out", required=True, metavar="TARGETS.csv", help="target file to write")
    add_link_arguments(p)
    p.add_argument(
        "--samples",
        type=between(1, 10000, kind=int),
        default=5,
        help="feedback readings averaged per target (%(type)s; default: 5)",
    )
    p.add_argument(
        "--interval",
        type=at_least(0, "s", kind=float),
        metavar="S",
        help="record every S seconds instead of on Enter (%(type)s)",
    )


def read_target_names(path):
    """The ``name,x,y,z`` rows of a targets list (strings), checked; shared with the viewer's beam drive."""
    from ..validation import read_text, repeated_column

    p = Path(path)
    lines = [s for s in read_text(p, "targets file").splitlines() if s.strip() and not s.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    twice = repeated_column([c.strip() for c in rows[0]]) if rows else None
    if twice is not None:
        raise FileFormatError(f"{p}: column {twice!r} appears twice in the header")
    if not rows or [c.strip() for c in rows[0][:4]] != ["name", "x", "y", "z"]:
        raise FileFormatError(f"{p}: expected a header starting name,x,y,z")
    out = []
    for k, row in enumerate(rows[1:], start=2):
        if len(row) < 4:
            raise FileFormatError(f"{p}, row {k}: expected name,x,y,z; got {row}")
        out.append(row[:4])
    return out


def run(args) -> int:
    import numpy as np

    from ..atomic import atomic_write_text
    from ..modbus.runner import record_targets
    from ..validation import output_file

    rows = args.target if args.target else read_target_names(args.targets)
    out = output_file(args.out, "targets file")  # before anyone aims at a target
    if args.samples < 1:
        raise InputError(f"--samples must be at least 1; got {args.samples}")
    if args.interval is not None and not args.interval >= 0:
        raise InputError(f"--interval must be a number of seconds >= 0; got {args.interval:g}")
    try:
        names = [r[0] for r in rows]
        points = np.array([[float(c) for c in r[1:4]] for r in rows])
    except ValueError as exc:
        raise InputError(f"target coordinates must be numbers (mm): {exc}") from None

    def wait(name, k):
        x, y, z = points[k]
        if args.interval is not None:
            print(
                f"[{k + 1}/{len(names)}] aim at {name} ({x:g}, {y:g}, {z:g} mm); recording in {args.interval:g} s",
                file=sys.stderr,
                flush=True,
            )
            time.sleep(args.interval)
            return
        print(
            f"[{k + 1}/{len(names)}] aim at {name} ({x:g}, {y:g}, {z:g} mm) and press Enter",
            file=sys.stderr,
            flush=True,
        )
        if not sys.stdin.readline():
            raise InputError(f"input ended before target {name!r} was recorded")

    with controller_from(args) as ctl:
        ts = record_targets(ctl, names, points, wait=wait, samples=args.samples)
    atomic_write_text(out, "# sldv register-targets: inputs = mirror feedback, V\n" + ts.to_csv())
    for n, (vx, vy) in zip(ts.names, ts.inputs):
        print(f"{n}: {vx:.5f} {vy:.5f} V")
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.register_targets``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
