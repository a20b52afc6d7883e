"""Benchmark: visibility of 10 000 points against a 50 000-triangle mesh (target < 2 s).

A wavy plate of 50 562 triangles seen by a head 1.5 m away; the points are
half on the surface (visible) and half below it (hidden). Prints the wall
time of :func:`sldv_core.aiming.visible_from` and of a whole
:func:`sldv_core.aiming.aim` call with the mesh (visibility plus the nearest
triangle's normal for the incidence angle).
Run: ``python benchmarks/visibility_speed.py`` (needs VTK).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation

from sldv_core.aiming import aim, visible_from
from sldv_core.geometry import TriangleMesh
from sldv_core.pose import Pose, Scanner

N_POINTS = 10_000


def wavy_plate(n=160, size=600.0):
    xs = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(xs, xs)
    z = 15.0 * np.sin(x / 40.0) * np.cos(y / 55.0)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], np.r_[np.c_[a, b, c], np.c_[a, c, d]])


def main() -> None:
    mesh = wavy_plate()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-280, 280, (N_POINTS, 2))
    z = 15.0 * np.sin(xy[:, 0] / 40.0) * np.cos(xy[:, 1] / 55.0)
    z[N_POINTS // 2 :] -= 40.0  # below the surface: hidden
    pts = np.c_[xy, z]
    head = np.array([200.0, -300.0, 1500.0])
    print(f"visibility benchmark: {N_POINTS} points against {mesh.n_faces} triangles")
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        vis = visible_from(mesh, head, pts)
        best = min(best, time.perf_counter() - t0)
    print(
        f"  visible_from (locator build + {N_POINTS} ray casts): {best:.3f} s (target < 2 s); "
        f"{int(vis.sum())} visible, {int((~vis).sum())} hidden"
    )
    sc = Scanner.from_preset("zeng-1996")
    fwd = -head / np.linalg.norm(head)  # home beam (head +z) toward the plate centre
    side = np.cross([0.0, 0.0, 1.0], fwd)
    side /= np.linalg.norm(side)
    rot = Rotation.from_matrix(np.column_stack([side, np.cross(fwd, side), fwd]))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        res = aim(sc, Pose(rot, head), pts, mesh=mesh)
        best = min(best, time.perf_counter() - t0)
    print(f"  aim with mesh (inverse model, normals from the mesh, visibility): {best:.3f} s; {int(res.ok.sum())} ok")


if __name__ == "__main__":
    main()
