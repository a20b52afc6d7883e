"""Result vectors of UFF datasets 55 and 2414 turned from each node's displacement system into the part frame.

The node datasets name, per node, the *displacement coordinate system* (2411 record 1 field 3, 15 field
3) in which the node's results are given; datasets 2420 and 18 define the systems (see
``docs/geometry.md``). For a Cartesian system (type 0) the vector turns by the system's axes. For a
cylindrical (1) or spherical (2) one the components are along the local unit vectors at the node,
which depend on where the node is in that system: (e_r, e_theta, e_z) about the system's z axis, and
(e_r, e_theta, e_phi) with theta the angle from the system's z axis and phi the azimuth from its x
axis in its xy plane (the dataset descriptions give no angle convention; this is NX Nastran's, whose
displacement directions of CORD2C and CORD2S are these). On the axis (the angle undefined) the angles
are taken as 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import FileFormatError
from ._notes import GeometryNote
from ._uff_read import coordinate_systems, to_part_frame

__all__ = ["NodeFrames", "node_frames", "local_basis", "vectors_to_part", "NODE_SETS"]

#: The datasets :func:`node_frames` reads: nodes and coordinate systems.
NODE_SETS = (15, 2411, 18, 2420)


@dataclass(frozen=True)
class NodeFrames:
    """Where each node of a UFF file is (part frame, file units) and its displacement system.

    Parameters
    ----------
    node_ids : ndarray of int64, shape (n,)
        The node numbers of datasets 15 and 2411.
    positions : ndarray, shape (n, 3)
        The nodes in the part frame, the file's length units (the systems' origins are in them too).
    disp_cs : ndarray of int64, shape (n,)
        Each node's displacement coordinate system number.
    systems : dict
        System number -> (type, R, origin), see :func:`~sldv_core.geometry._uff_read.coordinate_systems`.
    source : str
        The file, named in messages.
    """

    node_ids: np.ndarray
    positions: np.ndarray
    disp_cs: np.ndarray
    systems: dict = field(repr=False)
    source: str = ""

    @property
    def has_local_systems(self) -> bool:
        """Whether the file defines any system other than the part frame itself."""
        return any(
            typ != 0 or not np.allclose(rot, np.eye(3)) or not np.allclose(org, 0)
            for typ, rot, org in self.systems.values()
        )

    def bases(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per node of ``ids`` the matrix turning its result vector into the part frame.

        Parameters
        ----------
        ids : ndarray of int64, shape (k,)
            The nodes the results are given at.

        Returns
        -------
        bases : ndarray, shape (k, 3, 3)
            ``bases[i] @ local`` is node i's vector in the part frame (identity for system 0).
        known : ndarray of bool, shape (k,)
            Whether the node is defined in the file; an undefined node is taken as global.

        Raises
        ------
        FileFormatError
            A node names a displacement system that the file does not define, or of a type other
            than 0, 1, 2.
        """
        ids = np.asarray(ids, dtype=np.int64)
        out = np.broadcast_to(np.eye(3), (len(ids), 3, 3)).copy()
        order = np.argsort(self.node_ids)
        pos = np.clip(np.searchsorted(self.node_ids[order], ids), 0, max(len(order) - 1, 0))
        known = (self.node_ids[order][pos] == ids) if len(order) else np.zeros(len(ids), bool)
        rows = order[pos]
        cs = np.where(known, self.disp_cs[rows] if len(order) else 0, 0)
        for num in np.unique(cs):
            if num == 0 and 0 not in self.systems:
                continue  # system 0 is the part frame unless the file defines it
            sel = np.flatnonzero(cs == num)
            if int(num) not in self.systems:
                raise FileFormatError(
                    f"{self.source}: node {int(ids[sel[0]])} names displacement coordinate system {int(num)}, "
                    "which the file does not define (no dataset 2420 or 18 entry)"
                )
            typ, rot, origin = self.systems[int(num)]
            if typ not in (0, 1, 2):
                raise FileFormatError(
                    f"{self.source}: coordinate system {int(num)} (displacement system of node {int(ids[sel[0]])}) "
                    f"has type {typ}, not 0 (Cartesian), 1 (cylindrical) or 2 (spherical)"
                )
            local = (self.positions[rows[sel]] - origin) @ rot  # the nodes in the system's Cartesian axes
            out[sel] = rot @ local_basis(typ, local)
        return out, known


def local_basis(kind: int, local: np.ndarray) -> np.ndarray:
    """The unit vectors of a coordinate system at points, as columns, in the system's Cartesian axes.

    Parameters
    ----------
    kind : int
        0 Cartesian (x, y, z), 1 cylindrical (e_r, e_theta, e_z), 2 spherical (e_r, e_theta, e_phi).
    local : ndarray, shape (k, 3)
        The points in the system's Cartesian axes (relative to its origin).

    Returns
    -------
    ndarray, shape (k, 3, 3)
        Column j is the unit vector of component j at each point.
    """
    x, y, z = np.asarray(local, dtype=float).T
    k = len(x)
    if kind == 0:
        return np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
    phi = np.arctan2(y, x)  # azimuth in the xy plane from x (cylindrical: its theta)
    cp, sp, zero = np.cos(phi), np.sin(phi), np.zeros(k)
    if kind == 1:
        cols = [(cp, sp, zero), (-sp, cp, zero), (zero, zero, np.ones(k))]
    else:
        th = np.arctan2(np.hypot(x, y), z)  # from the z axis
        ct, st = np.cos(th), np.sin(th)
        cols = [(st * cp, st * sp, ct), (ct * cp, ct * sp, -st), (-sp, cp, zero)]
    return np.stack([np.stack(c, axis=-1) for c in cols], axis=-1)


def node_frames(sets: Sequence[dict], source: str) -> NodeFrames | None:
    """Give the :class:`NodeFrames` of a file's pyuff datasets (15, 2411, 18, 2420), or None without nodes.

    Positions are read as :func:`~sldv_core.geometry.read_geometry` reads them by default: 2411 as
    written (part system), 15 through its definition system.

    Parameters
    ----------
    sets : sequence of dict
        The datasets as :func:`~sldv_core.geometry.read_uff_sets` gives them (others are ignored).
    source : str
        The file, named in messages.

    Returns
    -------
    NodeFrames or None
        Each node's position and displacement system; None when the sets hold no nodes.

    Examples
    --------
    >>> node_frames([], "empty.unv") is None
    True
    """
    ids, xyz, def_cs, disp = [], [], [], []
    for s in sets:
        if s["type"] in (15, 2411):
            ids.append(np.asarray(s["node_nums"], dtype=float).astype(np.int64))
            xyz.append(np.column_stack([np.asarray(s[c], dtype=float) for c in "xyz"]))
            n = len(ids[-1])
            d = np.asarray(s["def_cs"], dtype=float).astype(np.int64)
            def_cs.append(d if s["type"] == 15 else np.zeros(n, np.int64))
            disp.append(np.asarray(s.get("disp_cs", np.zeros(n)), dtype=float).astype(np.int64))
    if not ids:
        return None
    systems = coordinate_systems(sets)
    positions = to_part_frame(np.concatenate(xyz), np.concatenate(def_cs), systems, source)
    return NodeFrames(np.concatenate(ids), positions, np.concatenate(disp), systems, source)


def vectors_to_part(frames: NodeFrames | None, ids, vectors: np.ndarray) -> tuple[np.ndarray, GeometryNote | None]:
    """Result vectors (..., k, 3) at nodes ``ids`` turned into the part frame, real and imaginary parts alike.

    Nodes the file does not define (or all, when ``frames`` is None) are taken as global; the note
    says so when the file defines other systems, else it is None.
    """
    if frames is None:
        return vectors, None
    bases, known = frames.bases(ids)
    out = np.einsum("nij,...nj->...ni", bases, vectors)
    note = None
    if not known.all() and frames.has_local_systems:
        missing = np.asarray(ids)[~known]
        note = GeometryNote(
            "result-frames",
            f"{len(missing)} of {len(known)} result nodes (first {int(missing[0])}) are not defined in the file, "
            "so their vectors were read as global, though the file defines other coordinate systems",
        )
    return out, note
