"""Ray casting against a :class:`~sldv_core.geometry.TriangleMesh`: VTK's locator, or numpy.

VTK is imported inside the functions only, so that :mod:`sldv_core` imports
where VTK is absent. With ``engine="auto"`` (the default) VTK is used when it
is installed and the plain-numpy caster of :mod:`sldv_core.geometry._raycast` otherwise:
same answers, but the numpy one tests every ray against every triangle.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..exceptions import InputError, MissingDependencyError, ShapeMismatchError
from ..optional import import_optional
from . import _raycast
from ._mesh import TriangleMesh

__all__ = ["visible_from", "closest_face", "default_tolerance_mm", "check_mesh", "ray_engine", "mesh_locator"]

ENGINES = ("auto", "vtk", "numpy")

# Parametric tolerance handed to VTK's cell intersection: tiny, because the
# "own surface" margin is applied explicitly by shortening the segment.
_VTK_TOL = 1e-12


def _vtk():
    why = dict(purpose="visibility by ray casting", extra="vtk", package="VTK")
    util = import_optional("vtkmodules.util.numpy_support", **why)
    core = import_optional("vtkmodules.vtkCommonCore", **why)
    data = import_optional("vtkmodules.vtkCommonDataModel", **why)
    return dict(
        numpy_to_vtk=util.numpy_to_vtk,
        numpy_to_vtkIdTypeArray=util.numpy_to_vtkIdTypeArray,
        reference=core.reference,
        vtkPoints=core.vtkPoints,
        vtkCellArray=data.vtkCellArray,
        vtkGenericCell=data.vtkGenericCell,
        vtkPolyData=data.vtkPolyData,
        vtkStaticCellLocator=data.vtkStaticCellLocator,
    )


def ray_engine(engine: str = "auto") -> str:
    """Resolve a ray-casting engine choice to the engine that will run.

    Parameters
    ----------
    engine : {"auto", "vtk", "numpy"}
        ``"auto"`` takes VTK when it imports, else numpy.

    Returns
    -------
    str
        ``"vtk"`` or ``"numpy"``.

    Raises
    ------
    MissingDependencyError
        ``"vtk"`` asked for and VTK not installed (the message says how to install it).
    """
    v.choice(engine, "ray-casting engine", ENGINES)
    if engine != "auto":
        if engine == "vtk":
            _vtk()  # fails with a message saying how to install it
        return engine
    try:
        _vtk()
    except MissingDependencyError:
        return "numpy"
    return "vtk"


def check_mesh(mesh: TriangleMesh) -> TriangleMesh:
    """Check that ``mesh`` is a mesh with triangles to cast rays at.

    Parameters
    ----------
    mesh : TriangleMesh
        The mesh to check.

    Returns
    -------
    TriangleMesh
        ``mesh`` itself.

    Raises
    ------
    InputError
        Not a :class:`TriangleMesh`, or one without triangles.
    """
    if not isinstance(mesh, TriangleMesh):
        raise InputError(f"mesh must be a sldv_core.TriangleMesh; got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise InputError("mesh has no triangles")
    return mesh


def _build_locator(mesh: TriangleMesh, vtk: dict):
    pts = vtk["vtkPoints"]()
    pts.SetData(vtk["numpy_to_vtk"](np.ascontiguousarray(mesh.vertices, dtype=float), deep=True))
    offsets = np.arange(0, 3 * mesh.n_faces + 1, 3, dtype=np.int64)
    cells = vtk["vtkCellArray"]()
    cells.SetData(
        vtk["numpy_to_vtkIdTypeArray"](offsets, deep=True),
        vtk["numpy_to_vtkIdTypeArray"](np.ascontiguousarray(mesh.faces.ravel(), dtype=np.int64), deep=True),
    )
    poly = vtk["vtkPolyData"]()
    poly.SetPoints(pts)
    poly.SetPolys(cells)
    loc = vtk["vtkStaticCellLocator"]()
    loc.SetDataSet(poly)
    loc.BuildLocator()
    # The locator keeps a pointer to the data set only: return both to keep it alive.
    return loc, poly


# Locators of the last few meshes, keyed by the mesh object (id + a weak reference, since a
# TriangleMesh holds arrays and is not hashable): aim() and the planner, which casts rays at one mesh
# many times over, then build one per mesh, not one per call.
_LOCATORS: dict = {}
_LOCATOR_CACHE_SIZE = 4


def mesh_locator(mesh: TriangleMesh, vtk: dict | None = None) -> tuple[Any, Any]:
    """Build (or take from a small cache) VTK's static cell locator of ``mesh``.

    The locator is built once per mesh object, which cannot change: a :class:`TriangleMesh`
    is frozen and its arrays are read-only.

    Parameters
    ----------
    mesh : TriangleMesh
        The mesh to locate cells in.
    vtk : dict, optional
        The VTK classes and functions used, by name (this module's own import of them when None).

    Returns
    -------
    locator : vtkStaticCellLocator
        The built locator.
    polydata : vtkPolyData
        The mesh as VTK poly data; the locator keeps only a pointer to it, so keep it alive too.
    """
    vtk = _vtk() if vtk is None else vtk
    key = id(mesh)
    hit = _LOCATORS.get(key)
    if hit is not None and hit[0]() is mesh:
        _LOCATORS[key] = _LOCATORS.pop(key)  # most recently used last
        return hit[1], hit[2]
    loc, poly = _build_locator(mesh, vtk)
    _LOCATORS.pop(key, None)
    while len(_LOCATORS) >= _LOCATOR_CACHE_SIZE:
        _LOCATORS.pop(next(iter(_LOCATORS)))
    _LOCATORS[key] = (weakref.ref(mesh), loc, poly)
    return loc, poly


def default_tolerance_mm(mesh: TriangleMesh) -> float:
    """Give the margin by which a point's own surface must not hide it.

    Parameters
    ----------
    mesh : TriangleMesh
        The structure's mesh.

    Returns
    -------
    float
        1e-4 of the diagonal of the mesh's bounding box, mm (at least 1e-9).
    """
    b = mesh.bounds()
    return max(1e-4 * float(np.linalg.norm(b[1] - b[0])), 1e-9)


def visible_from(
    mesh: TriangleMesh,
    origins: ArrayLike,
    points: ArrayLike,
    *,
    tolerance_mm: float | None = None,
    engine: str = "auto",
) -> np.ndarray:
    """Test whether each point can be seen from its beam origin (not hidden by the mesh).

    A point is hidden when the segment from the origin to the point crosses
    the mesh more than ``tolerance_mm`` before reaching the point. Ray
    casting uses VTK's ``vtkStaticCellLocator``, or numpy where VTK is absent.

    Parameters
    ----------
    mesh : TriangleMesh
        Structure geometry, mm.
    origins : array_like, shape (n, 3) or (3,)
        Beam origins (e.g. the mirror point of each beam), structure frame, mm.
    points : array_like, shape (n, 3)
        Points to test, structure frame, mm.
    tolerance_mm : float, optional
        Length cut from the end of each segment so that the surface the point
        lies on does not count; default :func:`default_tolerance_mm`.
    engine : {"auto", "vtk", "numpy"}
        See :func:`ray_engine`.

    Returns
    -------
    ndarray of bool, shape (n,)
        True where nothing of the mesh lies between the origin and the point.

    Examples
    --------
    >>> from sldv_core.geometry import TriangleMesh
    >>> plate = TriangleMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> visible_from(plate, [0, 0, 10.0], [[0.5, 0.5, 0.0], [0.2, 0.1, -1.0], [3.0, 0.0, -1.0]]).tolist()
    [True, False, True]
    """
    check_mesh(mesh)
    p = v.as_points(points, "points")
    o = v.as_array(origins, "origins")
    if o.shape == (3,):
        o = np.broadcast_to(o, p.shape)
    elif o.shape != p.shape:
        raise ShapeMismatchError(f"origins must have shape (3,) or {p.shape} like points; got {o.shape}")
    tol = default_tolerance_mm(mesh) if tolerance_mm is None else v.non_negative(tolerance_mm, "tolerance_mm")
    seg = p - o
    length = np.linalg.norm(seg, axis=1)
    # Stop the segment tol before the point; a point closer than tol is trivially visible.
    scale = np.where(length > tol, (length - tol) / np.where(length > 0, length, 1.0), 0.0)
    ends = o + seg * scale[:, None]
    if ray_engine(engine) == "numpy":
        return ~_raycast.segments_blocked(o, ends, mesh)
    vtk = _vtk()
    loc, _poly = mesh_locator(mesh, vtk)
    ref = vtk["reference"]
    t, sub, cid = ref(0.0), ref(0), ref(0)
    x, pc = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    cell = vtk["vtkGenericCell"]()
    visible = np.ones(len(p), dtype=bool)
    live = np.flatnonzero(scale > 0)
    # The loop is the locator's calls and nothing else (lists zipped, no per-ray numpy indexing):
    # its cost per ray is then the bare locator's.
    hit = loc.IntersectWithLine
    blocked = [hit(a, b, _VTK_TOL, t, x, pc, sub, cid, cell) for a, b in zip(o[live].tolist(), ends[live].tolist())]
    visible[live] = ~np.array(blocked, dtype=bool).reshape(-1)
    return visible


def closest_face(mesh: TriangleMesh, points: ArrayLike, *, engine: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Find the mesh triangle nearest to each point, and the distance to it.

    Parameters
    ----------
    mesh : TriangleMesh
        The structure's mesh, mm.
    points : array_like, shape (n, 3)
        Points in the mesh's frame, mm.
    engine : {"auto", "vtk", "numpy"}
        Ray-casting engine (see :func:`ray_engine`).

    Returns
    -------
    face : ndarray of int64, shape (n,)
        Index of the nearest triangle to each point.
    distance : ndarray, shape (n,)
        Distance from each point to that triangle, mm.

    Examples
    --------
    >>> from sldv_core.geometry import TriangleMesh
    >>> plate = TriangleMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> face, dist = closest_face(plate, [[0.5, -0.2, 0.25]])
    >>> int(face[0]), float(dist[0])
    (0, 0.25)
    """
    check_mesh(mesh)
    p = v.as_points(points, "points")
    if ray_engine(engine) == "numpy":
        return _raycast.closest_faces(mesh, p)
    vtk = _vtk()
    loc, _poly = mesh_locator(mesh, vtk)
    ref = vtk["reference"]
    cid, sub, d2 = ref(0), ref(0), ref(0.0)
    closest = [0.0, 0.0, 0.0]
    cell = vtk["vtkGenericCell"]()
    find = loc.FindClosestPoint
    faces, dist = [], []
    for q in p.tolist():
        find(q, closest, cell, cid, sub, d2)
        faces.append(int(cid))
        dist.append(float(d2) ** 0.5)
    return np.array(faces, dtype=np.int64), np.array(dist, dtype=float)
