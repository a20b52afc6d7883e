"""The head of a campaign: its points and placements, as opening reads them.

:class:`Head` is what a campaign keeps in memory whether or not it is bound to a
file (measurements and the stored fusion are read from the file when asked):
the measurement points and the head placements. It is read from a file, with
the campaign's description, by :func:`read_head` and kept in step with
what other processes add by :meth:`Head.catch_up`; it never writes (the
campaign writes through its :class:`~sldv_core.campaign._filestore.CampaignStore`,
then updates the head).
"""

from __future__ import annotations

import sqlite3

import numpy as np

from .. import validation as v
from ..exceptions import FileFormatError, InputError
from ..geometry import Geometry, TriangleMesh
from . import _store as store
from ._records import Placement

__all__ = ["Head", "read_head", "description"]


class Head:
    """A campaign's points and placements, in memory.

    Attributes
    ----------
    point_ids : list of str
        The measurement points' ids, in order.
    points : ndarray, shape (n, 3)
        Their coordinates (mm).
    normals : ndarray, shape (n, 3), or None
        Their unit normals.
    point_index : dict of str to int
        Row of each point id.
    placements : dict of str to Placement
        The head placements, in the order they were added.
    placement_seq : dict of str to int
        The stored row number of each placement (a file's ``placements.seq``).
    n_batches : int
        Point batches of the file taken in (the points after them are new).
    """

    def __init__(self):
        self.point_ids: list[str] = []
        self.points = np.zeros((0, 3))
        self.normals: np.ndarray | None = None
        self.point_index: dict[str, int] = {}
        self.placements: dict[str, Placement] = {}
        self.placement_seq: dict[str, int] = {}
        self.n_batches = 0

    # ------------------------------------------------------------------ points
    def new_points(self, point_ids, points, normals) -> tuple[list, np.ndarray, np.ndarray | None]:
        """The checked ids, coordinates and normals of points to add (not yet checked against the head)."""
        xyz = v.as_points(points, "points")
        n0 = len(self.point_ids)
        ids = [str(p) for p in (point_ids if point_ids is not None else range(n0, n0 + len(xyz)))]
        nrm = None if normals is None else v.as_points(normals, "normals")
        v.same_length(point_ids=np.empty(len(ids)), points=xyz, **({} if nrm is None else {"normals": nrm}))
        return ids, xyz, nrm

    def check_new_points(self, ids: list, nrm) -> None:
        """Refuse ids already used (or repeated) and normals given for some points only."""
        seen: set = set()
        dup = sorted({p for p in ids if p in self.point_index or p in seen or seen.add(p)})
        if dup:
            raise InputError(f"point ids already used: {', '.join(dup[:5])}")
        if self.point_ids and (nrm is None) != (self.normals is None):
            raise InputError("give normals for all measurement points or for none")

    def add_points(self, ids: list, xyz: np.ndarray, nrm) -> None:
        """Append checked points."""
        start = len(self.point_index)
        self.point_index.update(zip(ids, range(start, start + len(ids))))
        self.point_ids = self.point_ids + ids
        self.points = np.concatenate([self.points, xyz]) if len(self.points) else xyz
        if nrm is not None:
            self.normals = nrm if self.normals is None else np.concatenate([self.normals, nrm])

    def take_batches(self, batches) -> None:
        """Append the point batches read from a file, ``(batch, ids, xyz, normals)`` each."""
        for batch, ids, xyz, normals in batches:
            self.add_points([str(p) for p in ids], xyz, normals)
            self.n_batches = batch

    # ------------------------------------------------------------------ placements
    def take_placements(self, rows, source: str) -> None:
        """Replace the placements by those read from a file, ``(seq, id, doc)`` each."""
        self.placements = {pid: Placement.from_doc(doc, source) for _, pid, doc in rows}
        self.placement_seq = {pid: seq for seq, pid, _ in rows}

    def choose_placement_id(self, wanted: str | None) -> str:
        """``wanted`` checked, or the first free ``"P<k>"``; InputError if it is taken."""
        n = len(self.placements)
        pid = (
            v.check_id(wanted)
            if wanted is not None
            else next(f"P{k}" for k in range(n + 1, n + 2 + n) if f"P{k}" not in self.placements)
        )
        if pid in self.placements:
            raise InputError(f"placement id {pid!r} already exists")
        return pid

    def catch_up(self, conn: sqlite3.Connection, source: str) -> None:
        """Take in the points and placements that other connections committed to the file."""
        self.take_batches(store.read_point_batches(conn, source, after=self.n_batches))
        self.take_placements(store.read_placements(conn, source), source)

    def check_fusion(self, fusion, source: str) -> None:
        """Refuse a stored fusion that names a placement or point this head does not have."""
        if fusion is None:
            return
        for pid in fusion.placement_ids:
            if pid not in self.placements:
                raise store.missing(source, f"the stored fusion refers to placement {pid!r}, which is not in the file")
        for pt in fusion.point_ids:
            if pt not in self.point_index:
                raise store.missing(
                    source, f"the stored fusion refers to measurement point {pt!r}, which is not in the file"
                )


def description(raw: dict) -> dict:
    """The campaign's own fields from a file's meta and geometry rows (``read_head`` of the store)."""
    m = raw["meta"]
    out = {
        "name": m.get("name", ""),
        "description": m.get("description", ""),
        "meta": m.get("meta", {}),
        "created_utc": m.get("created_utc", ""),
        "geometry_path": None,
        "mesh": None,
        "geometry": None,
    }
    if raw["geometry"] is not None:
        gpath, verts, faces = raw["geometry"]
        out["geometry_path"], out["mesh"] = gpath, None if verts is None else TriangleMesh(verts, faces)
    out["geometry"] = structure(raw.get("structure"), out["mesh"], out["geometry_path"])
    return out


def structure(row, mesh: TriangleMesh | None, path: str | None) -> Geometry | None:
    """The campaign's :class:`~sldv_core.geometry.Geometry` from its ``structure`` row (None without one).

    The row's nodes are None when they are the mesh's vertices (stored once).
    """
    if row is None:
        return None
    node_ids, nodes, lines, doc = row
    if nodes is None:
        if mesh is None:
            raise InputError("the structure's nodes are the mesh's vertices, but the file has no mesh")
        nodes = mesh.vertices
    same = mesh is not None and mesh.vertices.shape == np.shape(nodes) and np.array_equal(mesh.vertices, nodes)
    return Geometry(
        node_ids=node_ids,
        nodes=nodes,
        mesh=mesh if same else None,
        lines=lines,
        units=doc.get("units"),
        length_factor_to_mm=float(doc.get("length_factor_to_mm", 1.0)),
        source=str(doc.get("source") or path or "the campaign"),
    )


def read_head(conn: sqlite3.Connection, source: str) -> tuple[dict, Head]:
    """The description (:func:`description`) and head of an open version-2 file, its rows checked.

    Raises FileFormatError naming what is wrong.
    """
    raw = store.read_head(conn, source)
    head = Head()
    try:
        chunk_lines = raw["meta"].get("chunk_lines", store.CHUNK_LINES)
        if chunk_lines != store.CHUNK_LINES:
            raise FileFormatError(
                f"{source}: campaign file stores {chunk_lines} lines per chunk; this sldv reads {store.CHUNK_LINES}"
            )
        fields = description(raw)
        head.take_batches(raw["points"])
        head.take_placements(raw["placements"], source)
    except FileFormatError:
        raise
    except (InputError, KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"{source}: damaged campaign file: inconsistent contents ({exc})") from None
    return fields, head
