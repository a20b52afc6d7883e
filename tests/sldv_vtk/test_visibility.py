"""Visibility by ray casting with VTK's static cell locator, and aiming against a mesh."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("vtkmodules.vtkCommonDataModel")

from sldv_core.aiming import aim, make_scan_list, visible_from  # noqa: E402
from sldv_core.exceptions import InputError, ShapeMismatchError  # noqa: E402
from sldv_core.geometry import (  # noqa: E402
    TriangleMesh,  # noqa: E402
    closest_face,
    default_tolerance_mm,
)
from sldv_core.pose import (
    Pose,  # noqa: E402
    Scanner,  # noqa: E402
)


def grid_mesh(nx, ny, size=(400.0, 300.0), height=None):
    """Plate in z = height(x, y) over [-w/2, w/2] x [-h/2, h/2], normals +z."""
    xs = np.linspace(-size[0] / 2, size[0] / 2, nx)
    ys = np.linspace(-size[1] / 2, size[1] / 2, ny)
    x, y = np.meshgrid(xs, ys)
    z = np.zeros_like(x) if height is None else height(x, y)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], faces)


def box_mesh(lo, hi):
    """Closed box with outward normals."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[hi[i] if (k >> i) & 1 else lo[i] for i in range(3)] for k in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = [f for q in quads for f in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    return TriangleMesh(corners, faces)


def first_hits(mesh, origins, points):
    """Brute force (Moller-Trumbore): parameter t in (0, 1] of the first crossing of each segment, inf if none."""
    tri = mesh.vertices[mesh.faces]  # (k, 3, 3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = points - origins  # (n, 3)
    pvec = np.cross(d[:, None, :], e2[None])  # (n, k, 3)
    det = np.einsum("kj,nkj->nk", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = origins[:, None, :] - tri[None, :, 0]
        u = np.einsum("nkj,nkj->nk", tvec, pvec) * inv
        q = np.cross(tvec, e1[None])
        w = np.einsum("nj,nkj->nk", d, q) * inv
        t = np.einsum("kj,nkj->nk", e2, q) * inv
    ok = (np.abs(det) > 1e-12) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0) & (t <= 1)
    return np.where(ok, t, np.inf).min(axis=1)


def test_point_behind_a_plate_is_hidden():
    plate = grid_mesh(9, 7)
    head = np.array([30.0, -20.0, 1200.0])
    pts = np.array(
        [
            [0.0, 0.0, 0.0],  # on the plate, facing the head
            [50.0, 40.0, -30.0],  # behind the plate
            [50.0, 40.0, 30.0],  # in front of it
            [600.0, 0.0, -30.0],  # behind the plane but beside the plate
            [-199.0, 149.0, 0.0],  # plate corner region
        ]
    )
    assert visible_from(plate, head, pts).tolist() == [True, False, True, True, True]


def test_far_side_of_a_box_is_hidden_and_aim_reports_it():
    box = box_mesh([-100, -80, -60], [100, 80, 60])
    sc = Scanner.from_preset("zeng-1996")
    position = np.array([0.0, 0.0, 1500.0])
    pose = Pose(Rotation.from_euler("x", 180, degrees=True), position)  # head z (home beam) along -z
    rng = np.random.default_rng(0)
    top = np.c_[rng.uniform(-90, 90, (30, 2)) * [1, 0.8], np.full(30, 60.0)]
    bottom = top * [1, 1, -1]
    side = np.c_[np.full(20, 100.0), rng.uniform(-70, 70, 20), rng.uniform(-50, 50, 20)]
    pts = np.r_[top, bottom, side]
    res = aim(sc, pose, pts, mesh=box, max_incidence_deg=80.0)
    assert res.visible[:30].all() and not res.visible[30:60].any()
    # Side faces are seen edge-on from straight above: visible only where the beam does not cross the top
    # face first, which for a head above the box centre means nowhere.
    assert not res.visible[60:].any()
    assert all(r == "hidden behind the structure" for r in res.reasons[30:60])
    # Incidence from the mesh's own normals (the nearest triangle): top face normal is +z.
    beam = pts[:30] - res.origins[:30]
    expect = np.degrees(np.arccos(np.abs(beam[:, 2]) / np.linalg.norm(beam, axis=1)))
    assert np.allclose(res.incidence_deg[:30], expect, atol=1e-9)
    sl = make_scan_list(res, [f"t{i}" for i in range(30)] + [f"b{i}" for i in range(30)] + [f"s{i}" for i in range(20)])
    assert sorted(sl.point_ids) == sorted(f"t{i}" for i in range(30))
    assert sl.skipped["b0"] == "hidden behind the structure"


@pytest.mark.parametrize("engine", ["vtk", "numpy"])
def test_visibility_agrees_with_brute_force_ray_casting(engine):
    rng = np.random.default_rng(1)
    surf = grid_mesh(21, 17, height=lambda x, y: 40 * np.sin(x / 60.0) * np.cos(y / 45.0))
    n = 400
    pts = np.c_[rng.uniform(-220, 220, (n, 2)), rng.uniform(-60, 60, n)]
    origins = rng.uniform([-800, -800, 500], [800, 800, 1500], (n, 3))
    tol = default_tolerance_mm(surf)
    t_hit = first_hits(surf, origins, pts)
    length = np.linalg.norm(pts - origins, axis=1)
    along = t_hit * length  # distance to the first crossing (inf: none)
    expect = along >= length - tol
    clear = np.abs(along - (length - tol)) > 1e-6  # leave out crossings right at the margin
    got = visible_from(surf, origins, pts, tolerance_mm=tol, engine=engine)
    assert clear.sum() > 0.95 * n and (~expect).sum() > 50 and expect.sum() > 50
    assert np.array_equal(got[clear], expect[clear])


def test_points_on_the_surface_see_themselves_at_an_angle():
    surf = grid_mesh(31, 25, height=lambda x, y: 20 * np.sin(x / 50.0))
    # mesh vertices are exactly on the surface: from high above they must all be visible (no self-hiding)
    top = surf.vertices[np.abs(surf.vertices[:, 0]) < 150]
    assert visible_from(surf, [10.0, 20.0, 2000.0], top).all()
    # ... and all hidden from below a lid put above them
    lid = grid_mesh(3, 3, size=(1000, 1000), height=lambda x, y: np.full_like(x, 100.0))
    assert not visible_from(lid, [10.0, 20.0, 2000.0], top).any()


def test_closest_face_and_errors():
    plate = grid_mesh(3, 2, size=(2.0, 1.0))  # 4 triangles
    faces, dist = closest_face(plate, [[-0.9, -0.4, 0.3], [0.9, 0.45, -0.2]])
    centres = plate.face_centers()
    assert np.allclose(dist, [0.3, 0.2])
    assert centres[faces[0], 0] < 0 < centres[faces[1], 0]
    with pytest.raises(ShapeMismatchError, match=r"origins must have shape \(3,\) or \(2, 3\)"):
        visible_from(plate, np.zeros((3, 3)), np.ones((2, 3)))
    with pytest.raises(InputError, match="mesh must be a sldv_core.TriangleMesh"):
        visible_from("mesh.stl", [0, 0, 1.0], [[0, 0, 0.0]])
    with pytest.raises(InputError, match="mesh has no triangles"):
        visible_from(TriangleMesh(np.zeros((3, 3)), np.zeros((0, 3), int)), [0, 0, 1.0], [[0, 0, 0.0]])
    with pytest.raises(InputError, match="tolerance_mm must be non-negative"):
        visible_from(plate, [0, 0, 1.0], [[0, 0, 0.0]], tolerance_mm=-1)


def test_numpy_closest_faces_agree_with_vtk():
    rng = np.random.default_rng(3)
    surf = grid_mesh(9, 7, height=lambda x, y: 30 * np.sin(x / 70.0) * np.cos(y / 50.0))
    pts = np.c_[rng.uniform(-300, 300, (300, 2)), rng.uniform(-80, 80, 300)]
    f_vtk, d_vtk = closest_face(surf, pts, engine="vtk")
    f_np, d_np = closest_face(surf, pts, engine="numpy")
    np.testing.assert_allclose(d_np, d_vtk, rtol=1e-9, atol=1e-9)
    # a point nearest to a shared edge or vertex ties between faces: either choice must be that close
    for k in np.flatnonzero(f_np != f_vtk):
        for f in (f_np[k], f_vtk[k]):
            one = TriangleMesh(surf.vertices, surf.faces[[f]])
            assert closest_face(one, pts[[k]], engine="vtk")[1][0] == pytest.approx(d_vtk[k], abs=1e-9)


def test_aim_builds_the_locator_once_per_mesh(monkeypatch):
    import sldv_core.geometry._visibility as vis

    built = []
    real = vis._build_locator

    def counting(mesh, vtk):
        built.append(id(mesh))
        return real(mesh, vtk)

    monkeypatch.setattr(vis, "_build_locator", counting)
    plate = grid_mesh(30, 20)
    sc = Scanner.from_preset("zeng-1996")
    pose = Pose(Rotation.identity(), [0.0, 0.0, -1000.0])
    pts = np.c_[np.random.default_rng(1).uniform(-150, 150, (40, 2)), np.zeros(40)]
    # Without normals aim() needs the closest faces and the visibility: both from one locator.
    first = aim(sc, pose, pts, mesh=plate, engine="vtk")
    again = aim(sc, pose, pts, mesh=plate, engine="vtk")
    assert built == [id(plate)]
    assert first.ok.all() and np.array_equal(first.visible, again.visible)
    # A different mesh object (even with equal arrays) gets its own locator, and answers the same.
    copy = TriangleMesh(plate.vertices.copy(), plate.faces.copy())
    assert np.array_equal(aim(sc, pose, pts, mesh=copy, engine="vtk").visible, first.visible)
    assert built == [id(plate), id(copy)]
    assert vis.mesh_locator(plate)[0] is vis.mesh_locator(plate)[0]
