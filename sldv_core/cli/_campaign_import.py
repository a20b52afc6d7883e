"""``sldv campaign import``: another instrument's readings of one placement, appended in one transaction.

  sldv campaign import RUN.sldv --placement P1 FILE
reads FILE (a CSV of complex spectra, or UFF 58 records by their suffix .uff/.unv) and
appends its readings to placement P1, which the import creates when it does not exist.
The CSV has a header and one row per point and frequency line:
point_id,frequency_hz,re,im and either vx,vy (the scanner inputs) or ex,ey,ez (the
unit beam direction from the point toward the head, structure frame). Readings with
beam directions need no scanner: the head is where the beams meet. Readings with
scanner inputs join a placement registered first with `sldv campaign add-placement`,
which gives its scanner and pose.

UFF 58 time series become readings at chosen lines: H1 over the --reference channel
(--frequencies), or a steady sine's amplitude (--sine HZ). The beams of UFF records come
from --beams CSV (point_id,vx,vy or point_id,ex,ey,ez), or else from each response
node's displacement coordinate system in the file, whose +Z is the beam.

Nothing is appended when any row is refused, unless --skip-bad: then the refused rows are
counted and named. See docs/campaign-workflow.md.

Examples:
  sldv campaign import run.sldv --placement H1 H1_spectra.csv
  sldv campaign import run.sldv --placement P1 P1.csv --velocity-unit m/s
  sldv campaign import run.sldv --placement R1 roving.uff --reference 999 --frequencies 45 90 --beams R1_beams.csv
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..exceptions import InputError
from ..geometry import UFF_SUFFIXES
from ._options import at_least, positive

__all__ = ["add_import_parser", "run_import"]

_UNITS = ("mm/s", "m/s", "in/s")


def add_import_parser(sub) -> None:
    """Add the ``import`` action to ``sldv campaign``'s subparsers."""
    imp = sub.add_parser(
        "import",
        help="append another instrument's readings of one placement (CSV of spectra or UFF 58)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    imp.add_argument("campaign", metavar="RUN.sldv", help="campaign file (changed in place)")
    imp.add_argument("file", metavar="FILE", help="the readings: .csv, or .uff/.unv (dataset 58)")
    imp.add_argument("--placement", required=True, metavar="ID", help="the placement that measured (made if missing)")
    imp.add_argument("--velocity-unit", choices=_UNITS, help="unit of the readings (default: mm/s; UFF: the records')")
    imp.add_argument("--beams", metavar="CSV", help="UFF: each point's beam, point_id,vx,vy or point_id,ex,ey,ez")
    imp.add_argument("--reference", metavar="CHANNEL", help="UFF time series: the reference's node or entity name")
    imp.add_argument(
        "--frequencies", type=positive("Hz"), nargs="+", metavar="HZ", help="UFF time series: lines for H1 (%(type)s)"
    )
    imp.add_argument("--sine", type=positive("Hz"), metavar="HZ", help="UFF time series of a steady sine (%(type)s)")
    imp.add_argument("--segment", type=at_least(8), metavar="N", help="H1: samples per Welch segment (%(type)s)")
    imp.add_argument(
        "--max-miss",
        type=at_least(0, "mm", kind=float),
        default=5.0,
        metavar="MM",
        help="beam directions: refuse beams that miss the head by more than MM (%(type)s; default 5)",
    )
    imp.add_argument("--resample", action="store_true", help="interpolate onto the other placements' lines")
    imp.add_argument("--skip-bad", action="store_true", help="CSV: leave refused rows out, counted and named")
    imp.add_argument("--replace", action="store_true", help="overwrite readings the placement already has")
    imp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    imp.set_defaults(action_func=run_import)


def run_import(args) -> int:
    """Read, check and append; print what was stored and what it rests on."""
    from ..campaign import read_readings_csv, read_readings_uff
    from ..progress import Progress
    from ._campaign_files import open_campaign

    path = Path(args.file)
    uff = path.suffix.lower() in UFF_SUFFIXES
    uff_only = [f for f, given in (("--beams", args.beams), ("--reference", args.reference),
                                   ("--frequencies", args.frequencies), ("--sine", args.sine),
                                   ("--segment", args.segment)) if given is not None]  # fmt: skip
    if uff_only and not uff:
        raise InputError(f"{', '.join(uff_only)} go{'es' if len(uff_only) == 1 else ''} with UFF readings, not a CSV")
    if args.skip_bad and uff:
        raise InputError("--skip-bad goes with a CSV; UFF records are refused whole")
    shown = Progress(None if args.quiet else sys.stderr)
    with open_campaign(args.campaign) as camp:
        camp.check_writable()  # before the readings are read: a large file is not read in vain
        if uff:
            readings = read_readings_uff(
                path,
                beams=args.beams,
                reference=args.reference,
                frequencies_hz=args.frequencies,
                sine_hz=args.sine,
                segment=args.segment,
                velocity_unit=args.velocity_unit,
            )
        else:
            readings = read_readings_csv(
                path,
                velocity_unit=args.velocity_unit or "mm/s",
                skip_bad=args.skip_bad,
                progress=lambda k, n: shown.count("rows read", k, n),
            )
        if readings.values.size >= 100_000:  # worth a word: a large append takes seconds
            shown.stage(f"appending {len(readings.point_ids)} readings to placement {args.placement} (one transaction)")
        summary = camp.import_measurements(
            args.placement,
            readings,
            resample=args.resample,
            max_miss_mm=args.max_miss,
            replace=args.replace,
        )
    print(summary.describe())
    return 0
