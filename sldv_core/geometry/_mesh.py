"""A minimal triangle mesh: the structure geometry as sldv_core sees it.

Kept free of VTK so that ``sldv_core`` imports anywhere; the plugin converts
to and from PyVista, and :mod:`sldv_core.aiming` builds a VTK locator lazily.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import InputError

__all__ = ["TriangleMesh"]


def _immutable(a: np.ndarray) -> bool:
    """Whether nothing can write into ``a``: it and every array it views are read-only (bytes at most below)."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return a is None or isinstance(a, bytes)


def _frozen(a: np.ndarray, given: object) -> np.ndarray:
    """``a`` made read-only, copied first when someone else could still write into its memory."""
    if _immutable(a):
        return a
    if a is given or not a.flags.owndata:  # the caller's own array, or a view of it
        a = a.copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class TriangleMesh:
    """Vertices (mm, structure frame) and triangles (vertex indices).

    A mesh is immutable: its arrays are read-only (copied from the caller's when they could
    still be written to), so what is derived from them once (the bounding box, the ray
    caster's locator) holds for the object's life.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Vertex coordinates, mm; kept as float64.
    faces : array_like of int, shape (k, 3)
        Vertex indices of each triangle, counter-clockwise seen from the side the normal points
        to; kept as int64.

    Examples
    --------
    >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> m.face_normals().tolist()
    [[0.0, 0.0, 1.0]]
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        vert = v.as_points(self.vertices, "vertices")
        try:
            faces = np.asarray(self.faces, dtype=np.int64)
        except (TypeError, ValueError):
            raise InputError("faces must be integer vertex indices of shape (k, 3)") from None
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise InputError(f"faces must have shape (k, 3); got {faces.shape}")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vert)):
            raise InputError(f"faces refer to vertices outside 0..{len(vert) - 1}")
        object.__setattr__(self, "vertices", _frozen(vert, self.vertices))
        object.__setattr__(self, "faces", _frozen(faces, self.faces))

    def __reduce__(self):
        # Rebuilt through the constructor: read-only arrays again, and no derived values carried over.
        return (type(self), (self.vertices, self.faces))

    @property
    def n_faces(self) -> int:
        """Number of triangles."""
        return len(self.faces)

    def face_centers(self) -> np.ndarray:
        """Compute the centroid of each triangle.

        Returns
        -------
        ndarray, shape (k, 3)
            Mean of each triangle's three vertices, mm.
        """
        return self.vertices[self.faces].mean(axis=1)

    def face_normals(self, index: ArrayLike | None = None) -> np.ndarray:
        """Compute the unit normal of each triangle, by the right-hand rule on its vertex order.

        Parameters
        ----------
        index : array_like of int, optional
            The triangles wanted (any shape); all of them when None. Only those are computed:
            ``face_normals(i)`` equals ``face_normals()[i]`` at the cost of ``len(i)`` triangles.

        Returns
        -------
        ndarray, shape (k, 3) or index.shape + (3,)
            Unit normals; zero for a degenerate (zero-area) triangle.

        Examples
        --------
        >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 2], [0, 3, 1]])
        >>> m.face_normals([1]).tolist()
        [[0.0, 1.0, 0.0]]
        """
        tri = self.faces if index is None else self.faces[np.asarray(index, dtype=np.int64)]
        a, b, c = (self.vertices[tri[..., k]] for k in range(3))
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        return n / np.where(norm > 0, norm, 1.0)

    def face_areas(self) -> np.ndarray:
        """Compute the area of each triangle.

        Returns
        -------
        ndarray, shape (k,)
            Areas, mm^2.
        """
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)

    def vertex_normals(self) -> np.ndarray:
        """Compute a unit normal at each vertex: the area-weighted mean of the adjacent face normals.

        Returns
        -------
        ndarray, shape (n, 3)
            Unit normals; zero at a vertex of no triangle.
        """
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        n = np.cross(b - a, c - a)  # length is twice the area: the weight we want
        out = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(out, self.faces[:, k], n)
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        return out / np.where(norm > 0, norm, 1.0)

    def bounds(self) -> np.ndarray:
        """Give the bounding box of the vertices.

        Returns
        -------
        ndarray, shape (2, 3)
            Minimum (row 0) and maximum (row 1) corner, mm (a new array; computed once per mesh).
        """
        return self._bounds.copy()

    @cached_property
    def _bounds(self) -> np.ndarray:
        # A pass over every vertex (28 ms at 1e6 triangles): paid once, the arrays being read-only.
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def transformed(self, rotation: Rotation, translation: ArrayLike) -> TriangleMesh:
        """Move the mesh rigidly: ``p -> translation + rotation.apply(p)``.

        Parameters
        ----------
        rotation : scipy.spatial.transform.Rotation
            The rotation applied to every vertex.
        translation : array_like, shape (3,)
            The shift applied after it, mm.

        Returns
        -------
        TriangleMesh
            A new mesh with the same faces.

        Examples
        --------
        >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
        >>> moved = m.transformed(Rotation.from_euler("z", 90, degrees=True), [10.0, 0, 0])
        >>> moved.vertices.round(9).tolist()
        [[10.0, 0.0, 0.0], [10.0, 1.0, 0.0], [9.0, 0.0, 0.0]]
        """
        # scipy's apply takes writable buffers only (its Cython view is not const): hand it a copy
        moved = np.asarray(translation, float) + rotation.apply(np.array(self.vertices))
        return TriangleMesh(moved, self.faces)
