"""Aim a registered placement at the campaign's measurement points and write its scan list.

Uses the placement's stored pose and scanner and the campaign's own mesh:
points hidden behind the structure, outside the scanner's limits or at
grazing incidence are left out (listed as "# skipped" lines). The scan list
(order,point_id,vx,vy, in path order) is what `sldv scan` reads.

Examples:
  sldv aim run.sldv --placement P1 --out P1.scan.csv
  sldv aim run.sldv --placement P2 --out P2.scan.csv --max-incidence 60
"""

from __future__ import annotations

import sys

from ._options import between

NAME = "aim"
HELP = "write a placement's scan list: inputs for each visible measurement point, in path order"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ("out",))


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file")
    p.add_argument("--placement", required=True, metavar="ID", help="registered placement to aim")
    p.add_argument("--out", required=True, metavar="SCANLIST.csv", help="scan list to write")
    p.add_argument(
        "--max-incidence",
        type=between(0, 90, "degrees"),
        default=75.0,
        metavar="DEG",
        help="leave out points hit at a larger angle from their normal (%(type)s; default: 75)",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "vtk", "numpy"),
        default="auto",
        help="ray casting for visibility: VTK when installed (auto), or numpy",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..progress import Progress
    from ..validation import output_file
    from ..workflow import aim_lines, aim_placement
    from ._campaign_files import open_campaign

    output_file(args.out, "scan list")  # before the work
    with open_campaign(args.campaign, readonly=True) as camp:
        shown = Progress(None if args.quiet else sys.stderr)
        ar, scan = aim_placement(
            camp,
            args.placement,
            max_incidence_deg=args.max_incidence,
            engine=args.engine,
            progress=lambda k, n: shown.count("points checked for visibility", k, n),
        )
        visibility = "no mesh: visibility not checked" if camp.mesh is None else "visibility against the campaign mesh"
    scan.save(args.out)
    print(aim_lines(args.placement, ar))
    print(f"wrote {args.out}: {len(scan)} points to scan ({visibility})")
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.aim``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
