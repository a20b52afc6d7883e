"""`sldv campaign new` on the shared UFF geometries, and `sldv export --uff` of a stored fusion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from sldv_core import Campaign, SimulatedRig, aim, fuse_campaign, read_geometry, read_ods  # noqa: E402
from sldv_core.cli import main  # noqa: E402
from sldv_core.geometry import closest_face  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "data" / "uff"
CYLINDER = DATA / "oros_modal_cylinder_15_2412.uff"
WIREFRAME = DATA / "testlab_wireframe_15_82.uff"


def sldv(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_points_at_the_nodes_with_normals_from_the_surface(tmp_path, capsys):
    run = tmp_path / "cyl.sldv"
    code, out, err = sldv(capsys, "campaign", "new", run, "--geometry", CYLINDER, "--points-from-nodes")
    assert code == 0, err
    assert f"created {run}: 96 measurement points from the geometry's nodes" in out
    assert "96 nodes, 144 triangles, 0 lines; units not given" in out
    geo = read_geometry(CYLINDER)
    with Campaign.open(run, readonly=True) as c:
        assert c.point_ids == [str(n) for n in geo.node_ids]
        np.testing.assert_array_equal(c.points, geo.nodes)
        assert c.mesh.n_faces == 144 and c.geometry_path == str(CYLINDER)
        # The cylinder's axis is z: at its nodes the normal is about radial.
        side = np.ones(len(c.points), dtype=bool)
        radial = c.points[side, :2] / np.linalg.norm(c.points[side, :2], axis=1, keepdims=True)
        cos = np.abs(np.einsum("ij,ij->i", c.normals[side, :2], radial)) / np.linalg.norm(c.normals[side], axis=1)
        assert side.sum() > 20 and cos.min() > 0.95


def test_grid_over_the_surface_and_unit_override(tmp_path, capsys):
    run = tmp_path / "grid.sldv"
    code, out, err = sldv(capsys, "campaign", "new", run, "--geometry", CYLINDER, "--grid", "25")
    assert code == 0, err
    with Campaign.open(run, readonly=True) as c:
        pts, mesh = c.points, c.mesh
    # every point on the surface, and about the spacing apart
    _, dist = closest_face(mesh, pts, engine="numpy")
    assert dist.max() < 1e-9 and len(pts) > 40
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() > 2.0 and np.median(d.min(axis=1)) > 10.0
    code, out, _ = sldv(
        capsys, "campaign", "new", tmp_path / "m.sldv", "--geometry", CYLINDER, "--units", "m", "--points-from-nodes"
    )
    assert code == 0 and "read as m" in out
    with Campaign.open(tmp_path / "m.sldv", readonly=True) as c:
        assert np.abs(c.points).max() == pytest.approx(83250.0, rel=1e-3)


def test_a_wireframe_has_nodes_but_no_surface(tmp_path, capsys):
    code, out, err = sldv(
        capsys, "campaign", "new", tmp_path / "w.sldv", "--geometry", WIREFRAME, "--points-from-nodes"
    )
    assert code == 0 and "36 measurement points" in out and "normals: none" in out
    code, out, err = sldv(capsys, "campaign", "new", tmp_path / "w2.sldv", "--geometry", WIREFRAME, "--grid", "50")
    assert code == 1 and err == (
        "sldv campaign: error: a grid needs a surface mesh; this geometry has none (use the nodes or a points file)\n"
    )
    assert not (tmp_path / "w2.sldv").exists()


def test_points_files_and_wrong_geometry_files(tmp_path, capsys):
    pts = tmp_path / "pts.csv"
    mesh = read_geometry(CYLINDER).mesh
    centre = mesh.face_centers()[[0, 77]]
    pts.write_text("id,x,y,z\n" + "".join(f"{n},{x!r},{y!r},{z!r}\n" for n, (x, y, z) in zip("AB", centre.tolist())))
    code, out, err = sldv(capsys, "campaign", "new", tmp_path / "p.sldv", "--geometry", CYLINDER, "--points", pts)
    assert code == 0, err
    with Campaign.open(tmp_path / "p.sldv", readonly=True) as c:
        assert c.point_ids == ["A", "B"]
        np.testing.assert_allclose(c.normals, mesh.face_normals()[[0, 77]], atol=1e-12)
    pts.write_text("name,x,y\nA,1,2\n")
    code, _, err = sldv(capsys, "campaign", "new", tmp_path / "q.sldv", "--geometry", CYLINDER, "--points", pts)
    assert code == 1 and err == (
        f"sldv campaign: error: {pts}: the header has no column 'z' (need x, y, z; id and nx, ny, nz are optional)\n"
    )
    pts.write_text("id,x,y,z\nA,1,two,3\n")
    code, _, err = sldv(capsys, "campaign", "new", tmp_path / "q.sldv", "--geometry", CYLINDER, "--points", pts)
    assert code == 1 and err == (
        f"sldv campaign: error: {pts}, row 2: expected [id,]x,y,z[,nx,ny,nz] numbers (mm); got 'A,1,two,3'\n"
    )
    notes = tmp_path / "notes.uff"
    notes.write_text("this is not a universal file\n")
    code, _, err = sldv(capsys, "campaign", "new", tmp_path / "q.sldv", "--geometry", notes, "--points-from-nodes")
    assert code == 1 and err.startswith(f"sldv campaign: error: {notes}") and err.count("\n") == 1
    code, _, err = sldv(capsys, "campaign", "new", tmp_path / "q.sldv", "--geometry", tmp_path, "--points-from-nodes")
    assert code == 1 and err == f"sldv campaign: error: {tmp_path}: is a directory, not a geometry file\n"
    assert not (tmp_path / "q.sldv").exists()


def test_export_uff_writes_the_stored_ods(tmp_path, capsys):
    rig = SimulatedRig.default(seed=2, n_points=20)
    path = tmp_path / "run.sldv"
    Campaign.create(
        path, point_ids=[str(k) for k in range(1, 21)], points=rig.measurement_points, normals=rig.normals
    ).close()
    with Campaign.open(path) as c:
        for k, head in enumerate(rig.heads):
            pid = c.add_placement(rig.scanner, pose=head)
            x = aim(rig.scanner, head, rig.measurement_points).inputs
            c.append_measurements(
                pid, c.point_ids, rig.measure_los(k, x)[:, None], frequency_hz=[rig.frequency_hz], inputs=x
            )
        res = c.store_fusion(fuse_campaign(c, ldv_sigma_mm_s=rig.ldv_sigma_mm_s))
    code, out, err = sldv(capsys, "export", path, "--uff", tmp_path / "run.uff")
    assert code == 0 and "datasets 164: 1, 2420: 1, 2411: 1, 2412: 0, 82: 0, 55: 1, 58: 60" in out, err
    assert "note: the campaign keeps no structure: the UFF file has the measurement points only" in err
    sets = pyuff.UFF(str(tmp_path / "run.uff")).read_sets()
    ods = [s for s in sets if s["type"] == 55]
    assert len(ods) == 1 and ods[0]["node_nums"].tolist() == list(range(1, 21))  # no structure: the point ids
    got = np.c_[ods[0]["r1"], ods[0]["r2"], ods[0]["r3"]]
    np.testing.assert_allclose(got, res.velocity[:, :, 0], rtol=1e-5, atol=1e-4)  # 6 significant digits in UFF 55
    code, out, err = sldv(capsys, "export", path, "--uff", tmp_path / "lean.uff", "--no-spectra")
    assert code == 0 and "55: 1, 58: 0" in out


def _fuse_three_heads(path, seed=3):
    """Three placements with poses and readings at every point, fused and stored (the values do not matter)."""
    rig = SimulatedRig.default(seed=seed, n_points=4)
    gen = np.random.default_rng(seed)
    with Campaign.open(path) as c:
        for head in rig.heads:
            pid = c.add_placement(rig.scanner, pose=head)
            x = aim(rig.scanner, head, c.points).inputs
            vals = gen.standard_normal((len(x), 1)) + 1j * gen.standard_normal((len(x), 1))
            c.append_measurements(pid, c.point_ids, vals, frequency_hz=[rig.frequency_hz], inputs=x)
        return c.store_fusion(fuse_campaign(c, ldv_sigma_mm_s=1.0))


@pytest.mark.parametrize("geometry", [DATA / "beam_2411_2412_groups.uff", WIREFRAME])
def test_campaign_new_keeps_the_structure_that_export_writes(tmp_path, capsys, geometry):
    run = tmp_path / "run.sldv"
    code, _, err = sldv(capsys, "campaign", "new", run, "--geometry", geometry, "--points-from-nodes")
    assert code == 0, err
    res = _fuse_three_heads(run)
    code, out, err = sldv(capsys, "export", run, "--uff", tmp_path / "run.uff")
    geo, back = read_geometry(geometry), read_geometry(tmp_path / "run.uff")
    n = geo.n_nodes
    assert code == 0 and "note: the campaign keeps" not in err, err
    assert f"2411: 1, 2412: {int(geo.n_triangles > 0)}, 82: " in out and f"55: 1, 58: {3 * n}" in out
    # the nodes: the structure's (every point is its node), then one beam node per measurement
    assert back.n_nodes == n + 3 * n and back.units == "mm"
    np.testing.assert_array_equal(back.nodes[back.node_index(geo.node_ids)], geo.nodes)
    pairs = sorted(tuple(sorted(p)) for p in geo.node_ids[geo.lines].tolist())
    assert sorted(tuple(sorted(p)) for p in back.node_ids[back.lines].tolist()) == pairs and len(pairs) == geo.n_lines
    assert back.n_triangles == geo.n_triangles
    ids, values, _ = read_ods(tmp_path / "run.uff")
    np.testing.assert_array_equal(ids, geo.node_ids[res.fused])
    np.testing.assert_allclose(values, res.velocity[res.fused, :, 0], rtol=1e-5, atol=1e-9)


def test_export_of_a_campaign_file_that_keeps_no_node_ids_says_so(tmp_path, capsys):
    import sqlite3

    run = tmp_path / "run.sldv"
    code, _, err = sldv(capsys, "campaign", "new", run, "--geometry", CYLINDER, "--points-from-nodes")
    assert code == 0, err
    with sqlite3.connect(run) as con:  # as sldv wrote campaign files before it kept the structure
        con.execute("DROP TABLE structure")
    res = _fuse_three_heads(run)
    code, out, err = sldv(capsys, "export", run, "--uff", tmp_path / "run.uff", "--no-spectra")
    assert code == 0 and "2412: 1, 82: 0, 55: 1, 58: 0" in out, err
    assert (
        "sldv export: note: the campaign keeps its mesh but no node ids (made before sldv stored them): mesh "
        "nodes at no measurement point are numbered after the points\n"
    ) in err
    ids, _, _ = read_ods(tmp_path / "run.uff")  # the points are the nodes: their ids, as exports gave them
    np.testing.assert_array_equal(ids, np.asarray(read_geometry(CYLINDER).node_ids)[res.fused])
