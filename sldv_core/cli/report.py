"""Print the report of a fused campaign: poses, coverage of each placement, fusion diagnostics.

The report `sldv demo` writes, without the comparison with a known truth
(a real campaign has none): per placement the pose, its uncertainty and
residuals and how many points it measured, and the measurements whose beam
misses the point they are stored under (the check `sldv fuse` made); then the
fused result's conditioning, the points not fused and why, and the median uncertainty.

Examples:
  sldv report run.sldv
  sldv report run.sldv --out report.txt
"""

from __future__ import annotations

import sys

NAME = "report"
HELP = "print the report of a fused campaign (poses, coverage, fusion diagnostics)"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ("out",))


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file (fused with `sldv fuse`)")
    p.add_argument("--out", metavar="FILE", help="also write the report to FILE")


def run(args) -> int:
    from pathlib import Path

    from ..atomic import atomic_write_text
    from ..campaign import beam_lines, campaign_result, coherence_summary, load_fusion, readings_source
    from ..validation import output_file
    from ..workflow import campaign_report
    from ._campaign_files import open_campaign

    if args.out:
        output_file(args.out, "report")  # before the work
    with open_campaign(args.campaign, readonly=True) as camp:
        if camp.fusion() is None:
            load_fusion(camp)  # the error that says to run sldv fuse first
        # the stored fusion, with its notes (out of date, no LDV noise); the report shows the first line
        fusion = campaign_result(camp, lines=slice(0, 1))
        n_lines = len(camp.fusion().frequency_hz) if hasattr(camp, "fusion") else 1
        coverage = [
            "Measurements",
            *(
                f"{pid}: {len(camp.measured_points(pid))} of {len(camp.point_ids)} points measured"
                + (f"; readings imported from {src}" if (src := readings_source(camp, pid)) else "")
                + (f"; {coh}" if (coh := coherence_summary(camp, pid)) else "")
                for pid in camp.placements
            ),
            # each measurement's beam through its placement's pose, against the point it is stored under
            *beam_lines((fusion.info or {}).get("beam_check")),
        ]
        text = campaign_report(
            camp,
            fusion,
            aim_text=coverage,
            files=[
                f"campaign file: {args.campaign}",
                f"fused result: {n_lines} frequency line{'s' if n_lines != 1 else ''}",
            ],
        )
    if args.out:
        atomic_write_text(Path(args.out), text)
    print(text, end="")
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.report``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
