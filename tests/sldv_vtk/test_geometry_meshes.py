"""read_geometry on STL, OBJ, PLY, legacy VTK, VTP and VTU files (read through VTK).

The files are written here, by hand in each format's text form (STL, OBJ, PLY,
legacy VTK) or with VTK's XML writers (VTP, VTU), from shapes whose counts are
known: a box of 8 corners and 6 faces (12 triangles), a 3 x 2 plate of
quadrilaterals (6 quads, 12 triangles, 12 nodes), a block of two hexahedra
(10 outer faces, 20 triangles), a tetrahedron split from a cube.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("vtkmodules.vtkCommonDataModel")

from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray  # noqa: E402
from vtkmodules.vtkCommonCore import vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData, vtkUnstructuredGrid  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter, vtkXMLUnstructuredGridWriter  # noqa: E402

from sldv_core import FileFormatError, read_geometry  # noqa: E402
from sldv_core.cli import main  # noqa: E402

BOX = np.array([[0, 0, 0], [2, 0, 0], [2, 3, 0], [0, 3, 0], [0, 0, 4], [2, 0, 4], [2, 3, 4], [0, 3, 4]], float)
BOX_QUADS = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (0, 4, 7, 3)]


def _plate():
    xs, ys = np.arange(4.0) * 10, np.arange(3.0) * 10
    pts = np.array([[x, y, 0.0] for y in ys for x in xs])
    quads = [(j * 4 + i, j * 4 + i + 1, (j + 1) * 4 + i + 1, (j + 1) * 4 + i) for j in range(2) for i in range(3)]
    return pts, quads


def _signed_volume(g):
    v = g.mesh.vertices[g.mesh.faces]
    return np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0


def test_ascii_stl_box_merges_shared_vertices(tmp_path):
    facets = []
    for q in BOX_QUADS:
        for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            p = BOX[list(t)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            facets.append(
                f"facet normal {n[0]} {n[1]} {n[2]}\n outer loop\n"
                + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in p)
                + " endloop\nendfacet\n"
            )
    (tmp_path / "box.stl").write_text("solid box\n" + "".join(facets) + "endsolid box\n")
    g = read_geometry(tmp_path / "box.stl")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (8, 12, 0)
    assert g.units is None and g.length_factor_to_mm == 1.0
    assert g.mesh.face_areas().sum() == pytest.approx(2 * (2 * 3 + 2 * 4 + 3 * 4))
    assert _signed_volume(g) == pytest.approx(24.0)
    np.testing.assert_allclose(g.bounds_mm(), [[0, 0, 0], [2, 3, 4]])
    g = read_geometry(tmp_path / "box.stl", units="in")
    np.testing.assert_allclose(g.bounds_mm(), [[0, 0, 0], [50.8, 76.2, 101.6]])


def test_obj_plate_of_quads_and_a_polyline(tmp_path):
    pts, quads = _plate()
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in pts)
    text += "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in quads)
    text += "l 1 2 3 4\n"  # a polyline along the bottom edge: 3 segments
    (tmp_path / "plate.obj").write_text(text)
    g = read_geometry(tmp_path / "plate.obj")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (12, 12, 3)
    assert g.mesh.face_areas().sum() == pytest.approx(30 * 20)
    assert np.allclose(g.mesh.face_normals(), [0, 0, 1])
    assert g.summary()["node_id_range"] == [1, 12]


def test_ascii_ply_box_of_quads(tmp_path):
    head = (
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 6\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{x} {y} {z}\n" for x, y, z in BOX) + "".join(
        "4 " + " ".join(map(str, q)) + "\n" for q in BOX_QUADS
    )
    (tmp_path / "box.ply").write_text(head + body)
    g = read_geometry(tmp_path / "box.ply")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (8, 12, 0)
    assert _signed_volume(g) == pytest.approx(24.0)


def test_legacy_vtk_unstructured_two_hexahedra_and_a_beam(tmp_path):
    pts = np.vstack([BOX, BOX[4:] + [0, 0, 4]])
    cells = [(12, list(range(8))), (12, list(range(4, 12))), (3, [0, 8])]
    text = "# vtk DataFile Version 3.0\ntwo hexes\nASCII\nDATASET UNSTRUCTURED_GRID\n"
    text += f"POINTS {len(pts)} double\n" + "".join(f"{x} {y} {z}\n" for x, y, z in pts)
    size = sum(len(c) + 1 for _, c in cells)
    text += f"CELLS {len(cells)} {size}\n" + "".join(f"{len(c)} " + " ".join(map(str, c)) + "\n" for _, c in cells)
    text += f"CELL_TYPES {len(cells)}\n" + "".join(f"{t}\n" for t, _ in cells)
    (tmp_path / "hexes.vtk").write_text(text)
    g = read_geometry(tmp_path / "hexes.vtk")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (12, 20, 1)  # the shared face is inside
    assert _signed_volume(g) == pytest.approx(48.0)  # every outer face turned outward


def _points(arr):
    p = vtkPoints()
    p.SetData(numpy_to_vtk(np.ascontiguousarray(arr, float), deep=True))
    return p


def _cellarray(cells):
    off = np.cumsum([0] + [len(c) for c in cells]).astype(np.int64)
    ca = vtkCellArray()
    ca.SetData(
        numpy_to_vtkIdTypeArray(off, deep=True),
        numpy_to_vtkIdTypeArray(np.concatenate([np.asarray(c, np.int64) for c in cells]), deep=True),
    )
    return ca


def test_vtp_polys_strips_and_lines(tmp_path):
    pts, quads = _plate()
    poly = vtkPolyData()
    poly.SetPoints(_points(pts))
    poly.SetPolys(_cellarray(quads[:3]))
    poly.SetStrips(_cellarray([[4, 8, 5, 9, 6, 10, 7, 11]]))  # the upper row as one strip: 6 triangles
    poly.SetLines(_cellarray([[0, 4, 8], [8, 4]]))  # 2 segments, one given twice
    w = vtkXMLPolyDataWriter()
    w.SetFileName(str(tmp_path / "plate.vtp"))
    w.SetInputData(poly)
    assert w.Write() == 1
    g = read_geometry(tmp_path / "plate.vtp")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (12, 12, 2)
    assert g.mesh.face_areas().sum() == pytest.approx(600.0)
    assert np.allclose(np.abs(g.mesh.face_normals()[:, 2]), 1.0)


def test_vtu_quadratic_tetra_and_quadratic_triangle(tmp_path):
    corners = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    edges = [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)]  # VTK's midside order
    pts = np.vstack(
        [
            corners,
            [(corners[a] + corners[b]) / 2 for a, b in edges],
            [[5, 0, 0], [6, 0, 0], [5, 1, 0], [5.5, 0, 0], [5.5, 0.5, 0], [5, 0.5, 0]],
        ]
    )
    grid = vtkUnstructuredGrid()
    grid.SetPoints(_points(pts))
    grid.InsertNextCell(24, 10, list(range(10)))  # quadratic tetra: outer faces by corners
    grid.InsertNextCell(22, 6, list(range(10, 16)))  # quadratic triangle: split through its midsides
    w = vtkXMLUnstructuredGridWriter()
    w.SetFileName(str(tmp_path / "quad.vtu"))
    w.SetInputData(grid)
    assert w.Write() == 1
    g = read_geometry(tmp_path / "quad.vtu")
    assert g.n_nodes == 16
    assert g.n_triangles == 4 + 4
    tri6 = g.mesh.faces[np.all(g.mesh.faces >= 10, axis=1)]
    assert len(tri6) == 4 and set(tri6.ravel().tolist()) == set(range(10, 16))
    assert g.mesh.face_areas()[np.all(g.mesh.faces >= 10, axis=1)].sum() == pytest.approx(0.5)


def test_bad_mesh_files(tmp_path):
    (tmp_path / "junk.stl").write_bytes(np.random.default_rng(3).bytes(4000))
    with pytest.raises(FileFormatError, match=r"junk\.stl: no points could be read"):
        read_geometry(tmp_path / "junk.stl")
    (tmp_path / "text.ply").write_text("this is not a ply file\n")
    with pytest.raises(FileFormatError, match=r"text\.ply: no points could be read"):
        read_geometry(tmp_path / "text.ply")
    (tmp_path / "junk.vtu").write_text("<xml>nothing</xml>")
    with pytest.raises(FileFormatError, match=r"junk\.vtu: no points could be read"):
        read_geometry(tmp_path / "junk.vtu")


def test_cli_geometry_on_obj(tmp_path, capsys):
    pts, quads = _plate()
    (tmp_path / "p.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in pts)
        + "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in quads)
    )
    assert main(["geometry", str(tmp_path / "p.obj"), "--units", "m", "--format", "json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out == {
        "n_nodes": 12,
        "n_triangles": 12,
        "n_lines": 0,
        "bounds_mm": [[0.0, 0.0, 0.0], [30000.0, 20000.0, 0.0]],
        "units": None,
        "node_id_range": [1, 12],
    }


def test_binary_stl(tmp_path):
    import struct

    tris = [t for q in BOX_QUADS for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    data = bytearray(b"binary box".ljust(80, b" ") + struct.pack("<I", len(tris)))
    for t in tris:
        p = BOX[list(t)]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        data += struct.pack("<12fH", *n, *p.ravel(), 0)
    (tmp_path / "box.stl").write_bytes(bytes(data))
    g = read_geometry(tmp_path / "box.stl")
    assert (g.n_nodes, g.n_triangles, g.n_lines) == (8, 12, 0)
    assert _signed_volume(g) == pytest.approx(24.0)


def test_no_units_and_an_implausible_size_are_said(tmp_path, capsys):
    # a 0.3 x 0.2 plate written in metres, in a format without units: read as mm it is 0.36 mm across
    from sldv_core.cli import main

    (tmp_path / "plate.obj").write_text("v 0 0 0\nv 0.3 0 0\nv 0.3 0.2 0\nv 0 0.2 0\nf 1 2 3\nf 1 3 4\n")
    g = read_geometry(tmp_path / "plate.obj")
    assert [n.kind for n in g.notes] == ["no-units", "implausible-size"]
    assert g.notes[0].text.startswith("the file declares no units (a .obj file has none)")
    assert "0.361 mm across, implausibly small" in g.notes[1].text and "--units m" in g.notes[1].text
    right = read_geometry(tmp_path / "plate.obj", units="m")
    assert right.notes == () and np.ptp(right.nodes, axis=0)[:2].tolist() == [300.0, 200.0]
    # the command line says so beside its result, and joins the size note to an error it may explain
    assert (
        main(
            [
                "campaign",
                "new",
                str(tmp_path / "r.sldv"),
                "--geometry",
                str(tmp_path / "plate.obj"),
                "--points-from-nodes",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "sldv campaign: note: the file declares no units" in err and "implausibly small" in err
    (tmp_path / "pts.csv").write_text("id,x,y,z\nA,150,100,0\n")  # in mm, on the plate as the user meant it
    assert main(["plan", "--geometry", str(tmp_path / "plate.obj"), "--points", str(tmp_path / "pts.csv")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("sldv plan: error: points not on the mesh") and "(note: the structure is 0.361 mm" in err
    assert "\n" not in err and "declares no units" not in err  # that one only beside a result


def test_nodes_on_no_surface_are_left_out_or_kept_as_asked(tmp_path, capsys):
    # a plate of two triangles and one orphan node (on no triangle): it has no normal to aim by
    from sldv_core import Campaign
    from sldv_core.cli import main

    obj = tmp_path / "plate.obj"
    obj.write_text("v 0 0 0\nv 300 0 0\nv 300 200 0\nv 0 200 0\nv 150 100 50\nf 1 2 3\nf 1 3 4\n")
    argv = ["campaign", "new", str(tmp_path / "a.sldv"), "--geometry", str(obj), "--points-from-nodes"]
    assert main(argv) == 0
    assert "1 of 5 nodes are on no surface (first: 5): left out" in capsys.readouterr().err
    with Campaign.open(tmp_path / "a.sldv", readonly=True) as c:
        assert c.point_ids == ["1", "2", "3", "4"]
    argv[2] = str(tmp_path / "b.sldv")
    assert main([*argv, "--off-surface", "measure"]) == 0
    assert "kept, and aimed at without an incidence check" in capsys.readouterr().err
    with Campaign.open(tmp_path / "b.sldv", readonly=True) as c:
        assert c.point_ids == ["1", "2", "3", "4", "5"]
