"""The structure datasets of a UFF export: units (164), systems (2420), nodes (2411), elements (2412), traces (82).

Written here as text, a few thousand records at a time, in the fixed formats of the dataset
descriptions (``docs/geometry.md``): pyuff writes them one Python call per value and its 82
writer miscounts a trace with repeated nodes. The node numbering of an export is
:class:`Numbering`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..exceptions import InputError

__all__ = ["Numbering", "numbering", "write_164", "write_2420", "write_2411", "write_2412", "write_82", "traces"]

#: Largest node (and coordinate system) label: the 2411 and 2420 fields are I10, read as 32-bit integers.
MAX_LABEL = 2**31 - 1
#: Nodes per trace line (82 record 1 field 2: "max 250").
TRACE_NODES = 250
#: FE descriptor of a campaign's surface triangles in 2412: thin shell, linear triangle.
TRIANGLE_DESCRIPTOR = 91
#: What 164 says: I-DEAS's system 5, "mm (milli-newton)": length and force factors 1000 (file units per
#: SI unit), temperature factor 1 and offset 273.15 (as FE pre-processors write it, temperature mode 2).
UNITS_164 = (5, "mm (milli-newton)", 2, (1000.0, 1000.0, 1.0, 273.15))
_CHUNK = 4096  # records formatted at once: memory stays small whatever the mesh


def _header(kind: int) -> str:
    return f"{-1:6d}\n{kind:6d}{' ':74s}\n"


def _d(text: str) -> str:
    """Fortran D exponents (1P3D25.16) in a chunk of E-formatted numbers."""
    return text.replace("E", "D")


def _fixed(a) -> np.ndarray:
    """Numbers for D25.16 fields: below 1e-99 in size (a three-digit exponent, one column too many) is 0."""
    a = np.asarray(a, dtype=float)
    return np.where(np.abs(a) < 1e-99, 0.0, a)


def _power_above(n: int) -> int:
    """The smallest power of ten greater than ``n`` (at least 10): labels read as an offset plus a number."""
    return 10 ** max(len(str(int(n))), 1)


@dataclass(frozen=True)
class Numbering:
    """Node labels of an export.

    Parameters
    ----------
    structure : ndarray of int64, shape (n_nodes,)
        Labels of the structure's nodes: its own node ids.
    points : ndarray of int64, shape (n_points,)
        Label of each measurement point, in the campaign's point order.
    is_node : ndarray of bool, shape (n_points,)
        The point is a structure node (same number, same place) and is written once, as that node.
    beam_base : int
        A measurement of placement ``j`` (1, 2, ... in the campaign's order) at a point is node
        ``j * beam_base + points[i]``; its coordinate system has the same label.
    """

    structure: np.ndarray
    points: np.ndarray
    is_node: np.ndarray
    beam_base: int

    def beam(self, placement: int, point: int) -> int:
        """The label of placement ``placement``'s (1-based) measurement at point index ``point``."""
        label = placement * self.beam_base + int(self.points[point])
        if label > MAX_LABEL:
            raise InputError(
                f"the beam node of placement {placement} at node {int(self.points[point])} would be number {label}, "
                f"above UFF's largest label {MAX_LABEL}; export with --no-spectra (spectra=False)"
            )
        return label


def numbering(node_ids, nodes, point_ids, points, point_labels) -> Numbering:
    """The :class:`Numbering` of a structure (``nodes`` mm and their ``node_ids``; or None) and the points.

    ``point_labels`` are :func:`~sldv_core.geometry.node_numbers` of the point ids.

    - With node ids, a point is the structure node of the same number when it is there (within
      1 nm); every other point is numbered after the structure: the power of ten above its
      largest node id plus the point's label.
    - Without node ids (``node_ids`` None: a mesh alone), the points keep their labels, a node at
      a point (within 1 nm) takes that point's label, and the other nodes are numbered after the
      points: the power of ten above the largest point label plus 1, 2, ... in node order.
    - Without a structure (``nodes`` None) the points keep their labels.
    """
    labels = np.asarray(point_labels, dtype=np.int64)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    is_node = np.zeros(len(labels), dtype=bool)
    if nodes is None or not len(nodes):
        structure = np.zeros(0, dtype=np.int64)
    elif node_ids is None:
        nodes = np.asarray(nodes, dtype=float)
        structure = _power_above(labels.max()) + np.arange(1, len(nodes) + 1, dtype=np.int64)
        dist, at = cKDTree(nodes).query(pts)
        for i in np.flatnonzero(dist <= 1e-6)[::-1]:  # the first point at a node names it
            structure[at[i]] = labels[i]
        is_node = (dist <= 1e-6) & (structure[at] == labels)
    else:
        structure = np.asarray(node_ids, dtype=np.int64)
        where = {int(n): k for k, n in enumerate(structure)}
        own = labels.copy()
        for i, pid in enumerate(map(str, point_ids)):  # the id itself, whatever the other ids are
            k = where.get(int(pid)) if pid.isdigit() and str(int(pid)) == pid else None
            if k is not None and np.abs(pts[i] - nodes[k]).max() <= 1e-6:
                is_node[i], own[i] = True, int(pid)
        base = _power_above(structure.max())
        labels = np.where(is_node, own, base + labels)
    top = int(max(labels.max(initial=0), structure.max(initial=0)))
    if top > MAX_LABEL:
        raise InputError(f"node number {top} is above UFF's largest label {MAX_LABEL}: rename the measurement points")
    return Numbering(structure, labels, is_node, _power_above(top))


def write_164(out) -> None:
    """Units: sldv's numbers are mm (lengths), mm/s (velocities), s and Hz."""
    code, text, temp_mode, factors = UNITS_164
    out.write(_header(164) + f"{code:10d}{text:<20s}{temp_mode:10d}\n")
    out.write(_d("".join(f"{f:25.17E}" for f in factors[:3]) + f"\n{factors[3]:25.17E}\n") + f"{-1:6d}\n")


def beam_axes(direction: np.ndarray) -> np.ndarray:
    """Rows x, y, z of a right-handed frame whose z is each unit ``direction`` (k, 3): (k, 3, 3).

    x is the global axis least along z, made perpendicular to it: any choice does, since only
    the +Z direction of the system means something.
    """
    z = np.asarray(direction, dtype=float).reshape(-1, 3)
    ref = np.eye(3)[np.argmin(np.abs(z), axis=1)]
    x = ref - np.einsum("ij,ij->i", ref, z)[:, None] * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=1)


def write_2420(out, labels, origins, directions, names) -> None:
    """Cartesian systems at ``origins`` (mm) whose +Z is ``directions``: records 5-7 the axes, 8 the origin."""
    out.write(_header(2420) + f"{1:10d}\n{'sldv beam directions':<80s}\n")
    for s in range(0, len(labels), _CHUNK):
        axes, org = _fixed(beam_axes(directions[s : s + _CHUNK])), _fixed(origins[s : s + _CHUNK])
        parts = []
        for lab, name, m, o in zip(labels[s : s + _CHUNK], names[s : s + _CHUNK], axes, org):
            rows = _d("".join("%25.16E%25.16E%25.16E\n" % tuple(r) for r in (*m, o)))
            parts.append(f"{int(lab):10d}{0:10d}{8:10d}\n{name[:80].replace(chr(10), ' '):<80s}\n{rows}")
        out.write("".join(parts))
    out.write(f"{-1:6d}\n")


def write_2411(out, groups) -> None:
    """Nodes: ``groups`` of (labels, xyz mm (k, 3), displacement systems or None), in the part frame."""
    out.write(_header(2411))
    for labels, xyz, disp in groups:
        xyz = _fixed(xyz).reshape(-1, 3)
        disp = np.zeros(len(xyz), dtype=np.int64) if disp is None else np.asarray(disp, dtype=np.int64)
        for s in range(0, len(xyz), _CHUNK):
            rows = zip(labels[s : s + _CHUNK], disp[s : s + _CHUNK], xyz[s : s + _CHUNK])
            out.write(_d("".join("%10d%10d%10d%10d\n%25.16E%25.16E%25.16E\n" % (n, 0, d, 1, *p) for n, d, p in rows)))
    out.write(f"{-1:6d}\n")


def write_2412(out, faces, labels) -> None:
    """The mesh's triangles as thin-shell linear triangles, numbered 1, 2, ..., through node ``labels``."""
    out.write(_header(2412))
    for s in range(0, len(faces), _CHUNK):
        tri = labels[np.asarray(faces[s : s + _CHUNK])]
        out.write(
            "".join(
                "%10d%10d%10d%10d%10d%10d\n%10d%10d%10d\n" % (s + k + 1, TRIANGLE_DESCRIPTOR, 1, 1, 7, 3, *t)
                for k, t in enumerate(tri.tolist())
            )
        )
    out.write(f"{-1:6d}\n")


def traces(lines, n_nodes: int) -> list[list[int]]:
    """Line segments (k, 2) as trace lines of node indices, -1 lifting the pen, at most TRACE_NODES each.

    Each chain follows unvisited segments from a node of odd degree (an end) while it can, so a
    polyline is drawn in one stroke; a chain longer than a trace goes on in the next trace from
    the node it reached.
    """
    lines = np.asarray(lines, dtype=np.int64).reshape(-1, 2)
    if not len(lines):
        return []
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n_nodes)]
    for e, (a, b) in enumerate(lines.tolist()):
        adj[a].append((e, b))
        adj[b].append((e, a))
    used = np.zeros(len(lines), dtype=bool)
    nxt = [0] * n_nodes  # per node, the first of its segments not yet looked at
    odd = [n for n in range(n_nodes) if len(adj[n]) % 2]
    chains = []
    for start in odd + [int(a) for a in lines[:, 0]]:
        chain = [start]
        node = start
        while True:
            while nxt[node] < len(adj[node]) and used[adj[node][nxt[node]][0]]:
                nxt[node] += 1
            if nxt[node] == len(adj[node]):
                break
            e, node = adj[node][nxt[node]]
            used[e] = True
            chain.append(node)
        if len(chain) > 1:
            chains.append(chain)
    out: list[list[int]] = []
    current: list[int] = []
    for chain in chains:
        pieces = [chain[s : s + TRACE_NODES] for s in range(0, len(chain) - 1, TRACE_NODES - 1)]
        for piece in pieces:
            if current and len(current) + 1 + len(piece) > TRACE_NODES:
                out.append(current)
                current = []
            current = current + [-1] + piece if current else list(piece)
    if current:
        out.append(current)
    return out


def write_82(out, number: int, trace: list[int], labels) -> None:
    """One trace line: node labels of ``trace`` indices, 0 for each -1 (pen up)."""
    nums = [0 if i < 0 else int(labels[i]) for i in trace]
    body = "".join("".join(f"{n:10d}" for n in nums[s : s + 8]) + "\n" for s in range(0, len(nums), 8))
    out.write(_header(82) + f"{number:10d}{len(nums):10d}{2:10d}\n{'sldv structure lines':<80s}\n{body}{-1:6d}\n")
