"""Benchmark: ``plan_placements`` for 150 and 2 000 points, beside its bound from the same run (target 1.5 times).

The demo's plate in its clamp, meshed finely (50 980 triangles), with a room
above it and the demo's seven registration targets; default options (seed 0).
The bound is what the planner cannot do without: the rays it casts, at the
bare ``vtkStaticCellLocator`` loop's speed (the recorded segments cast again
on prebuilt Python lists, after each run), its closest-point queries (points
on the mesh, their normals), and its exchange scoring as it ran (the time
inside :func:`~sldv_core.planning._search.exchange` and the refinement's
``batch_scores``, measured by timers wrapped around them). Prints the median
and the spread (min-max) of several runs, and checks that the work was real:
three heads, the coverage, and the bare loop's blocked count equal to the
planner's hidden count for the same segments. Also prints the planner's own ray casting (its
``visible_from`` calls, timed) against the bare ray loop over the same segments.
Run: ``python benchmarks/planning_speed.py [--runs N]`` (needs VTK).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from sldv_core import PlanOptions, SimulatedRig, plan_placements  # noqa: E402
from sldv_core.geometry import default_tolerance_mm, mesh_locator  # noqa: E402
from sldv_core.planning import _search as ps  # noqa: E402
from sldv_core.sim import plate_mesh  # noqa: E402

ROOM = [[-2500.0, -2500.0, 300.0], [2800.0, 2700.0, 3000.0]]
TARGET = 1.5


def grid(n: int) -> np.ndarray:
    nx = int(round(np.sqrt(n * 1.5)))
    ny = int(np.ceil(n / nx))
    gx = (np.arange(nx) + 0.5) / nx * 280.0 + 15.0
    gy = (np.arange(ny) + 0.5) / ny * 180.0 + 10.0
    return np.array([(x, y, 0.0) for x in gx for y in gy])[:n]


class Recorder:
    """Timers around the planner's scoring, and a record of the segments it casts (with their answers)."""

    def __init__(self) -> None:
        self.vis, self.exch, self.batch = ps.visible_from, ps.exchange, ps.batch_scores
        self.reset()

    def reset(self) -> None:
        self.segments, self.hidden, self.scoring, self.depth, self.casting = [], 0, 0.0, 0, 0.0

    def _timed(self, fn):
        def wrapper(*args, **kwargs):
            self.depth += 1
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.depth -= 1
                if self.depth == 0:  # the refinement's batch_scores; exchange's own ones are inside it
                    self.scoring += time.perf_counter() - t

        return wrapper

    def __enter__(self) -> Recorder:
        def visible(mesh, origins, points, **kw):
            t = time.perf_counter()
            out = self.vis(mesh, origins, points, **kw)
            self.casting += time.perf_counter() - t
            self.segments.append((origins, points))  # fresh arrays already: no copy inside the clock
            self.hidden += int((~out).sum())
            return out

        ps.visible_from, ps.exchange, ps.batch_scores = visible, self._timed(self.exch), self._timed(self.batch)
        return self

    def __exit__(self, *exc) -> None:
        ps.visible_from, ps.exchange, ps.batch_scores = self.vis, self.exch, self.batch


def bare(mesh, segments, points) -> tuple[float, float, int, int]:
    """Cast the recorded segments, then the closest-point queries, with the bare locator.

    Returns (ray seconds, closest-point seconds, blocked count, rays).
    """
    from vtkmodules.vtkCommonCore import reference
    from vtkmodules.vtkCommonDataModel import vtkGenericCell

    loc, _poly = mesh_locator(mesh)
    tol = default_tolerance_mm(mesh)
    lists = []
    for o, p in segments:  # the ends as visible_from makes them: tol short of each point
        seg = p - o
        length = np.linalg.norm(seg, axis=1)
        live = length > tol
        ends = o[live] + seg[live] * ((length[live] - tol) / length[live])[:, None]
        lists.append((o[live].tolist(), ends.tolist()))
    t, sub, cid, d2 = reference(0.0), reference(0), reference(0), reference(0.0)
    x, pc, closest = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    cell = vtkGenericCell()
    qs = points.tolist()
    blocked = rays = 0
    t0 = time.perf_counter()
    for starts, stops in lists:
        for a, b in zip(starts, stops):
            blocked += loc.IntersectWithLine(a, b, 1e-12, t, x, pc, sub, cid, cell)
        rays += len(starts)
    t1 = time.perf_counter()
    for q in qs:
        loc.FindClosestPoint(q, closest, cell, cid, sub, d2)
    return t1 - t0, time.perf_counter() - t1, blocked, rays


def spread(xs: list) -> str:
    return f"{statistics.median(xs):.2f} s ({min(xs):.2f}-{max(xs):.2f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    mesh = plate_mesh(nx=125, ny=100)
    rig = SimulatedRig.default(seed=0)
    mesh_locator(mesh)  # built once, outside the clock, as in a session that aims and plans
    print(
        f"mesh: plate 300 x 200 x 5 mm in its clamp, {mesh.n_faces} triangles; room {ROOM}; "
        f"default PlanOptions (3 heads, seed 0); 7 registration targets; {args.runs} runs, median (min-max)"
    )
    for n in (150, 2000):
        pts = grid(n)
        normals = np.tile([0.0, 0.0, 1.0], (n, 1))
        walls, bounds, rays_s, scoring, plans, casting = [], [], [], [], [], []
        rec = Recorder()
        for _ in range(args.runs):
            rec.reset()
            with rec:
                t = time.perf_counter()
                plan = plan_placements(mesh, pts, normals, room=ROOM, targets=rig.targets, options=PlanOptions())
                walls.append(time.perf_counter() - t)
            ray_s, near_s, blocked, rays = bare(mesh, rec.segments, pts)
            # the work was real: three heads placed, the points covered, the same rays blocked
            assert len(plan.heads) == 3 and plan.coverage > 0.9, (len(plan.heads), plan.coverage)
            assert blocked == rec.hidden and rays > 10_000, (blocked, rec.hidden, rays)
            rays_s.append(ray_s + near_s)
            scoring.append(rec.scoring)
            bounds.append(ray_s + near_s + rec.scoring)
            casting.append(rec.casting / ray_s)
            plans.append(np.array([h.position_mm for h in plan.heads]))
        assert all(np.array_equal(p, plans[0]) for p in plans), "the same seed gave different plans"
        ratio = statistics.median(walls) / statistics.median(bounds)
        print(
            f"{n:5d} points: plan {spread(walls)}; bound {spread(bounds)} = bare rays {spread(rays_s)} "
            f"({rays} segments, {blocked} blocked) + exchange scoring {spread(scoring)}; "
            f"x{ratio:.2f} (target {TARGET}); coverage {plan.coverage:.3f}, "
            f"condition median {plan.condition_median:.3f}, {plan.diagnostics['evaluated']} head evaluations"
        )
        print(
            f"       its ray casting (visible_from as the planner calls it) / the bare ray loop: "
            f"x{statistics.median(casting):.2f} ({min(casting):.2f}-{max(casting):.2f})"
        )


if __name__ == "__main__":
    main()
