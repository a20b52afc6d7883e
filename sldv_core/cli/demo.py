"""Run a whole 3D SLDV campaign on the simulated rig and report against the known truth.

A cantilever plate vibrates with a known 3D operational deflection shape; one
scanning head is set up in turn at three placements. For each: registration on
7 targets (pose by maximum likelihood with the known input noise), aiming at the
measurement grid (with a visibility check when VTK is installed), and the scan,
each measurement appended to the campaign file as it arrives. Then fusion of
the three line-of-sight velocities into the 3D ODS with its uncertainty (LDV
noise and pose covariances), a UFF export and a text report.

Writes into --out: campaign.sldv (SQLite campaign file), campaign.uff
(datasets 15, 55, 58), report.txt and, when an ODS renderer is installed
(pip install 'sldv[pyvista]'), ods.png: the fused ODS drawn off-screen.

Examples:
  sldv demo
  sldv demo --out /tmp/run --seed 3 --points 400 --quiet
  sldv demo --no-picture
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..demo import DEMO_NAME, NO_RENDERER_NOTE, PICTURE_NAME, render_picture, run_demo  # noqa: F401 (the command's names)
from ..progress import Progress
from ._options import at_least, between

NAME = "demo"
HELP = "run a whole campaign on the simulated rig (registration, aiming, scan, fusion, report)"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = ((), ())


def add_arguments(p) -> None:
    p.add_argument(
        "--out", metavar="DIR", default="./sldv-demo-output", help="output folder (default: ./sldv-demo-output)"
    )
    p.add_argument("--seed", type=at_least(0), default=0, help="seed of the simulation's noise (%(type)s; default: 0)")
    p.add_argument(
        "--points",
        type=between(1, 100000, kind=int),
        default=150,
        metavar="N",
        help="about how many measurement points on the plate (%(type)s; default: 150)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr and no report on stdout")
    p.add_argument(
        "--no-picture",
        dest="picture",
        action="store_false",
        help=f"do not render {PICTURE_NAME} (the ODS picture) even when a renderer is installed",
    )


def run(args) -> int:
    from ..exceptions import InputError

    if args.points < 1:
        raise InputError(f"--points must be at least 1; got {args.points}")
    if args.seed < 0:
        raise InputError(f"--seed must be an integer >= 0; got {args.seed}")
    progress = None if args.quiet else Progress(sys.stderr)
    result = run_demo(
        Path(args.out), seed=args.seed, n_points=args.points, progress=progress, picture=getattr(args, "picture", True)
    )
    if args.quiet:
        print(f"sldv demo: wrote {result['report_path']}")
    else:
        print(result["report"], end="")
    return 0
