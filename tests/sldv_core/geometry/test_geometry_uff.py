"""read_geometry on the three real UFF files (Siemens Testlab, OROS Modal, an FE pre-processor), and bad UFF files.

The expected counts are computed here independently of sldv_core: pyuff's own
parse of the datasets, counted by hand (quadrilaterals make two triangles, a
tetrahedron face is outer when no other tetrahedron has it, a node pair counts
once), and also pinned to the numbers read off the files.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from uffwriter import elements_2412, nodes_15, nodes_2411, units_164, write_uff  # noqa: E402

from sldv_core import FileFormatError, InputError, read_geometry  # noqa: E402
from sldv_core.cli import main  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "data" / "uff"
BEAM = DATA / "beam_2411_2412_groups.uff"
OROS = DATA / "oros_modal_cylinder_15_2412.uff"
TESTLAB = DATA / "testlab_wireframe_15_82.uff"


def _sets(path, kind):
    uff = pyuff.UFF(str(path))
    idx = [k for k, t in enumerate(uff.get_set_types()) if int(t) == kind]
    out = uff.read_sets(idx) if idx else []
    return [out] if isinstance(out, dict) else out


def _pyuff_nodes(path):
    ids, xyz = [], []
    for kind in (15, 2411):
        for s in _sets(path, kind):
            ids.extend(int(n) for n in s["node_nums"])
            xyz.extend(zip(s["x"], s["y"], s["z"]))
    return np.array(ids), np.array(xyz, float)


def _pair(a, b):
    return (min(a, b), max(a, b))


def test_fe_preprocessor_beam_tets_triangles_rods(capsys):
    ids, xyz = _pyuff_nodes(BEAM)
    (elems,) = _sets(BEAM, 2412)
    # skin triangles (41) and the outer faces of the tetrahedra (111), each surface once
    tri_keys = {tuple(sorted(e["nodes_nums"])) for e in elems[41]}
    face_count = {}
    for e in elems[111]:
        n = e["nodes_nums"]
        for f in ((n[0], n[1], n[2]), (n[0], n[1], n[3]), (n[1], n[2], n[3]), (n[0], n[2], n[3])):
            key = tuple(sorted(f))
            face_count[key] = face_count.get(key, 0) + 1
    outer = {k for k, c in face_count.items() if c == 1}
    rods = {_pair(*e["nodes_nums"]) for e in elems[11]}
    (units,) = _sets(BEAM, 164)

    g = read_geometry(BEAM)
    assert g.n_nodes == len(ids) == 74
    assert g.n_triangles == len(tri_keys | outer) == 144
    assert g.n_lines == len(rods) == 48
    assert units["length"] == 1.0 and g.units == "m" and g.length_factor_to_mm == 1000.0
    np.testing.assert_array_equal(g.node_ids, ids)
    np.testing.assert_allclose(g.nodes, xyz * 1000.0)
    # the mesh's triangles are exactly those surfaces, and its vertices are the nodes
    got = {tuple(sorted(int(g.node_ids[i]) for i in t)) for t in g.mesh.faces}
    assert got == tri_keys | outer
    assert g.mesh.vertices is g.nodes or np.array_equal(g.mesh.vertices, g.nodes)
    assert {_pair(*(int(g.node_ids[i]) for i in seg)) for seg in g.lines} == rods
    assert g.summary() == {
        "n_nodes": 74,
        "n_triangles": 144,
        "n_lines": 48,
        "bounds_mm": [[0.0, 0.0, 0.0], [200000.0, 10000.0, 50000.0]],
        "units": "m",
        "node_id_range": [1, 74],
    }


def test_fe_preprocessor_beam_outer_faces_point_outward():
    g = read_geometry(BEAM)
    # a closed surface: the signed volume from its outward triangles is positive and equals the box's
    v = g.mesh.vertices[g.mesh.faces]
    vol = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    lo, hi = g.bounds_mm()
    assert vol == pytest.approx(np.prod(hi - lo), rel=1e-9)


def test_oros_cylinder_quads_no_units():
    ids, xyz = _pyuff_nodes(OROS)
    (elems,) = _sets(OROS, 2412)
    assert set(k for k in elems if isinstance(k, int)) == {44}
    assert _sets(OROS, 164) == []
    g = read_geometry(OROS)
    assert g.n_nodes == len(ids) == 96
    assert g.n_triangles == 2 * len(elems[44]) == 144
    assert g.n_lines == 0
    assert g.units is None and g.length_factor_to_mm == 1.0
    np.testing.assert_allclose(g.nodes, xyz)  # numbers kept as they are
    assert "units not given" in g.describe()
    # every quadrilateral is split along a diagonal into two triangles covering it
    quad_area = 0.0
    for e in elems[44]:
        p = xyz[[list(ids).index(n) for n in e["nodes_nums"]]]
        quad_area += 0.5 * np.linalg.norm(np.cross(p[2] - p[0], p[1] - p[0])) + 0.5 * np.linalg.norm(
            np.cross(p[3] - p[0], p[2] - p[0])
        )
    assert g.mesh.face_areas().sum() == pytest.approx(quad_area, rel=1e-12)


def test_testlab_wireframe_traces_user_defined_units():
    ids, xyz = _pyuff_nodes(TESTLAB)
    pairs = set()
    for s in _sets(TESTLAB, 82):
        nodes = [int(n) for n in s["nodes"][: s["n_nodes"]]]
        for a, b in zip(nodes[:-1], nodes[1:]):
            if a and b and a != b:  # node 0 lifts the pen
                pairs.add(_pair(a, b))
    (units,) = _sets(TESTLAB, 164)
    assert units["units_description"] == "USER_DEFINED" and units["length"] == 1.0
    g = read_geometry(TESTLAB)
    assert g.n_nodes == len(ids) == 36
    assert g.mesh is None and g.n_triangles == 0
    assert g.n_lines == len(pairs) == 30
    assert {_pair(*(int(g.node_ids[i]) for i in seg)) for seg in g.lines} == pairs
    assert g.units == "m"  # user-defined, but its length factor is 1 unit per metre: followed as written
    np.testing.assert_allclose(g.nodes, xyz * 1000.0)


@pytest.mark.parametrize("units,factor", [("mm", 1.0), ("m", 1000.0), ("in", 25.4)])
def test_units_override(units, factor):
    ids, xyz = _pyuff_nodes(TESTLAB)
    g = read_geometry(TESTLAB, units=units)
    assert g.units == "m"  # still what the file declared
    assert g.length_factor_to_mm == factor
    np.testing.assert_allclose(g.nodes, xyz * factor)


@pytest.mark.parametrize(
    "length,name,factor",
    [(1000.0, "mm", 1.0), (39.37, "in", 1000 / 39.37), (1.0, "m", 1000.0), (100.0, "cm system", 10.0)],
)
def test_dataset_164_length_factor(tmp_path, length, name, factor):
    xyz = [[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]]
    units = units_164(length, name, code=9 if name == "cm system" else 1)
    f = write_uff(tmp_path / "u.unv", [units, nodes_15([1, 2, 3, 4], xyz)])
    g = read_geometry(f)
    assert g.units == name
    np.testing.assert_allclose(g.nodes, np.array(xyz) * factor)


def test_bad_uff_files(tmp_path):
    with pytest.raises(FileFormatError, match=r"no nodes \(no dataset 15 or 2411\)$"):
        read_geometry(write_uff(tmp_path / "n.uff", [units_164(1000.0, "mm")]))
    text = OROS.read_text().replace(
        "        25        49        72        48", "        25        49        72       999"
    )
    (tmp_path / "m.uff").write_text(text)
    with pytest.raises(FileFormatError, match=r"m\.uff: element 2 refers to node 999, which the file does not define"):
        read_geometry(tmp_path / "m.uff")
    text = TESTLAB.read_text().replace(
        "        34        33        36        35        32        31        34         0",
        "        34        33        36        35        32        31        77         0",
    )
    (tmp_path / "t.uff").write_text(text)
    with pytest.raises(FileFormatError, match=r"trace line 3 refers to node 77"):
        read_geometry(tmp_path / "t.uff")
    (tmp_path / "g.uff").write_bytes(np.random.default_rng(1).bytes(5000))
    with pytest.raises(FileFormatError, match=r"g\.uff: "):
        read_geometry(tmp_path / "g.uff")
    (tmp_path / "e.unv").write_bytes(b"")
    with pytest.raises(FileFormatError, match=r"e\.unv: the file is empty"):
        read_geometry(tmp_path / "e.unv")
    with pytest.raises(InputError, match="unknown units 'ft'"):
        read_geometry(OROS, units="ft")


def test_cli_geometry_json_and_text(capsys):
    assert main(["geometry", str(BEAM), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == ["n_nodes", "n_triangles", "n_lines", "bounds_mm", "units", "node_id_range"]
    assert out == read_geometry(BEAM).summary()
    assert main(["geometry", str(OROS), "--units", "m"]) == 0
    text = capsys.readouterr().out
    assert "nodes: 96 (ids 1..96)" in text and "triangles: 144" in text
    assert "units not given" in text and "x -83250..83250" in text


@pytest.mark.parametrize(
    "make,message",
    [
        (lambda d: d / "missing.uff", "missing.uff: no such file"),
        (lambda d: d, "is a directory"),
        (lambda d: (d / "x.step").write_text("solid") and d / "x.step", "unknown geometry file type '.step'"),
        (lambda d: (d / "junk.unv").write_bytes(b"\x00\xff" * 999) and d / "junk.unv", "junk.unv: "),
    ],
)
def test_cli_geometry_errors_one_line(tmp_path, make, message):
    path = make(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "geometry", str(path)], capture_output=True, text=True
    )
    assert proc.returncode == 1
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sldv geometry: error: ") and message in lines[0], proc.stderr


def _unv_2411_2412(nodes, elements):
    """A UNV file's text: nodes (id -> xyz) in 2411, elements (label, descriptor, nodes) in 2412."""
    ids = list(nodes)
    return nodes_2411(ids, [nodes[i] for i in ids], export_cs=1, disp_cs=1, color=11) + elements_2412(elements)


def test_every_element_family_hand_written(tmp_path):
    nodes = {}
    # a unit cube as a linear brick (115): nodes 1..8
    cube = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
    nodes.update({k + 1: np.add(p, [10, 0, 0]) for k, p in enumerate(cube)})
    # a parabolic tetrahedron (118) in I-DEAS order: corner, mid, corner, mid, corner, mid, 3 mids, corner
    c = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    tet = [
        c[0],
        (c[0] + c[1]) / 2,
        c[1],
        (c[1] + c[2]) / 2,
        c[2],
        (c[2] + c[0]) / 2,
        (c[0] + c[3]) / 2,
        (c[1] + c[3]) / 2,
        (c[2] + c[3]) / 2,
        c[3],
    ]
    nodes.update({100 + k: p for k, p in enumerate(tet)})
    # a parabolic thin-shell triangle (92) and quadrilateral (95), nodes around the element
    tri6 = [[0, 0, 5], [1, 0, 5], [2, 0, 5], [1, 1, 5], [0, 2, 5], [0, 1, 5]]
    quad8 = [[5, 0, 5], [6, 0, 5], [7, 0, 5], [7, 1, 5], [7, 2, 5], [6, 2, 5], [5, 2, 5], [5, 1, 5]]
    nodes.update({200 + k: p for k, p in enumerate(tri6)})
    nodes.update({300 + k: p for k, p in enumerate(quad8)})
    nodes.update({400: [0, 0, -5], 401: [3, 0, -5], 402: [6, 0, -5]})
    elements = [
        (1, 115, list(range(1, 9))),
        (2, 118, list(range(100, 110))),
        (3, 92, list(range(200, 206))),
        (4, 95, list(range(300, 308))),
        (5, 21, [400, 401]),
        (6, 24, [400, 401, 402]),
        (7, 161, [402]),
        (8, 999, [400, 402]),
        (9, 44, [1, 2, 3, 4]),
    ]  # 9: a skin quad on the brick
    f = tmp_path / "families.unv"
    f.write_text(_unv_2411_2412(nodes, elements))
    g = read_geometry(f)
    assert g.n_nodes == len(nodes)
    # brick 12 (its skin quad counted once) + tet10 by corners 4 + tri6 4 + quad8 6
    assert g.n_triangles == 12 + 4 + 4 + 6
    # beam 400-401, parabolic beam 400-401 (again) and 401-402
    assert g.n_lines == 2
    assert [(n.kind, n.text) for n in g.notes] == [
        ("skipped-elements", "1 elements of unsupported FE descriptor 999 skipped"),
        (
            "no-units",
            "the file declares no units (no dataset 164): its numbers were read as mm; pass --units (units=) if not",
        ),
    ]
    area = g.mesh.face_areas()
    ids = g.node_ids[g.mesh.faces]
    assert area[np.all((ids >= 200) & (ids < 206), axis=1)].sum() == pytest.approx(2.0)
    assert area[np.all((ids >= 300) & (ids < 308), axis=1)].sum() == pytest.approx(4.0)
    assert area[np.all((ids >= 100) & (ids < 110), axis=1)].sum() == pytest.approx(1.5 + np.sqrt(3) / 2)
    assert area[np.all(ids <= 8, axis=1)].sum() == pytest.approx(6.0)
    assert "note: 1 elements of unsupported FE descriptor 999 skipped" in g.describe()


def test_header_node_count_disagrees(tmp_path):
    text = _unv_2411_2412({1: [0, 0, 0], 2: [1, 0, 0], 3: [0, 1, 0]}, [(1, 41, [1, 2, 3])])
    text = text.replace(f"{41:10d}{1:10d}{1:10d}{7:10d}{3:10d}", f"{41:10d}{1:10d}{1:10d}{7:10d}{4:10d}")
    (tmp_path / "short.unv").write_text(text)
    with pytest.raises(FileFormatError, match=r"short\.unv: dataset 2412 is malformed near element record 1"):
        read_geometry(tmp_path / "short.unv")


def test_nodes_in_a_local_cartesian_system_of_dataset_18(tmp_path):
    # system 5: origin (100, 0, 0), x along global +y, xz plane through global +z: a 90 degree turn about z
    cs = dict(
        type=18,
        cs_num=[5, 7],
        cs_type=[0, 1],
        ref_cs_num=[0, 0],
        color=[1, 1],
        method=[1, 1],
        cs_name=["turned", "cylindrical"],
        ref_o=[[100.0, 0, 0], [0, 0, 0]],
        x_point=[[100.0, 1, 0], [1, 0, 0]],
        xz_point=[[100.0, 0, 1], [0, 0, 1]],
    )
    local = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]])
    f = write_uff(tmp_path / "cs.unv", [cs, nodes_15([1, 2, 3], local, def_cs=[5, 5, 0])])
    g = read_geometry(f)
    # local x -> global +y, local y -> global -x; node 3 is in the global system (def_cs 0)
    np.testing.assert_allclose(g.nodes, [[100.0, 1.0, 0.0], [98.0, 0.0, 0.0], [0.0, 0.0, 3.0]], atol=1e-9)
    f = write_uff(tmp_path / "cyl.unv", [cs, nodes_15([1, 2, 3], local, def_cs=[7, 0, 0])])
    with pytest.raises(FileFormatError, match=r"cyl\.unv: nodes are defined in non-Cartesian coordinate system 7"):
        read_geometry(f)


def test_a_node_defined_twice(tmp_path):
    a = nodes_15([1, 2, 3], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b = nodes_15([3, 4], [[0, 1, 0], [5, 5, 5]])
    with pytest.raises(FileFormatError, match=r"twice\.unv: node 3 is defined more than once"):
        read_geometry(write_uff(tmp_path / "twice.unv", [a, b]))


@pytest.mark.parametrize("fraction", [0.55, 0.8, 0.97])
def test_a_file_cut_inside_a_dataset_is_refused_not_read_in_part(tmp_path, fraction):
    # a copy cut short (a full disk, an interrupted transfer) must not read as a smaller structure
    text = OROS.read_text(encoding="latin-1")
    lines = text.splitlines(keepends=True)
    cut = int(len(lines) * fraction)
    while lines[cut - 1].strip() == "-1":  # end inside a dataset, not right after one
        cut += 1
    (tmp_path / "cut.uff").write_text("".join(lines[:cut]), encoding="latin-1")
    with pytest.raises(
        FileFormatError, match=rf"cut\.uff: dataset \d+ \(from line \d+\) is cut off: the file ends at line {cut} "
    ):
        read_geometry(tmp_path / "cut.uff")


def test_modes_from_a_cut_file_are_refused(tmp_path):
    from sldv_core.geometry import read_modes

    # the plate model of the mode tests (tests are not a package: load that module by its path)
    spec = importlib.util.spec_from_file_location("modes_uff", Path(__file__).with_name("test_modes_uff.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    src = tmp_path / "plate.unv"
    mod.write_plate_unv(src)
    assert len(read_modes(src).frequencies_hz) > 1
    lines = src.read_text(encoding="latin-1").splitlines(keepends=True)
    (tmp_path / "cut.unv").write_text("".join(lines[: len(lines) - 3]), encoding="latin-1")
    with pytest.raises(FileFormatError, match=r"dataset 55 \(from line \d+\) is cut off"):
        read_modes(tmp_path / "cut.unv")


def _frames_file(path, dataset):
    """Three nodes in export/definition system 5 (a 90 degree turn about z, shifted by 100 mm in x)."""
    rot = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # rows: the local axes
    systems = pyuff.prepare_2420(
        Part_UID=1,
        Part_Name="part",
        CS_sys_labels=[5],
        CS_types=[0],
        CS_colors=[8],
        CS_names=["turned"],
        CS_matrices=[np.vstack([rot, [100.0, 0.0, 0.0]])],
    )
    xyz = [(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (0.0, 10.0, 0.0)]
    # system 5 is 2411's export system, 15's definition system; 2411 with Fortran's D exponents
    if dataset == 2411:
        nodes = nodes_2411([1, 2, 3], xyz, export_cs=5, exponent="D")
    else:
        nodes = nodes_15([1, 2, 3], xyz, def_cs=5)
    write_uff(path, [systems, nodes])
    written = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    return written, np.array([100.0, 0.0, 0.0]) + written @ rot


def test_2411_coordinates_are_in_the_part_system_and_15_in_their_definition_system(tmp_path):
    # UFF 2411 record 2 holds "node coordinates in the part coordinate system": as written, whatever the
    # export system; dataset 15 gives them in the definition system, which 2420 defines
    written, turned = _frames_file(tmp_path / "n2411.uff", 2411)
    g = read_geometry(tmp_path / "n2411.uff")
    np.testing.assert_allclose(g.nodes, written, atol=1e-9)
    frames = [n.text for n in g.notes if n.kind == "node-frames"]
    assert len(frames) == 1 and "export coordinate systems (5)" in frames[0] and "node_frames='export'" in frames[0]
    exported = read_geometry(tmp_path / "n2411.uff", node_frames="export")  # a tool that writes them so
    np.testing.assert_allclose(exported.nodes, turned, atol=1e-9)
    assert not any(n.kind == "node-frames" for n in exported.notes)
    written15, turned15 = _frames_file(tmp_path / "n15.uff", 15)
    np.testing.assert_allclose(read_geometry(tmp_path / "n15.uff").nodes, turned15, atol=1e-4)  # 15: 4 decimals
    with pytest.raises(InputError, match="unknown node_frames 'global'; choose one of part, export"):
        read_geometry(tmp_path / "n15.uff", node_frames="global")
