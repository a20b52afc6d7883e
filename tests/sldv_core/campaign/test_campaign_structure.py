"""A campaign keeps its structure (node ids, nodes, line segments, declared units) for the UFF export."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.exceptions import FileFormatError, InputError
from sldv_core.geometry import Geometry, TriangleMesh


def plate(mesh: bool) -> Geometry:
    """A 3 x 3 node plate (ids 10, 20, ..., 90) with 8 triangles and two edges as lines, in mm."""
    x, y = np.meshgrid([0.0, 50.0, 100.0], [0.0, 40.0, 80.0])
    nodes = np.c_[x.ravel(), y.ravel(), np.zeros(9)]
    faces = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [3, 4, 7], [3, 7, 6], [4, 5, 8], [4, 8, 7]]
    return Geometry(
        node_ids=np.arange(1, 10) * 10,
        nodes=nodes,
        mesh=TriangleMesh(nodes, faces) if mesh else None,
        lines=[[0, 1], [1, 2], [6, 7]],
        units="m",
        length_factor_to_mm=1000.0,
        source="plate.unv",
    )


@pytest.mark.parametrize("with_mesh", [True, False])
def test_the_structure_round_trips_through_the_file(tmp_path, with_mesh):
    geo = plate(with_mesh)
    path = tmp_path / "c.sldv"
    Campaign.create(path, geometry=geo, geometry_path="plate.unv", point_ids=["10"], points=geo.nodes[:1]).close()
    for c in (Campaign.open(path, readonly=True), Campaign.load(path)):
        g = c.geometry
        np.testing.assert_array_equal(g.node_ids, geo.node_ids)
        np.testing.assert_array_equal(g.nodes, geo.nodes)
        np.testing.assert_array_equal(g.lines, geo.lines)
        assert (g.units, g.length_factor_to_mm, g.source) == ("m", 1000.0, "plate.unv")
        assert (g.mesh is c.mesh) if with_mesh else (g.mesh is None and c.mesh is None)
        if with_mesh:
            np.testing.assert_array_equal(c.mesh.faces, geo.mesh.faces)
        c.close()
    with sqlite3.connect(path) as con:  # the nodes are stored once: as the mesh's vertices when they are those
        stored = con.execute("SELECT nodes IS NULL FROM structure").fetchone()[0]
    assert stored == with_mesh
    # saved again (a copy of a loaded campaign) it is the same
    Campaign.load(path).save(tmp_path / "again.sldv")
    with Campaign.open(tmp_path / "again.sldv", readonly=True) as c:
        np.testing.assert_array_equal(c.geometry.lines, geo.lines)


def test_a_campaign_without_a_structure_and_an_older_file(tmp_path):
    path = tmp_path / "c.sldv"
    Campaign.create(path, point_ids=["1"], points=[[0, 0, 0]]).close()
    with Campaign.open(path, readonly=True) as c:
        assert c.geometry is None and c.mesh is None
    geo = plate(True)
    Campaign.create(path, overwrite=True, geometry=geo, point_ids=["1"], points=[[0, 0, 0]]).close()
    with sqlite3.connect(path) as con:  # as sldv wrote files before it stored the structure
        con.execute("DROP TABLE structure")
    for c in (Campaign.open(path, readonly=True), Campaign.load(path)):
        assert c.geometry is None and c.mesh.n_faces == 8
        c.close()


def test_a_mesh_and_a_geometry_must_agree():
    geo = plate(True)
    with pytest.raises(InputError, match="give the mesh or a geometry with its mesh, not both"):
        Campaign(geometry=geo, mesh=TriangleMesh(geo.nodes, geo.mesh.faces))
    with pytest.raises(InputError, match=r"geometry must be a Geometry \(read_geometry\); got dict"):
        Campaign(geometry={"nodes": []})
    assert Campaign(geometry=geo).mesh is geo.mesh


def test_a_damaged_or_inconsistent_structure_row_is_named(tmp_path):
    path = tmp_path / "c.sldv"
    Campaign.create(path, geometry=plate(False), point_ids=["1"], points=[[0, 0, 0]]).close()
    with sqlite3.connect(path) as con:
        con.execute('UPDATE structure SET doc = \'{"units": "in"}\'')
    with pytest.raises(FileFormatError) as exc:
        Campaign.open(path)
    assert str(exc.value) == f"{path}: damaged campaign file: checksum mismatch in the structure's nodes and lines"
    Campaign.create(path, overwrite=True, geometry=plate(True), point_ids=["1"], points=[[0, 0, 0]]).close()
    with sqlite3.connect(path) as con:  # rows that each check out, but the nodes refer to a mesh that is gone
        con.execute("DELETE FROM geometry")
    with pytest.raises(FileFormatError) as exc:
        Campaign.open(path)
    assert str(exc.value) == (
        f"{path}: damaged campaign file: inconsistent contents (the structure's nodes are the mesh's vertices, "
        "but the file has no mesh)"
    )
