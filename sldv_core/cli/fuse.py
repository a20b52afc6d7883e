"""Fuse the campaign's line-of-sight spectra into the 3D ODS and store it in the campaign file.

Every placement (or those given with --placements) must be registered and
scanned; the lines of sight come from each measurement's scanner inputs and
the placement's pose, the uncertainty from the LDV noise (--ldv-sigma, or
the campaign's ldv_sigma_mm_s; without it, estimated from the residuals of
the points measured by more than 3 heads) and the pose covariances. Each
measurement's beam (its scanner inputs through its placement's pose) must
pass through the point it is stored under: those that miss it by more than
the tolerance (5 sigma of the pose and input uncertainty, at least 2 mm, or
--beam-tolerance) are named, in the output and with the result. The readings are
streamed in blocks of frequency lines and the result is written block by
block, replacing an earlier one when complete. Read it with `sldv export`
or `sldv report`.

Examples:
  sldv fuse run.sldv
  sldv fuse run.sldv --min-heads 4 --max-condition 50 --placements P1,P2,P3,P4

Progress goes to stderr (--quiet: none). Interrupted (Ctrl-C) or failed, it
leaves the campaign as it was: the earlier fused result, if any, stays.
"""

from __future__ import annotations

import sys

from ._options import at_least, positive

NAME = "fuse"
HELP = "fuse the line-of-sight spectra into the 3D ODS and store it in the campaign file"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ())


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file")
    p.add_argument(
        "--min-heads",
        type=at_least(3),
        default=3,
        metavar="N",
        help="fuse points measured by at least N placements (%(type)s; default: 3)",
    )
    p.add_argument(
        "--max-condition",
        type=at_least(1, kind=float),
        default=100.0,
        metavar="C",
        help="leave out points whose direction matrix has a larger condition number (%(type)s; default: 100)",
    )
    p.add_argument("--placements", metavar="P1,P2,...", help="placements to fuse (default: all)")
    p.add_argument(
        "--ldv-sigma",
        type=positive("mm/s"),
        metavar="MM_S",
        help="LDV noise std (%(type)s; default: the campaign's ldv_sigma_mm_s, else unweighted and estimated from "
        "the residuals where more than 3 placements measured a point)",
    )
    p.add_argument(
        "--beam-tolerance",
        type=positive("mm"),
        metavar="MM",
        help="name the measurements whose beam misses its point by more than MM (%(type)s; default: 5 sigma of "
        "the pose and input uncertainty, at least 2 mm)",
    )
    p.add_argument(
        "--lines-per-block",
        type=positive(kind=int),
        default=256,
        metavar="N",
        help="frequency lines fused at a time (%(type)s; bounds memory; default: 256)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..campaign import beam_lines, fuse_campaign_blocks
    from ..fusion import noise_estimated_note
    from ..progress import Progress
    from ._campaign_files import open_campaign

    pids = None if args.placements is None else [p.strip() for p in args.placements.split(",") if p.strip()]
    if pids == []:  # else the store would say "the campaign has 0", which it has not
        from ..exceptions import InputError

        raise InputError(f"--placements names no placement; got {args.placements!r} (give e.g. P1,P2,P3)")
    if args.beam_tolerance is not None and not 0 < args.beam_tolerance < float("inf"):
        from ..exceptions import InputError

        raise InputError(f"--beam-tolerance must be a positive number of mm; got {args.beam_tolerance:g}")
    shown = Progress(None if args.quiet else sys.stderr)
    with open_campaign(args.campaign) as camp:
        try:
            # Streamed: each block is stored as it is fused, so memory stays at about two blocks.
            blocks = fuse_campaign_blocks(
                camp,
                placement_ids=pids,
                min_heads=args.min_heads,
                max_condition=args.max_condition,
                ldv_sigma_mm_s=args.ldv_sigma,
                lines_per_block=args.lines_per_block,
                beam_tolerance_mm=args.beam_tolerance,
            )
            res = camp.store_fusion(blocks, progress=lambda k, n: shown.count("fused lines", k, n))
        except MemoryError as exc:
            raise MemoryError(f"{exc}; a smaller --lines-per-block (now {args.lines_per_block}) needs less") from None
    n_lines = len(res.frequency_hz)
    print(res.summary())
    if res.ldv_noise == "estimated":
        print(f"note: {noise_estimated_note(res.ldv_sigma_estimate_mm_s, res.ldv_sigma_dof)}")
    elif res.ldv_noise == "none":
        print(
            "note: LDV noise not given (--ldv-sigma) and not estimable (no point measured by more than 3 placements): "
            "equal weights, and the uncertainty holds the pose term only"
        )
    for line in beam_lines(res.info.get("beam_check")):
        print(line)
    print(
        f"stored the fused ODS in {args.campaign}: {int(res.fused.sum())} of {len(res.fused)} points, "
        f"{n_lines} frequency line{'s' if n_lines != 1 else ''}, {len(res.sign)} placements"
    )
    if not res.fused.any():  # stored, but an ODS of no point is a failure the user must see
        import re
        from collections import Counter

        words = {"seen by": "seen by too few heads", "condition number": "condition number above --max-condition"}
        kinds = Counter(words.get(k, k) for k in (re.split(r"\s*\d", r, maxsplit=1)[0] for r in res.reason if r))
        why = "; ".join(f"{n} {kind}" for kind, n in kinds.most_common())
        print(f"sldv fuse: error: no point was fused ({why})", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.fuse``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
