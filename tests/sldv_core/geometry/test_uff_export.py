"""The UFF export as a structure: units (164), nodes (2411), triangles (2412), trace lines (82), beams (2420).

Read back with pyuff (every dataset, its values) and with sldv's own readers (read_geometry,
read_ods): the same nodes, triangles, lines and units, the fused ODS, and each measured spectrum
along its beam. The truth is the simulated rig's (no LDV noise, true poses).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from sldv_core import Campaign, Geometry, aim, fuse_campaign, read_geometry, read_ods  # noqa: E402
from sldv_core.fusion import line_of_sight  # noqa: E402
from sldv_core.geometry import export_uff  # noqa: E402
from sldv_core.sim import RigOptions, rig_from_geometry  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "data" / "uff"
CYLINDER = DATA / "oros_modal_cylinder_15_2412.uff"
BEAM = DATA / "beam_2411_2412_groups.uff"
WIREFRAME = DATA / "testlab_wireframe_15_82.uff"


def ods_truth(p):
    """A smooth complex velocity field, mm/s."""
    return np.c_[0.5 * p[:, 0] + 1j, 0.2 * p[:, 1] - 0.3j * p[:, 2], 3.0 - 2j + 0.01 * p[:, 0] * p[:, 2]]


@pytest.fixture(scope="module")
def rehearsal():
    """A campaign on the cylinder: its geometry stored, three placements (the second with ldv_sign -1)."""
    geo = read_geometry(CYLINDER)
    rig = rig_from_geometry(geo, ods=ods_truth, frequency_hz=120.0, seed=1, options=RigOptions(ldv_sigma_mm_s=0.0))
    c = Campaign(name="cyl", geometry=geo, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    for k, head in enumerate(rig.heads):
        sign = -1 if k == 1 else 1
        pid = c.add_placement(rig.scanner, pose=head, ldv_sign=sign)
        a = aim(rig.scanner, head, rig.measurement_points, normals=rig.normals, mesh=rig.mesh, engine="numpy")
        x = a.inputs
        val = sign * rig.measure_los(k, x)
        ok = np.isfinite(val) & a.ok  # the points this head sees: its beam hits them
        ids = [p for p, g in zip(c.point_ids, ok) if g]
        c.append_measurements(pid, ids, val[ok][:, None], frequency_hz=[rig.frequency_hz], inputs=x[ok])
    return geo, rig, c, fuse_campaign(c, ldv_sigma_mm_s=1.0)


def by_type(sets):
    out: dict = {}
    for s in sets:
        out.setdefault(s["type"], []).append(s)
    return out


def triangles_by_id(node_ids, faces):
    """The triangles as sets of node ids (orientation kept: each rotated to start at its smallest id)."""
    tri = np.asarray(node_ids)[np.asarray(faces)]
    return sorted(tuple(np.roll(t, -int(np.argmin(t))).tolist()) for t in tri)


def lines_by_id(node_ids, lines):
    return sorted(tuple(sorted(p)) for p in np.asarray(node_ids)[np.asarray(lines)].tolist())


def test_every_dataset_reads_back_with_pyuff(rehearsal, tmp_path):
    geo, rig, c, res = rehearsal
    counts = export_uff(tmp_path / "c.uff", c, ods=res.velocity, ods_frequency_hz=res.frequency_hz)
    sets = pyuff.UFF(str(tmp_path / "c.uff")).read_sets()
    types = [s["type"] for s in sets]
    assert counts == {164: 1, 2420: 1, 2411: 1, 2412: 1, 82: 0, 55: 1, 58: c.n_measurements}
    assert types == [164, 2420, 2411, 2412, 55] + [58] * c.n_measurements
    d = by_type(sets)

    units = d[164][0]  # I-DEAS system 5, mm (milli-newton): file units per SI unit
    assert (units["units_code"], units["length"], units["force"], units["temp"]) == (5, 1000.0, 1000.0, 1.0)

    nodes = d[2411][0]
    labels = np.asarray(nodes["node_nums"], dtype=np.int64)
    xyz = np.c_[nodes["x"], nodes["y"], nodes["z"]]
    assert len(set(labels.tolist())) == len(labels)  # no label twice
    at = {int(n): k for k, n in enumerate(labels)}
    # the structure's nodes keep their ids and their coordinates, exactly (D25.16: 17 digits)
    np.testing.assert_array_equal(xyz[[at[int(n)] for n in geo.node_ids]], geo.nodes)
    assert (np.asarray(nodes["disp_cs"])[[at[int(n)] for n in geo.node_ids]] == 0).all()

    # the surface: the campaign's triangles, through the node ids
    tri = d[2412][0][91]
    assert len(tri) == geo.n_triangles
    got = sorted(tuple(np.roll(t, -int(np.argmin(t))).tolist()) for t in (e["nodes_nums"] for e in tri))
    assert got == triangles_by_id(geo.node_ids, geo.mesh.faces)

    # the fused ODS at the point nodes: a point that is a node is that node, the others after the mesh
    ods = d[55][0]
    assert ods["freq"] == pytest.approx(120.0) and ods["data_ch"] == 2 and ods["n_data_per_node"] == 3
    moved = ~np.isin(np.asarray(c.point_ids, dtype=np.int64), geo.node_ids) | (
        np.abs(c.points - geo.nodes[geo.node_index(c.point_ids)]).max(axis=1) > 1e-6
    )
    assert 0 < moved.sum() < len(moved)  # points on a free edge sit off their node (rig_from_geometry)
    expected = np.where(moved, 100 + np.asarray(c.point_ids, dtype=np.int64), np.asarray(c.point_ids, dtype=np.int64))
    fused = res.fused
    np.testing.assert_array_equal(np.asarray(ods["node_nums"], dtype=np.int64), expected[fused])
    np.testing.assert_allclose(xyz[[at[int(n)] for n in expected]], c.points, rtol=0, atol=1e-12)
    got = np.c_[ods["r1"], ods["r2"], ods["r3"]]
    np.testing.assert_allclose(got, res.velocity[fused, :, 0], rtol=1e-5, atol=1e-9)  # E13.5
    np.testing.assert_allclose(got, rig.velocity(c.points[fused]), rtol=1e-5, atol=1e-6)  # in the part frame

    # each spectrum at its beam node, +Z of that node's system: the beam direction (ldv_sign * e)
    systems = {lab: m for lab, m in zip(d[2420][0]["CS_sys_labels"], d[2420][0]["CS_matrices"])}
    assert len(systems) == c.n_measurements
    order = list(c.placements)
    for s, m in zip(d[58], c.measurements):
        i = c.point_ids.index(m.point_id)
        node = (order.index(m.placement_id) + 1) * 1000 + int(expected[i])
        assert int(s["rsp_node"]) == node and s["rsp_dir"] == 3
        assert int(nodes["disp_cs"][at[node]]) == node
        np.testing.assert_array_equal(xyz[at[node]], c.points[i])
        frame = systems[node]
        np.testing.assert_allclose(frame[:3] @ frame[:3].T, np.eye(3), atol=1e-14)
        assert np.linalg.det(frame[:3]) == pytest.approx(1.0)
        np.testing.assert_allclose(frame[3], c.points[i], atol=1e-12)  # the system is at the point
        pl = c.placements[m.placement_id]
        beam = pl.ldv_sign * line_of_sight(pl.scanner, pl.pose, m.inputs[None])[0]
        np.testing.assert_allclose(frame[2], beam, atol=1e-15)
        # the reading is the velocity along +Z of the system: the truth checks the direction's sign
        np.testing.assert_allclose(s["data"][:1], [rig.velocity(c.points[i : i + 1])[0] @ frame[2]], rtol=1e-9)


def test_sldv_reads_the_export_back_as_the_same_structure(rehearsal, tmp_path):
    geo, rig, c, res = rehearsal
    export_uff(tmp_path / "c.uff", c, ods=res.velocity, ods_frequency_hz=res.frequency_hz)
    back = read_geometry(tmp_path / "c.uff")
    assert back.units == "mm" and back.length_factor_to_mm == 1.0 and back.notes == ()
    k = back.node_index(geo.node_ids)
    np.testing.assert_array_equal(back.nodes[k], geo.nodes)
    assert back.n_triangles == geo.n_triangles
    assert triangles_by_id(back.node_ids, back.mesh.faces) == triangles_by_id(geo.node_ids, geo.mesh.faces)
    assert back.n_lines == 0
    ids, values, f = read_ods(tmp_path / "c.uff")
    assert f == pytest.approx(120.0)
    fused = res.fused
    np.testing.assert_allclose(back.nodes[back.node_index(ids)], c.points[fused], atol=1e-12)
    np.testing.assert_allclose(values, res.velocity[fused, :, 0], rtol=1e-5, atol=1e-9)


def test_trace_lines_and_elements_of_the_campaign_geometry(tmp_path):
    for path in (BEAM, WIREFRAME):
        geo = read_geometry(path)
        c = Campaign(geometry=geo, point_ids=[str(n) for n in geo.node_ids], points=geo.nodes)
        ods = ods_truth(geo.nodes)
        counts = export_uff(tmp_path / "g.uff", c, ods=ods, ods_frequency_hz=50.0)
        assert counts[2420] == 0 and counts[58] == 0 and counts[2412] == (geo.n_triangles > 0)
        back = read_geometry(tmp_path / "g.uff")
        assert back.n_nodes == geo.n_nodes  # every point is its node: no node twice
        np.testing.assert_array_equal(back.nodes[back.node_index(geo.node_ids)], geo.nodes)
        assert lines_by_id(back.node_ids, back.lines) == lines_by_id(geo.node_ids, geo.lines)
        assert back.units == "mm"
        if geo.mesh is not None:
            assert triangles_by_id(back.node_ids, back.mesh.faces) == triangles_by_id(geo.node_ids, geo.mesh.faces)
        ids, values, _ = read_ods(tmp_path / "g.uff")
        np.testing.assert_array_equal(ids, geo.node_ids)
        np.testing.assert_allclose(values, ods, rtol=1e-5, atol=1e-9)
        traces = [s for s in pyuff.UFF(str(tmp_path / "g.uff")).read_sets() if s["type"] == 82]
        assert len(traces) == counts[82] >= 1 and all(0 < t["n_nodes"] <= 250 for t in traces)


def test_a_long_polyline_goes_on_in_the_next_trace_line(tmp_path):
    n = 600  # a helix of 600 nodes: one stroke longer than a trace line (250 nodes)
    t = np.linspace(0, 12 * np.pi, n)
    nodes = np.c_[100 * np.cos(t), 100 * np.sin(t), 10 * t]
    ids = np.arange(1, n + 1) * 3  # node ids of their own
    lines = np.c_[np.arange(n - 1), np.arange(1, n)]
    geo = Geometry(node_ids=ids, nodes=nodes, mesh=None, lines=lines, units="mm", length_factor_to_mm=1.0, source="h")
    c = Campaign(geometry=geo, point_ids=["a", "b"], points=nodes[[0, 9]])
    counts = export_uff(tmp_path / "h.uff", c, spectra=False)
    assert counts[82] == 3
    back = read_geometry(tmp_path / "h.uff")
    assert lines_by_id(back.node_ids, back.lines) == lines_by_id(ids, lines)
    # points named "a", "b" are numbered after the structure (largest id 1800: from 10000)
    np.testing.assert_array_equal(back.nodes[back.node_index([10001, 10002])], nodes[[0, 9]])


def test_a_campaign_with_only_a_mesh_or_no_structure_still_exports(tmp_path):
    geo = read_geometry(CYLINDER)
    ids = [str(n) for n in geo.node_ids]  # 7, 6, 5, ...: not the mesh's order 1..96
    # A campaign that keeps the mesh but no node ids (older files): the points keep their labels, the
    # mesh nodes at them take those, the other nodes come after the points.
    c = Campaign(mesh=geo.mesh, point_ids=ids[:90] + ["5000"], points=np.r_[geo.nodes[:90], [[0.0, 0.0, 0.0]]])
    export_uff(tmp_path / "m.uff", c, ods=ods_truth(c.points), ods_frequency_hz=10.0)
    back = read_geometry(tmp_path / "m.uff")
    assert back.n_nodes == 96 + 1 and back.units == "mm"
    np.testing.assert_array_equal(back.nodes[back.node_index(geo.node_ids[:90])], geo.nodes[:90])
    np.testing.assert_array_equal(back.nodes[back.node_index(10001 + np.arange(90, 96))], geo.nodes[90:])
    assert triangles_by_id(back.node_ids, back.mesh.faces) == triangles_by_id(
        np.r_[geo.node_ids[:90], 10001 + np.arange(90, 96)], geo.mesh.faces
    )
    sets = by_type(pyuff.UFF(str(tmp_path / "m.uff")).read_sets())
    assert "keeps no node ids" in sets[55][0]["id5"]  # said in the file
    ids_ods, values, _ = read_ods(tmp_path / "m.uff")
    assert ids_ods.tolist() == [int(p) for p in c.point_ids]  # the labels an export always gave them
    # No structure at all: the points, the units, the ODS
    bare = Campaign(point_ids=["1", "2", "3"], points=[[0, 0, 0], [10, 0, 0], [0, 10, 0]])
    assert export_uff(tmp_path / "b.uff", bare, ods=np.ones((3, 3)), ods_frequency_hz=1.0) == {
        164: 1,
        2420: 0,
        2411: 1,
        2412: 0,
        82: 0,
        55: 1,
        58: 0,
    }
    back = read_geometry(tmp_path / "b.uff")
    assert back.node_ids.tolist() == [1, 2, 3] and back.mesh is None and back.units == "mm"
    sets = by_type(pyuff.UFF(str(tmp_path / "b.uff")).read_sets())
    assert sets[55][0]["id5"] == "the campaign keeps no structure: measurement points only"


def test_a_measurement_without_pose_or_inputs_is_a_scalar_at_its_point(rehearsal, tmp_path):
    geo, rig, _, _ = rehearsal
    c = Campaign(geometry=geo, point_ids=[str(n) for n in geo.node_ids], points=geo.nodes)
    p1 = c.add_placement(rig.scanner)  # no pose
    p2 = c.add_placement(rig.scanner, pose=rig.heads[0])
    c.append_measurement(p1, "7", [1 + 1j], frequency_hz=[10.0], inputs=[0.1, 0.2])
    c.append_measurement(p2, "7", [2 + 1j], frequency_hz=[10.0])  # no inputs
    c.append_measurement(p2, "6", [3 + 1j], frequency_hz=[10.0], inputs=[0.1, 0.2])
    counts = export_uff(tmp_path / "s.uff", c)
    assert counts[58] == 3 and counts[2420] == 1 and counts[55] == 0
    d = by_type(pyuff.UFF(str(tmp_path / "s.uff")).read_sets())
    assert [(int(s["rsp_node"]), s["rsp_dir"]) for s in d[58]] == [(7, 0), (7, 0), (2 * 100 + 6, 3)]
    assert "direction unknown" in d[58][0]["id3"] and d[2420][0]["CS_sys_labels"] == [206]


def test_a_campaign_file_from_before_the_structure_was_kept_still_exports(tmp_path):
    geo = read_geometry(BEAM)
    path = tmp_path / "c.sldv"
    Campaign.create(path, geometry=geo, point_ids=["1"], points=geo.nodes[:1]).close()
    con = sqlite3.connect(path)
    con.execute("DROP TABLE structure")  # as sldv wrote it before: the mesh alone
    con.commit()
    con.close()
    with Campaign.open(path, readonly=True) as c:
        assert c.geometry is None and c.mesh.n_faces == geo.n_triangles
        export_uff(tmp_path / "old.uff", c, spectra=False)
    back = read_geometry(tmp_path / "old.uff")
    assert back.n_triangles == geo.n_triangles and back.n_lines == 0 and back.units == "mm"
