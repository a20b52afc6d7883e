"""Correlate a campaign's fused ODS with FE mode shapes: the MAC against every mode, and the best match.

FE.unv holds the modes (UFF datasets 55 or 2414, normal-mode analysis). The
campaign's points are matched to the FE nodes by id when every point id is a
node id, else by position to the nearest node of the FE file's own nodes
(datasets 15/2411, converted to mm): --match id|position forces one,
--tolerance MM rejects points farther than that from every node.

The fused ODS is the one stored in the campaign (`sldv fuse`) when there is
one, else it is fused here by fuse_campaign (--refuse always does that, with
--min-heads and --max-condition as `sldv fuse` takes them); --frequency picks
the nearest frequency line (default: every line).

Examples:
  sldv correlate run.sldv model.unv
  sldv correlate run.sldv model.unv --frequency 45.2 --format json
  sldv correlate run.sldv modes.uff --match position --tolerance 2
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from ..exceptions import InputError
from ._options import at_least, positive

NAME = "correlate"
HELP = "MAC between a campaign's fused ODS and the FE mode shapes of a UFF file"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign", "modes"), ())


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="CAMPAIGN", help="campaign file (.sldv)")
    p.add_argument("modes", metavar="FE.unv", help="UFF file with FE mode shapes (datasets 55 or 2414)")
    p.add_argument(
        "--frequency",
        type=positive("Hz"),
        metavar="HZ",
        help="the ODS line nearest this frequency (%(type)s; default: all)",
    )
    p.add_argument(
        "--match",
        choices=("auto", "id", "position"),
        default="auto",
        help="match points to FE nodes by id or by position (default: id when all ids are node ids)",
    )
    p.add_argument(
        "--tolerance", type=positive("mm"), metavar="MM", help="with position matching: largest distance (%(type)s)"
    )
    p.add_argument(
        "--units", choices=("mm", "m", "in"), help="units of the FE file's node coordinates (overrides its dataset 164)"
    )
    p.add_argument(
        "--min-heads",
        type=at_least(3),
        default=3,
        metavar="N",
        help="heads needed to fuse a point (%(type)s; default 3)",
    )
    p.add_argument(
        "--max-condition",
        type=at_least(1, kind=float),
        default=100.0,
        metavar="C",
        help="largest condition number of a fused point (%(type)s; default 100)",
    )
    p.add_argument("--refuse", action="store_true", help="fuse again even if the campaign stores a fused result")
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format (default: text)")


def stored_ods(campaign):
    """(point ids, velocity (n, 3, n_lines), frequency_hz) of the campaign's stored fusion, or None."""
    fusion = campaign.fusion() if callable(getattr(campaign, "fusion", None)) else None
    name = next((n for n in ("velocity", "ods") if fusion is not None and n in fusion.names), None)
    if name is None:
        return None
    vel = np.asarray(fusion.read(name))
    if vel.ndim == 2:
        vel = vel[:, :, None]
    if vel.ndim != 3 or vel.shape[:2] != (len(fusion.point_ids), 3):
        return None
    return list(fusion.point_ids), vel, np.asarray(fusion.frequency_hz, dtype=float)


def fused_ods(campaign, *, max_condition: float = 100.0, min_heads: int = 3):
    """(point ids, velocity (n_points, 3, n_lines), frequency_hz (n_lines,)) fused now by ``fuse_campaign``."""
    from ..campaign import fuse_campaign

    res = fuse_campaign(campaign, min_heads=min_heads, max_condition=max_condition)
    return list(res.point_ids), np.asarray(res.velocity), np.asarray(res.frequency_hz, dtype=float)


def run(args) -> int:
    from ..campaign import Campaign, stale_fusion
    from ..geometry import correlate, read_modes

    if args.frequency is not None and not (math.isfinite(args.frequency) and args.frequency > 0):
        raise InputError(f"--frequency must be a positive number of Hz; got {args.frequency:g}")
    modes = read_modes(args.modes, units=args.units)
    with Campaign.open(args.campaign, readonly=True) as campaign:
        stored = None if args.refuse else stored_ods(campaign)
        notes = []
        if stored is not None:
            point_ids, vel, freq = stored
            source = "stored fusion"
            notes.append(stale_fusion(campaign))
        else:
            point_ids, vel, freq = fused_ods(campaign, max_condition=args.max_condition, min_heads=args.min_heads)
            source = "fused now"
            if campaign.fusion() is not None:
                notes.append(f"fused now (--refuse): this is not the fusion {args.campaign} holds")
        notes = [n for n in notes if n]
        all_ids, all_points = list(campaign.point_ids), np.asarray(campaign.points)
        n_placements = len(campaign.placements)
    lines = range(len(freq))
    if args.frequency is not None:
        lines = [int(np.argmin(np.abs(freq - args.frequency)))]
    how = args.match
    if how == "auto":
        ids = set(str(int(i)) for i in modes.node_ids)
        how = "id" if all(str(p) in ids for p in point_ids) else "position"
    if how == "id":
        pts = point_ids
    else:
        where = {p: k for k, p in enumerate(all_ids)}
        pts = all_points[[where[p] for p in point_ids]]
    results = [
        correlate(vel[:, :, k], pts, modes, by=how, tolerance_mm=args.tolerance, frequency_hz=freq[k]) for k in lines
    ]
    if args.format == "json":
        json.dump(
            {
                "campaign": str(args.campaign),
                "modes": str(args.modes),
                "ods": source,
                "notes": notes,
                "lines": [r.to_dict() for r in results],
            },
            sys.stdout,
            indent=2,
        )
        sys.stdout.write("\n")
    else:
        print(f"campaign: {args.campaign} ({len(all_ids)} points, {n_placements} placements; ODS: {source})")
        for note in notes:
            print(f"note: {note}")
        print(modes.summary().splitlines()[0])
        for r in results:
            print(r.summary())
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.correlate``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
