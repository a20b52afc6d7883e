"""Geometry objects, element triangulation and read_geometry's file checks (numpy/scipy only)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core import FileFormatError, Geometry, InputError, TriangleMesh, read_geometry
from sldv_core.geometry._elements import chain_segments, surface_triangles, triangulate_ring, unique_segments


def _geom(n=5, seed=0):
    pts = np.random.default_rng(seed).uniform(-100, 100, (n, 3))
    return Geometry(
        node_ids=np.arange(10, 10 + 3 * n, 3),
        nodes=pts,
        mesh=None,
        lines=[[0, 1], [1, 2]],
        units="mm",
        length_factor_to_mm=1.0,
        source="test",
    )


def test_node_index_and_unknown_ids():
    g = _geom()
    assert g.node_index([22, 10, "13"]).tolist() == [4, 0, 1]
    with pytest.raises(InputError, match=r"node ids not in the geometry \(test\): 11, 99$"):
        g.node_index([10, 11, 99])
    with pytest.raises(InputError, match="node ids must be integers; got P1"):
        g.node_index(["P1"])


def test_nearest_nodes_and_tolerance():
    g = _geom(50, seed=3)
    rng = np.random.default_rng(4)
    k = rng.integers(0, 50, 20)
    jitter = rng.normal(scale=0.01, size=(20, 3))
    assert g.nearest_nodes(g.nodes[k] + jitter, tolerance_mm=0.1).tolist() == k.tolist()
    far = g.nodes[[0]] + [1000.0, 0, 0]
    with pytest.raises(InputError, match=r"1 points are farther than 0\.5 mm from every node \(point 0 at"):
        g.nearest_nodes(far, tolerance_mm=0.5)
    assert g.nearest_nodes(far).shape == (1,)  # no tolerance: always an answer


def test_geometry_checks_its_arrays():
    with pytest.raises(InputError, match="node_ids has 2 entries for 3 nodes"):
        Geometry(
            node_ids=[1, 2],
            nodes=np.zeros((3, 3)),
            mesh=None,
            lines=[],
            units=None,
            length_factor_to_mm=1.0,
            source="x",
        )
    with pytest.raises(InputError, match=r"lines refer to nodes outside 0\.\.2"):
        Geometry(
            node_ids=[1, 2, 3],
            nodes=np.zeros((3, 3)),
            mesh=None,
            lines=[[0, 3]],
            units=None,
            length_factor_to_mm=1.0,
            source="x",
        )
    with pytest.raises(InputError, match="mesh must be a TriangleMesh whose vertices are the nodes"):
        Geometry(
            node_ids=[1, 2, 3],
            nodes=np.eye(3),
            mesh=TriangleMesh(np.eye(4)[:, :3], [[0, 1, 2]]),
            lines=[],
            units=None,
            length_factor_to_mm=1.0,
            source="x",
        )


def test_summary_keys_and_text():
    g = _geom()
    s = g.summary()
    assert list(s) == ["n_nodes", "n_triangles", "n_lines", "bounds_mm", "units", "node_id_range"]
    assert s["n_nodes"] == 5 and s["n_triangles"] == 0 and s["n_lines"] == 2 and s["node_id_range"] == [10, 22]
    np.testing.assert_allclose(s["bounds_mm"], [g.nodes.min(0), g.nodes.max(0)])
    assert "(wireframe)" in g.describe() and "units mm" in g.describe()


def test_quad_and_higher_order_rings():
    assert triangulate_ring([0, 1, 2, 3], 4) == [(0, 1, 2), (0, 2, 3)]
    # six-node triangle: three corner ears and the midside triangle
    assert triangulate_ring([0, 1, 2, 3, 4, 5], 3) == [(5, 0, 1), (1, 2, 3), (3, 4, 5), (1, 3, 5)]
    assert len(triangulate_ring(list(range(8)), 4)) == 6  # eight-node quadrilateral
    assert len(triangulate_ring(list(range(12)), 4)) == 10  # twelve-node (cubic) quadrilateral
    assert len(triangulate_ring(list(range(9)), 3)) == 7  # nine-node (cubic) triangle


@settings(max_examples=60, deadline=None)
@given(
    n_corners=st.sampled_from([3, 4, 5, 6]),
    order=st.integers(1, 3),
    radius=st.floats(0.1, 1000.0),
    phase=st.floats(0, 6.28),
)
def test_ring_triangulation_covers_the_polygon(n_corners, order, radius, phase):
    # a regular polygon with order-1 midside nodes per edge: the triangles tile it exactly, same orientation
    corners = (
        radius
        * np.c_[
            np.cos(phase + 2 * np.pi * np.arange(n_corners) / n_corners),
            np.sin(phase + 2 * np.pi * np.arange(n_corners) / n_corners),
            np.zeros(n_corners),
        ]
    )
    ring = []
    for k in range(n_corners):
        a, b = corners[k], corners[(k + 1) % n_corners]
        ring.extend(a + (b - a) * t / order for t in range(order))
    pts = np.array(ring)
    tris = np.array(triangulate_ring(range(len(pts)), n_corners))
    mesh = TriangleMesh(pts, tris)
    exact = 0.5 * n_corners * radius**2 * np.sin(2 * np.pi / n_corners)
    assert mesh.face_areas().sum() == pytest.approx(exact, rel=1e-9)
    assert (mesh.face_normals()[:, 2] > 0).all()
    assert set(tris.ravel().tolist()) == set(range(len(pts)))


def test_solids_outer_faces_outward_and_shared_faces_dropped():
    cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    # the cube cut into 6 tetrahedra around its diagonal 0-6 (Kuhn): 12 outer triangles, the inner faces dropped
    kuhn = [(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)]
    tris = surface_triangles([], [("tetra", t) for t in kuhn], cube)
    assert tris.shape == (12, 3)
    mesh = TriangleMesh(cube, tris)
    centre = cube.mean(axis=0)
    assert (np.einsum("ij,ij->i", mesh.face_normals(), mesh.face_centers() - centre) > 0).all()
    # a skin triangle on a solid face is the same surface: counted once
    assert surface_triangles([((0, 1, 2), 3)], [("tetra", kuhn[0])], cube).shape == (4, 3)
    # a triangle written as a quadrilateral with its last node repeated gives one triangle, not a sliver
    assert surface_triangles([((0, 1, 2, 2), 4)], [], cube).tolist() == [[0, 1, 2]]
    assert surface_triangles([((0, 1, 1, 1), 4)], [], cube).shape == (0, 3)
    # a wedge and a pyramid
    assert surface_triangles([], [("wedge", range(6))], cube[[0, 1, 3, 4, 5, 7]]).shape == (8, 3)
    apex = np.vstack([cube[:4], [[0.5, 0.5, 1]]])
    assert surface_triangles([], [("pyramid", range(5))], apex).shape == (6, 3)


def test_segments():
    assert chain_segments([1, 2, -1, 3, 4, 5]) == [(1, 2), (3, 4), (4, 5)]
    assert unique_segments([(5, 4), (4, 5), (1, 1), (0, 2)]).tolist() == [[4, 5], [0, 2]]
    assert unique_segments([]).shape == (0, 2)


def test_read_geometry_file_checks(tmp_path):
    with pytest.raises(FileFormatError, match=r"nope\.unv: no such file$"):
        read_geometry(tmp_path / "nope.unv")
    with pytest.raises(FileFormatError, match="is a directory, not a geometry file$"):
        read_geometry(tmp_path)
    (tmp_path / "part.step").write_text("ISO-10303-21;")
    with pytest.raises(FileFormatError, match=r"part\.step: unknown geometry file type '\.step'; use one of \.uff"):
        read_geometry(tmp_path / "part.step")
    (tmp_path / "empty.stl").write_bytes(b"")
    with pytest.raises(FileFormatError, match=r"empty\.stl: the file is empty$"):
        read_geometry(tmp_path / "empty.stl")
    with pytest.raises(InputError, match="unknown units 'cm'; choose one of mm, m, in"):
        read_geometry(tmp_path / "empty.stl", units="cm")


def test_importing_sldv_core_loads_no_pyuff_or_vtk():
    code = (
        "import sys, sldv_core, sldv_core.geometry, sldv_core.cli.geometry; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pyuff', 'vtk', 'vtkmodules', 'meshio')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("command", ["geometry", "correlate"])
def test_help_has_an_example(command):
    out = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", command, "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "Examples:" in out and f"  sldv {command} " in out


def test_missing_pyuff_or_vtk_says_what_to_install(tmp_path, data_dir):
    (tmp_path / "box.stl").write_text("solid x\nendsolid x\n")
    code = (
        "import sys; sys.modules['pyuff'] = None; sys.modules['vtkmodules'] = None\n"  # as if not installed
        "from sldv_core.cli import main\n"
        f"sys.exit(main(['geometry', {str(data_dir / 'uff' / 'oros_modal_cylinder_15_2412.uff')!r}]) * 10 + "
        f"main(['geometry', {str(tmp_path / 'box.stl')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 11, proc.stderr
    assert proc.stderr.splitlines() == [
        "sldv geometry: error: reading UFF geometry needs pyuff: pip install 'sldv[uff]'",
        "sldv geometry: error: reading STL, OBJ, PLY and VTK files needs VTK: pip install 'sldv[vtk]'",
    ]


@settings(max_examples=60, deadline=None)
@given(rows=st.lists(st.lists(st.integers(0, 6), min_size=3, max_size=3), min_size=1, max_size=40))
def test_row_grouping_agrees_with_numpy_unique(rows):
    from sldv_core.geometry._elements import row_groups

    keys = np.array(rows, dtype=np.int64)
    first, inverse, counts = row_groups(keys)
    u, u_first, u_inverse, u_counts = np.unique(
        keys, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    # same groups (numpy numbers them in sorted order, and so does the lexicographic sort)
    np.testing.assert_array_equal(first, u_first)
    np.testing.assert_array_equal(inverse, u_inverse.reshape(-1))
    np.testing.assert_array_equal(counts, u_counts)
