"""Plan where to set the head down before the test: coverage first, then the predicted uncertainty.

Reads the structure (--geometry: any format sldv reads) and the measurement
points (a CSV of x,y,z[,nx,ny,nz] with an optional id column and header, or
the geometry's nodes), searches the allowed room for placements at which every
point is seen by at least 3 heads within the incidence limit and the fused
velocity is the most precise, and prints each head's position and aim point,
the coverage and the condition numbers, and where to put each tripod in words.
The objective and the search are described in docs/planning.md.

Examples:
  sldv plan --geometry plate.obj --points points.csv
  sldv plan --geometry plate.unv --points-from-nodes --room -2500 -2500 300 2800 2700 3000 --format json
  sldv plan --geometry part.stl --units m --points grid.csv --heads 4 --standoff 1200 2500 --max-incidence 60
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from ._options import add_node_frames, at_least, between, number, positive, say_notes
from ._sizes import add_size_arguments

NAME = "plan"
HELP = "plan head placements for a structure: coverage, conditioning and predicted uncertainty"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("geometry", "points", "targets", "scanner"), ())


def add_arguments(p) -> None:
    p.add_argument("--geometry", metavar="FILE", required=True, help="structure geometry (mesh file)")
    p.add_argument(
        "--units", metavar="U", default=None, help="length unit of the geometry file (default: its own, else mm)"
    )
    add_node_frames(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--points", metavar="CSV", help="measurement points: [id,]x,y,z[,nx,ny,nz] in mm")
    src.add_argument("--points-from-nodes", action="store_true", help="measure at the geometry's nodes")
    p.add_argument(
        "--targets",
        metavar="CSV",
        default=None,
        help="registration targets, name,x,y,z (mm): each head must see 4; gives the pose uncertainty",
    )
    p.add_argument(
        "--heads",
        type=between(3, 100, kind=int),
        default=3,
        metavar="N",
        help="number of placements (%(type)s; default: 3)",
    )
    p.add_argument(
        "--room",
        type=number(unit="mm"),
        nargs=6,
        action="append",
        metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
        help="a box where a tripod may stand (%(type)s); repeat for several (default: around the structure)",
    )
    p.add_argument(
        "--standoff",
        type=positive("mm"),
        nargs=2,
        default=(1000.0, 3000.0),
        metavar=("MIN", "MAX"),
        help="distance from a head to the points' centre (%(type)s, MIN <= MAX; default: 1000 3000)",
    )
    p.add_argument(
        "--max-incidence",
        type=between(0, 90, "degrees", high_open=True),
        default=70.0,
        metavar="DEG",
        help="incidence limit (%(type)s; default: 70)",
    )
    p.add_argument("--scanner", metavar="TOML", default=None, help="scanner file (default: chen-zhu-2016 preset)")
    p.add_argument(
        "--max-condition",
        type=at_least(1, kind=float),
        default=100.0,
        metavar="C",
        help="a point counts as covered only with a condition number <= C (%(type)s, as `sldv fuse` "
        "fuses it; default: 100); a smaller C asks for better-spread lines of sight",
    )
    p.add_argument(
        "--no-more-heads",
        dest="more_heads",
        action="store_false",
        help="when some points stay uncovered, do not try plans with up to 3 more heads",
    )
    p.add_argument("--seed", type=at_least(0), default=0, help="seed of the search (%(type)s; default: 0)")
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format (default: text)")
    p.add_argument("--verbose", action="store_true", help="progress on stderr (always, past --max-points)")
    add_size_arguments(p, "plan for")


def run(args) -> int:
    from ..exceptions import InputError
    from ..geometry import read_geometry
    from ..planning import PlanOptions, plan_placements
    from ..pose import Scanner
    from ..progress import duration
    from ..workflow import read_points_table
    from ._sizes import PLAN_BYTES_PER_POINT, PLAN_FIXED_SECONDS, PLAN_SECONDS_PER_POINT, check_points

    if args.heads < 3:
        raise InputError(f"--heads must be at least 3 (fusion needs three lines of sight per point); got {args.heads}")
    if not (args.max_condition >= 1.0):  # NaN too; a condition number is never below 1
        raise InputError(f"--max-condition must be a number >= 1; got {args.max_condition}")
    # named by their options here; the same checks in PlanOptions name its fields
    lo, hi = args.standoff
    if not (0 < lo <= hi < math.inf):
        raise InputError(f"--standoff must be MIN MAX with 0 < MIN <= MAX, mm; got {lo:g} {hi:g}")
    if not (0 <= args.max_incidence < 90):
        raise InputError(f"--max-incidence must be a number of degrees in [0, 90); got {args.max_incidence:g}")
    if args.seed < 0:
        raise InputError(f"--seed must be an integer >= 0; got {args.seed}")
    geometry = read_geometry(args.geometry, units=args.units, node_frames=args.node_frames)
    say_notes("plan", geometry)  # no units declared, an implausible size, frames
    if args.points_from_nodes:
        points = np.asarray(geometry.nodes, dtype=float)
        point_ids = [str(int(n)) for n in geometry.node_ids]
        if len(points) == 0:
            raise InputError(f"{args.geometry}: the geometry has no nodes to measure at")
        normals = geometry.mesh.vertex_normals() if geometry.mesh is not None else None
        if normals is not None and np.any(np.linalg.norm(normals, axis=1) == 0):
            normals = None  # nodes on no triangle (lines only): let the planner find the nearest face
    else:
        table = read_points_table(args.points)
        points, normals, point_ids = table.xyz, table.normals, table.ids
    large = check_points(
        "plan",
        len(points),
        what=f"{'--points-from-nodes of ' + str(args.geometry) if args.points_from_nodes else args.points}",
        max_points=args.max_points,
        yes=args.yes,
        seconds_per_point=PLAN_SECONDS_PER_POINT,
        memory_bytes_per_point=PLAN_BYTES_PER_POINT,
        fixed_seconds=PLAN_FIXED_SECONDS,
    )
    targets = None
    if args.targets:
        table = read_points_table(args.targets)
        names, tpts = table.ids, table.xyz
        from ..sim import TargetPoints

        targets = TargetPoints(names, tpts)
    scanner = Scanner.load(args.scanner) if args.scanner else None
    progress = None
    if (args.verbose or large) and not args.quiet:
        start, expected = time.monotonic(), PLAN_FIXED_SECONDS + len(points) * PLAN_SECONDS_PER_POINT

        def progress(text):
            left = expected - (time.monotonic() - start)  # of the estimate said before the work
            more = f" (about {duration(left)} left)" if large and left > 0 and not text.startswith("done") else ""
            print(f"sldv plan: {text}{more}", file=sys.stderr, flush=True)

    def plan_with(n_heads: int):
        options = PlanOptions(
            n_heads=n_heads,
            standoff_mm=tuple(args.standoff),
            max_incidence_deg=args.max_incidence,
            seed=args.seed,
            max_condition=args.max_condition,
        )
        return plan_placements(
            geometry,
            points,
            normals,
            room=args.room,
            scanner=scanner,
            targets=targets,
            point_ids=point_ids,
            options=options,
            progress=progress,
        )

    plan = plan_with(args.heads)
    more = more_heads(plan, plan_with, args.heads) if args.more_heads else None
    if args.format == "json":
        from ._rig_out import geometry_stamp

        out = plan.to_dict()
        out["geometry"] = geometry_stamp(geometry)  # `sldv controller-sim --plan` refuses another structure's plan
        out["more_heads"] = (
            None
            if more is None
            else {
                "heads": len(more.heads),
                "coverage": float(more.coverage),
                "points_covered": int(more.covered.sum()),
                "condition_median": float(more.condition_median),
            }
        )
        print(json.dumps(out, indent=2))
    else:
        print(plan.summary())
        if more is not None:
            print(more_heads_line(plan, more))
    return 0


def more_heads(plan, plan_with, n_heads: int, *, at_most: int = 3):
    """When ``plan`` leaves points uncovered (a closed structure seen from 3 heads does), the plan
    with up to ``at_most`` more heads that covers the most (the first that covers every point), or
    None when none covers more."""
    if plan.covered.all():
        return None
    best = plan
    for extra in range(1, at_most + 1):
        trial = plan_with(n_heads + extra)
        if trial.covered.sum() > best.covered.sum():
            best = trial
        if trial.covered.all():
            break
    return None if best is plan else best


def more_heads_line(plan, more) -> str:
    n = len(more.heads)
    return (
        f"more heads: {len(plan.heads)} heads leave {int((~plan.covered).sum())} points uncovered; {n} heads "
        f"cover {int(more.covered.sum())}/{len(more.points)} (condition median {more.condition_median:.3f}): "
        f"rerun with --heads {n}"
    )
