"""Benchmark: placement planning time on a 50 000-triangle mesh (targets: 150 points < 10 s, 2 000 < 60 s).

The demo's plate in its clamp, meshed finely (about 50 000 triangles), with a
room above it and the demo's seven registration targets. Prints, for 150 and
for 2 000 points on the top face: the wall time of :func:`sldv_core.plan_placements`
with the default options, the candidates and head evaluations, the coverage and
the condition numbers; and, beside them, the demo's own three heads (the
symmetric placement) evaluated on the same points.
Run: ``python benchmarks/planning_speed.py [--engine auto|vtk|numpy]`` (VTK makes the ray casting fast).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from sldv_core import PlanOptions, SimulatedRig, plan_placements  # noqa: E402
from sldv_core.sim import plate_mesh  # noqa: E402

ROOM = [[-2500.0, -2500.0, 300.0], [2800.0, 2700.0, 3000.0]]


def grid(n: int) -> np.ndarray:
    nx = int(round(np.sqrt(n * 1.5)))
    ny = int(np.ceil(n / nx))
    gx = (np.arange(nx) + 0.5) / nx * 280.0 + 15.0
    gy = (np.arange(ny) + 0.5) / ny * 180.0 + 10.0
    return np.array([(x, y, 0.0) for x in gx for y in gy])[:n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="auto", choices=("auto", "vtk", "numpy"))
    args = ap.parse_args()
    mesh = plate_mesh(nx=125, ny=100)
    rig = SimulatedRig.default(seed=0)
    print(
        f"mesh: plate 300 x 200 x 5 mm in its clamp, {mesh.n_faces} triangles; room above the plate "
        f"{ROOM}; standoff 1000-3000 mm; incidence <= 70 deg; 7 registration targets"
    )
    print(
        f"{'points':>7} {'time s':>8} {'candidates':>10} {'evaluations':>11} {'coverage':>9} "
        f"{'cond median':>11} {'cond worst':>10} {'demo coverage':>13} {'demo cond median':>16}"
    )
    for n in (150, 2000):
        pts = grid(n)
        normals = np.tile([0.0, 0.0, 1.0], (n, 1))
        t = time.perf_counter()
        plan = plan_placements(
            mesh, pts, normals, room=ROOM, targets=rig.targets, options=PlanOptions(engine=args.engine)
        )
        wall = time.perf_counter() - t
        demo = plan_placements(
            mesh, pts, normals, existing=rig.heads, targets=rig.targets, options=PlanOptions(engine=args.engine)
        )
        d = plan.diagnostics
        print(
            f"{n:7d} {wall:8.2f} {d['candidates']:10d} {d['evaluated']:11d} {plan.coverage:9.3f} "
            f"{plan.condition_median:11.3f} {plan.condition_max:10.3f} {demo.coverage:13.3f} "
            f"{demo.condition_median:16.3f}"
        )
    print(f"ray casting: {d['engine']}")


if __name__ == "__main__":
    main()
