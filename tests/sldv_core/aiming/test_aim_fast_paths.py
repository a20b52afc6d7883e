"""The fast paths of aiming give what the plain computation gives: normals of the faces used, the cached bounds."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sldv_core.aiming import aim, default_tolerance_mm, visible_from
from sldv_core.geometry import TriangleMesh, closest_face
from sldv_core.pose import Pose, Scanner


def random_mesh(seed: int, n_vertices: int = 40, n_faces: int = 60) -> TriangleMesh:
    rng = np.random.default_rng(seed)
    vert = rng.normal(0.0, 100.0, (n_vertices, 3))
    faces = np.array([rng.choice(n_vertices, 3, replace=False) for _ in range(n_faces)])
    faces[0] = [0, 0, 1]  # a degenerate triangle: its normal is zero either way
    return TriangleMesh(vert, faces)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 80))
def test_normals_of_chosen_faces_are_the_full_normals_indexed(seed, n):
    mesh = random_mesh(seed)
    idx = np.random.default_rng(seed).integers(0, mesh.n_faces, n)
    got = mesh.face_normals(idx)
    assert got.shape == (n, 3)
    assert np.array_equal(got, mesh.face_normals()[idx])  # bit for bit: the same arithmetic per face
    assert np.array_equal(mesh.face_normals(idx.reshape(-1, 1)), mesh.face_normals()[idx.reshape(-1, 1)])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_cached_bounds_are_the_vertices_extremes_and_cannot_be_changed_through_the_result(seed):
    mesh = random_mesh(seed)
    expect = np.stack([mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)])
    first = mesh.bounds()
    assert np.array_equal(first, expect)
    first += 1e6  # the caller's copy: the mesh's own bounds stay right
    assert np.array_equal(mesh.bounds(), expect)
    assert default_tolerance_mm(mesh) == max(1e-4 * float(np.linalg.norm(expect[1] - expect[0])), 1e-9)


def test_a_mesh_cannot_change_under_its_cached_bounds():
    vert = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2]])
    mesh = TriangleMesh(vert, faces)
    assert mesh.bounds().tolist() == [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
    # the caller's arrays were copied: changing them does not change the mesh (nor serve stale bounds)
    vert[1] = [50.0, 0, 0]
    faces[0] = [2, 1, 0]
    assert mesh.vertices[1].tolist() == [1.0, 0.0, 0.0] and mesh.faces[0].tolist() == [0, 1, 2]
    assert mesh.bounds().tolist() == [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
    # and the mesh's own arrays are read-only
    with pytest.raises(ValueError, match="read-only"):
        mesh.vertices[0, 0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        mesh.faces[0, 0] = 1
    # a changed mesh is a new mesh, with its own bounds
    moved = mesh.transformed(Rotation.identity(), [10.0, 0, 0])
    assert moved.bounds().tolist() == [[10.0, 0.0, 0.0], [11.0, 1.0, 0.0]]
    assert moved.faces is mesh.faces  # read-only arrays are shared, not copied again
    # a mesh from a view of a writable array copies it too
    base = np.zeros((4, 3))
    view_mesh = TriangleMesh(base[:3], faces)
    base[0] = 7.0
    assert view_mesh.vertices[0].tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("clone", [lambda m: pickle.loads(pickle.dumps(m)), copy.deepcopy, copy.copy])
def test_copies_of_a_mesh_are_read_only_and_bound_alike(clone):
    mesh = random_mesh(5)
    expect = mesh.bounds()
    other = clone(mesh)
    assert not other.vertices.flags.writeable and not other.faces.flags.writeable
    assert np.array_equal(other.vertices, mesh.vertices) and np.array_equal(other.faces, mesh.faces)
    assert np.array_equal(other.bounds(), expect)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_aim_with_a_mesh_matches_the_plain_computation(seed):
    rng = np.random.default_rng(seed)
    nx, ny = 9, 7
    x, y = np.meshgrid(np.linspace(-200, 200, nx), np.linspace(-150, 150, ny))
    z = 30 * np.sin(x / rng.uniform(40, 90)) * np.cos(y / rng.uniform(40, 90))
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    mesh = TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], np.r_[np.c_[a, b, c], np.c_[a, c, d]])
    pts = np.c_[rng.uniform(-180, 180, (60, 2)), rng.uniform(-40, 40, 60)]
    sc = Scanner.from_preset("zeng-1996")
    pose = Pose(Rotation.from_euler("x", 180 + rng.uniform(-10, 10), degrees=True), [0.0, 0.0, 1200.0])
    res = aim(sc, pose, pts, mesh=mesh, engine="numpy")
    # the plain way, as aim did it before: every face's normal, then the nearest one's
    faces, _ = closest_face(mesh, pts, engine="numpy")
    cosine = np.clip(np.abs(np.einsum("ij,ij->i", mesh.face_normals()[faces], res.directions)), 0.0, 1.0)
    assert np.array_equal(res.incidence_deg, np.degrees(np.arccos(cosine)))
    assert res.visible.sum() > 0 and np.array_equal(res.visible, visible_from(mesh, res.origins, pts, engine="numpy"))
    grazing = res.incidence_deg > 75.0
    assert np.array_equal(res.ok, res.within_limits & res.visible & ~grazing)
    assert [r == "" for r in res.reasons] == res.ok.tolist()
