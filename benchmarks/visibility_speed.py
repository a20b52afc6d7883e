"""Benchmark: ``aim`` of 1 000 points on about 1e6 triangles, beside the bare VTK locator loops (target 2.5 times).

A wavy plate of 999 698 triangles seen by a head 1.5 m away; the points are
half on the surface (visible) and half 1 mm below it (hidden). The locator is
built before the clock starts. In the same run, interleaved with the timed
calls, the bound: the bare ``vtkStaticCellLocator`` loops that :func:`sldv_core.aiming.aim`
cannot do without, one ``FindClosestPoint`` per point (for its normal) and one
``IntersectWithLine`` per beam (for visibility), on prebuilt Python lists.
Also :func:`sldv_core.aiming.visible_from` alone (the planner's ray casting)
against the ray loop alone. Prints the median and the spread (min-max) of
several runs and the ratios, and checks that the work was real: the hidden
count of ``aim`` equals the bare loop's blocked count, half the points are
hidden, and the normals are those of the triangles the bare loop found.
Run: ``python benchmarks/visibility_speed.py [--runs N]`` (needs VTK).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from sldv_core.aiming import aim, default_tolerance_mm, visible_from  # noqa: E402
from sldv_core.geometry import TriangleMesh, mesh_locator  # noqa: E402
from sldv_core.pose import Pose, Scanner  # noqa: E402

N_POINTS = 1_000
TARGET = 2.5


def wavy_plate(n: int = 708, size: float = 600.0) -> TriangleMesh:
    """A ``n`` x ``n`` grid of vertices on z = 15 sin(x/40) cos(y/55), two triangles a cell."""
    xs = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(xs, xs)
    z = 15.0 * np.sin(x / 40.0) * np.cos(y / 55.0)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], np.r_[np.c_[a, b, c], np.c_[a, c, d]])


def bare_loops(loc, starts: list, stops: list, points: list) -> tuple[float, float, int, list]:
    """The locator's calls and nothing else: (ray seconds, closest-point seconds, blocked count, cell ids)."""
    from vtkmodules.vtkCommonCore import reference
    from vtkmodules.vtkCommonDataModel import vtkGenericCell

    t, sub, cid, d2 = reference(0.0), reference(0), reference(0), reference(0.0)
    x, pc, closest = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    cell = vtkGenericCell()
    t0 = time.perf_counter()
    blocked = 0
    for a, b in zip(starts, stops):
        blocked += loc.IntersectWithLine(a, b, 1e-12, t, x, pc, sub, cid, cell)
    t1 = time.perf_counter()
    ids = []
    for q in points:
        loc.FindClosestPoint(q, closest, cell, cid, sub, d2)
        ids.append(int(cid))
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, blocked, ids


def spread(xs: list) -> str:
    return f"median {statistics.median(xs) * 1e3:.1f} ms (min-max {min(xs) * 1e3:.1f}-{max(xs) * 1e3:.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    mesh = wavy_plate()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-280, 280, (N_POINTS, 2))
    z = 15.0 * np.sin(xy[:, 0] / 40.0) * np.cos(xy[:, 1] / 55.0)
    z[N_POINTS // 2 :] -= 1.0  # 1 mm below the surface: hidden (and still near it, as measured points are)
    pts = np.c_[xy, z]
    head = np.array([200.0, -300.0, 1500.0])
    sc = Scanner.from_preset("zeng-1996")
    fwd = -head / np.linalg.norm(head)  # home beam (head +z) toward the plate centre
    side = np.cross([0.0, 0.0, 1.0], fwd)
    side /= np.linalg.norm(side)
    pose = Pose(Rotation.from_matrix(np.column_stack([side, np.cross(fwd, side), fwd])), head)
    t = time.perf_counter()
    loc, _poly = mesh_locator(mesh)
    built = time.perf_counter() - t
    print(f"aiming benchmark: {N_POINTS} points on {mesh.n_faces} triangles; locator built in {built:.2f} s")

    first = aim(sc, pose, pts, mesh=mesh)  # the same beams as every timed call
    tol = default_tolerance_mm(mesh)
    seg = pts - first.origins
    length = np.linalg.norm(seg, axis=1)
    ends = first.origins + seg * ((length - tol) / length)[:, None]
    starts, stops, plist = first.origins.tolist(), ends.tolist(), pts.tolist()

    t_aim, t_vis, t_ray, t_near = [], [], [], []
    for _ in range(args.runs):
        t = time.perf_counter()
        res = aim(sc, pose, pts, mesh=mesh)
        t_aim.append(time.perf_counter() - t)
        t = time.perf_counter()
        vis = visible_from(mesh, first.origins, pts)
        t_vis.append(time.perf_counter() - t)
        ray, near, blocked, ids = bare_loops(loc, starts, stops, plist)
        t_ray.append(ray)
        t_near.append(near)
        # the work was real, and the same: every beam cast, every normal from the triangle found
        assert int((~res.visible).sum()) == blocked == int((~vis).sum()), (blocked, int((~res.visible).sum()))
        assert N_POINTS // 2 - 50 <= blocked <= N_POINTS // 2 + 50, blocked
        cos = np.abs(np.einsum("ij,ij->i", mesh.face_normals(ids), res.directions))
        assert np.allclose(res.incidence_deg, np.degrees(np.arccos(np.clip(cos, 0, 1)))), "normals differ"
    bare = [a + b for a, b in zip(t_ray, t_near)]
    m_aim, m_bare = statistics.median(t_aim), statistics.median(bare)
    m_vis, m_ray = statistics.median(t_vis), statistics.median(t_ray)
    print(f"  hits: {blocked} of {N_POINTS} beams blocked (hidden), {int(res.ok.sum())} points ok; {args.runs} runs")
    print(f"  aim (locator built)                 {spread(t_aim)}")
    print(f"  bound: bare ray + closest loops     {spread(bare)}")
    print(f"    ... ray loop alone                {spread(t_ray)}")
    print(f"    ... closest-point loop alone      {spread(t_near)}")
    print(f"  visible_from alone                  {spread(t_vis)}")
    print(f"  aim / bound: x{m_aim / m_bare:.2f} (target {TARGET}); visible_from / ray loop: x{m_vis / m_ray:.2f}")


if __name__ == "__main__":
    main()
