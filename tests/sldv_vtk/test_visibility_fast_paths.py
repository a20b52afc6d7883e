"""The VTK fast paths (one zipped loop of locator calls, cached bounds) answer as the per-ray loop did."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

pytest.importorskip("vtkmodules.vtkCommonDataModel")

from vtkmodules.vtkCommonCore import reference  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkGenericCell  # noqa: E402

from sldv_core.aiming import aim, default_tolerance_mm, visible_from  # noqa: E402
from sldv_core.geometry import TriangleMesh, closest_face, mesh_locator  # noqa: E402
from sldv_core.pose import Pose, Scanner  # noqa: E402


def wavy(seed: int, n: int = 15) -> TriangleMesh:
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-200, 200, n), np.linspace(-150, 150, n))
    z = rng.uniform(10, 50) * np.sin(x / rng.uniform(30, 80)) * np.cos(y / rng.uniform(30, 80))
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], np.r_[np.c_[a, b, c], np.c_[a, c, d]])


def per_ray_visible(mesh, origins, points, tol):
    """The loop as it was: the bounds from the vertices, one indexed locator call per live segment."""
    loc, _ = mesh_locator(mesh)
    seg = points - origins
    length = np.linalg.norm(seg, axis=1)
    scale = np.where(length > tol, (length - tol) / np.where(length > 0, length, 1.0), 0.0)
    ends = origins + seg * scale[:, None]
    t, sub, cid = reference(0.0), reference(0), reference(0)
    x, pc, cell = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], vtkGenericCell()
    out = np.ones(len(points), bool)
    starts, stops = origins.tolist(), ends.tolist()
    for i in np.flatnonzero(scale > 0):
        if loc.IntersectWithLine(starts[i], stops[i], 1e-12, t, x, pc, sub, cid, cell):
            out[i] = False
    return out


def per_point_closest(mesh, points):
    loc, _ = mesh_locator(mesh)
    cid, sub, d2 = reference(0), reference(0), reference(0.0)
    closest, cell = [0.0, 0.0, 0.0], vtkGenericCell()
    faces, dist = np.empty(len(points), np.int64), np.empty(len(points))
    for i, q in enumerate(points.tolist()):
        loc.FindClosestPoint(q, closest, cell, cid, sub, d2)
        faces[i], dist[i] = int(cid), float(d2) ** 0.5
    return faces, dist


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 300))
def test_visible_from_and_closest_face_equal_the_per_ray_loops(seed, n):
    mesh = wavy(seed)
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-190, 190, (n, 2)), rng.uniform(-60, 60, n)]
    origins = rng.uniform([-900, -900, -1500], [900, 900, 1500], (n, 3))
    origins[: n // 10] = pts[: n // 10]  # zero-length segments: trivially visible
    b = np.stack([mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)])
    tol = max(1e-4 * float(np.linalg.norm(b[1] - b[0])), 1e-9)
    assert default_tolerance_mm(mesh) == tol
    expect = per_ray_visible(mesh, origins, pts, tol)
    assert np.array_equal(visible_from(mesh, origins, pts, engine="vtk"), expect)
    assert np.array_equal(visible_from(mesh, origins, pts, tolerance_mm=tol, engine="vtk"), expect)
    f, d = closest_face(mesh, pts, engine="vtk")
    f0, d0 = per_point_closest(mesh, pts)
    assert f.dtype == np.int64 and np.array_equal(f, f0) and np.array_equal(d, d0)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_aim_equals_the_computation_from_the_bare_loops(seed):
    mesh = wavy(seed, n=25)
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-180, 180, (200, 2)), rng.uniform(-60, 60, 200)]
    sc = Scanner.from_preset("zeng-1996")
    pose = Pose(
        Rotation.from_euler("xy", [180 + rng.uniform(-15, 15), rng.uniform(-15, 15)], degrees=True), [0, 0, 1200.0]
    )
    res = aim(sc, pose, pts, mesh=mesh, engine="vtk")
    faces, _ = per_point_closest(mesh, pts)
    cosine = np.clip(np.abs(np.einsum("ij,ij->i", mesh.face_normals()[faces], res.directions)), 0.0, 1.0)
    incidence = np.degrees(np.arccos(cosine))
    visible = per_ray_visible(mesh, res.origins, pts, default_tolerance_mm(mesh))
    assert np.array_equal(res.incidence_deg, incidence) and np.array_equal(res.visible, visible)
    assert 0 < visible.sum() < len(pts)
    ok = res.within_limits & visible & (incidence <= 75.0) & (res.ranges_mm > 0)
    assert np.array_equal(res.ok, ok)
    hidden = ["hidden behind the structure" in r for r in res.reasons]
    assert hidden == (~visible).tolist()
    # the same answers from numpy's caster
    assert np.array_equal(aim(sc, pose, pts, mesh=mesh, engine="numpy").visible[visible], visible[visible])


def test_a_plan_uses_each_mesh_objects_own_bounds_and_locator():
    from sldv_core import PlanOptions, plan_placements
    from sldv_core.sim import plate_mesh

    mesh = plate_mesh(nx=8, ny=6)
    pts = [[x, y, 0.0] for x in (60.0, 150.0, 240.0) for y in (50.0, 150.0)]
    opt = PlanOptions(n_directions=80, max_candidates=80, n_starts=2, engine="vtk")
    room = [[-2000, -2000, 500], [2300, 2200, 2500]]
    first = plan_placements(mesh, pts, room=room, options=opt)
    again = plan_placements(mesh, pts, room=room, options=opt)  # cached bounds and locator
    fresh = plan_placements(TriangleMesh(np.array(mesh.vertices), np.array(mesh.faces)), pts, room=room, options=opt)
    for other in (again, fresh):
        assert [h.position_mm.tolist() for h in other.heads] == [h.position_mm.tolist() for h in first.heads]
        assert np.array_equal(other.seen, first.seen) and np.array_equal(other.sigma_mm_s, first.sigma_mm_s)
    # a moved mesh is a new object: its bounds follow it, and the plan's structure bounds with it
    moved = mesh.transformed(Rotation.identity(), [0.0, 0.0, 5.0])
    assert np.array_equal(moved.bounds(), mesh.bounds() + [0.0, 0.0, 5.0])
    lifted = plan_placements(moved, np.array(pts) + [0, 0, 5.0], room=room, options=opt)
    assert np.array_equal(lifted.structure_bounds, mesh.bounds() + [0.0, 0.0, 5.0])
