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

__all__ = ["SOLID_FACES", "triangulate_ring", "surface_triangles", "unique_segments", "chain_segments"]

# Corner faces of the linear solids, in corner order, oriented outward for the usual
# (I-DEAS and VTK alike) corner numbering: the bottom face listed first, seen from below.
SOLID_FACES = {
    "tetra": ((0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)),
    "wedge": ((0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (0, 3, 5, 2)),
    "hexahedron": ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (0, 4, 7, 3)),
    "pyramid": ((0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (0, 4, 3)),
}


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


def _dedupe_rings(rings: list[tuple[tuple[int, ...], int]]) -> list[tuple[tuple[int, ...], int]]:
    seen: set[tuple[int, ...]] = set()
    out = []
    for ring, nc in rings:
        key = tuple(sorted(ring))
        if len(set(ring)) < 3 or key in seen:
            continue
        seen.add(key)
        out.append((ring, nc))
    return out


def surface_triangles(rings, solids, points) -> np.ndarray:
    """(k, 3) int64 triangles of the surface elements and of the solids' outer faces, each surface once.

    Parameters
    ----------
    rings : list of (sequence of int, int)
        Surface elements: boundary ring (node indices) and number of corners.
    solids : list of (str, sequence of int)
        Solid elements: kind (a key of :data:`SOLID_FACES`) and corner node indices.
    points : ndarray, shape (n, 3)
        Node coordinates, used to turn each outer face away from its solid.

    Examples
    --------
    >>> import numpy as np
    >>> cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    >>> surface_triangles([], [("hexahedron", range(8))], cube).shape   # 6 faces, 12 triangles
    (12, 3)
    >>> two = np.vstack([cube, cube[4:] + [0, 0, 1]])
    >>> surface_triangles([], [("hexahedron", range(8)), ("hexahedron", range(4, 12))], two).shape
    (20, 3)
    """
    faces = []
    for kind, corners in solids:
        corners = [int(c) for c in corners]
        faces.extend((tuple(corners[k] for k in f), corners) for f in SOLID_FACES[kind])
    counts: dict[tuple[int, ...], int] = {}
    for face, _ in faces:
        key = tuple(sorted(face))
        counts[key] = counts.get(key, 0) + 1
    outer = []
    for face, corners in faces:
        if counts[tuple(sorted(face))] != 1:
            continue
        a, b, c = (points[face[k]] for k in range(3))
        outward = np.dot(np.cross(b - a, c - a), points[list(face)].mean(axis=0) - points[corners].mean(axis=0))
        outer.append((face if outward >= 0 else face[::-1], len(face)))
    tris: list[tuple[int, int, int]] = []
    # outer solid faces first: a shell skin on a solid then takes their outward orientation
    for ring, nc in _dedupe_rings(outer + [(tuple(int(r) for r in ring), nc) for ring, nc in rings]):
        tris.extend(triangulate_ring(ring, nc))
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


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
    _, first = np.unique(arr, axis=0, return_index=True)
    return arr[np.sort(first)]
