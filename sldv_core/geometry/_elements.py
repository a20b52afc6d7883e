"""Finite elements to surface triangles and line segments (numpy only).

Every reader (UFF 2412, VTK cells) reduces its elements to three kinds of
pieces, and this module turns the pieces into the :class:`Geometry` arrays:

- *rings*: a surface element's boundary nodes in order around it (corner,
  midside, corner, ... for higher-order elements), with its number of corners;
- *solids*: a solid element's corner faces (each a ring of corner nodes);
- *chains*: a rod, beam or trace line, as nodes in order (``-1`` lifts the pen).

Surfaces are counted once: two rings with the same node set (a shell skin on a
solid face, or an element written twice) give one polygon. A solid face is
outer when no other solid shares its corner set.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SOLID_FACES",
    "N_CORNERS",
    "row_groups",
    "distinct_rows",
    "triangulate_ring",
    "surface_triangles",
    "unique_segments",
    "chain_segments",
]

# Corner faces of the linear solids (I-DEAS and VTK number the corners alike: the bottom face, then the
# top). Only the topology matters: each outer face is turned away from its own solid's centroid when used.
SOLID_FACES = {
    "tetra": ((0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)),
    "wedge": ((0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (0, 3, 5, 2)),
    "hexahedron": ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (0, 4, 7, 3)),
    "pyramid": ((0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (0, 4, 3)),
}

N_CORNERS = {kind: 1 + max(max(f) for f in faces) for kind, faces in SOLID_FACES.items()}


def triangulate_ring(ring, n_corners: int) -> list[tuple[int, int, int]]:
    """Triangles covering a surface element given by its boundary ring.

    A linear element (ring of corners only) is fanned from its first node. A
    higher-order one loses an ear at each corner (corner with its two
    neighbours) and the polygon of midside nodes left over is fanned, so every
    node of the element is a triangle vertex. Orientation follows the ring.

    Examples
    --------
    >>> triangulate_ring([10, 11, 12, 13], 4)            # a quadrilateral: two triangles
    [(10, 11, 12), (10, 12, 13)]
    >>> len(triangulate_ring([0, 1, 2, 3, 4, 5], 3))     # a six-node triangle: four
    4
    """
    ring = [int(r) for r in ring]
    n = len(ring)
    if n < 3:
        return []
    if n == n_corners:
        return [(ring[0], ring[k], ring[k + 1]) for k in range(1, n - 1)]
    step = n // n_corners
    ears = [(ring[(c - 1) % n], ring[c], ring[(c + 1) % n]) for c in range(0, n, step)]
    inner = [ring[k] for k in range(n) if k % step]
    return ears + [(inner[0], inner[k], inner[k + 1]) for k in range(1, len(inner) - 1)]


def row_groups(keys: np.ndarray):
    """(first, inverse, counts) of the distinct rows of an int array, like ``np.unique(axis=0)`` but by a
    lexicographic sort of the columns, which is several times faster on many short rows."""
    n = len(keys)
    order = np.lexsort(keys.T[::-1])
    srt = keys[order]
    new = np.ones(n, dtype=bool)
    new[1:] = (srt[1:] != srt[:-1]).any(axis=1)
    group_sorted = np.cumsum(new) - 1
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = group_sorted
    counts = np.bincount(group_sorted)
    first = np.full(len(counts), n, dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(n))
    return first, inverse, counts


def distinct_rows(keys: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of each distinct row of ``keys``, in order."""
    if not len(keys):
        return np.zeros(0, dtype=np.int64)
    return np.sort(row_groups(keys)[0])


def surface_triangles(rings, solids, points) -> np.ndarray:
    """(k, 3) int64 triangles of the surface elements and of the solids' outer faces, each surface once.

    Parameters
    ----------
    rings : list of (array_like of shape (k, L), int)
        Surface elements by groups: boundary rings (node indices, L nodes each) and their number of corners.
    solids : list of (str, array_like of shape (k, c))
        Solid elements by groups: kind (a key of :data:`SOLID_FACES`) and corner node indices.
    points : ndarray, shape (n, 3)
        Node coordinates, used to turn each outer face away from its solid.

    Examples
    --------
    >>> import numpy as np
    >>> cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    >>> surface_triangles([], [("hexahedron", [range(8)])], cube).shape   # 6 faces, 12 triangles
    (12, 3)
    >>> two = np.vstack([cube, cube[4:] + [0, 0, 1]])
    >>> surface_triangles([], [("hexahedron", [range(8), range(4, 12)])], two).shape
    (20, 3)
    """
    points = np.asarray(points, dtype=float)
    # every face of every solid, by face size, with the centroid of its own solid
    faces: dict[int, list] = {}
    for kind, corners in solids:
        c = np.asarray(corners, dtype=np.int64).reshape(-1, N_CORNERS[kind])
        if not len(c):
            continue
        centre = points[c].mean(axis=1)
        for f in SOLID_FACES[kind]:
            faces.setdefault(len(f), []).append((c[:, list(f)], centre))
    groups: dict[tuple[int, int], list] = {}
    for size, parts in faces.items():
        f = np.concatenate([p[0] for p in parts])
        centre = np.concatenate([p[1] for p in parts])
        _, inverse, counts = row_groups(np.sort(f, axis=1))
        outer = counts[inverse] == 1
        f, centre = f[outer], centre[outer]
        a, b, c = points[f[:, 0]], points[f[:, 1]], points[f[:, 2]]
        inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), points[f].mean(axis=1) - centre) < 0
        f[inward] = f[inward, ::-1]
        # outer solid faces first: a shell skin on a solid then takes their outward orientation
        groups.setdefault((size, size), []).append(f)
    for ring, nc in rings:
        arr = np.asarray(ring, dtype=np.int64)
        if arr.size:
            arr = arr.reshape(-1, arr.shape[-1])
            groups.setdefault((arr.shape[1], int(nc)), []).append(arr)
    tris = []
    for (width, nc), parts in groups.items():
        g = np.concatenate(parts)
        keys = np.sort(g, axis=1)
        distinct = 1 + (np.diff(keys, axis=1) != 0).sum(axis=1)
        g, keys = g[distinct >= 3], keys[distinct >= 3]
        g = g[distinct_rows(keys)]
        pattern = np.asarray(triangulate_ring(range(width), nc), dtype=np.int64)
        if len(g) and len(pattern):
            tris.append(g[:, pattern].reshape(-1, 3))
    out = np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)
    # a collapsed element (a triangle written as a quadrilateral with a node repeated) leaves slivers
    return out[(out[:, 0] != out[:, 1]) & (out[:, 1] != out[:, 2]) & (out[:, 0] != out[:, 2])]


def chain_segments(chain) -> list[tuple[int, int]]:
    """Consecutive node pairs of a polyline; a ``-1`` entry lifts the pen.

    Examples
    --------
    >>> chain_segments([1, 2, 3, -1, 3, 4, -1, -1, 5])
    [(1, 2), (2, 3), (3, 4)]
    """
    out = []
    prev = -1
    for node in chain:
        node = int(node)
        if node >= 0 and prev >= 0:
            out.append((prev, node))
        prev = node
    return out


def unique_segments(pairs) -> np.ndarray:
    """(k, 2) int64 distinct unordered node pairs (smaller index first), self-pairs dropped, first-seen order.

    Examples
    --------
    >>> unique_segments([(2, 1), (1, 2), (3, 3), (0, 4)]).tolist()
    [[1, 2], [0, 4]]
    """
    arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    arr = np.sort(arr, axis=1)
    arr = arr[arr[:, 0] != arr[:, 1]]
    if not len(arr):
        return arr
    return arr[distinct_rows(arr)]
