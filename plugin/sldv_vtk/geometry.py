"""Core geometry as VTK data: meshes, point clouds, lines of sight, head glyphs.

Imports only ``vtkmodules``, numpy and public ``sldv_core`` names, so that it
runs inside ParaView's Python (its own VTK, no PyVista) as well as in a
PyVista session. All lengths are mm in the structure frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkCommonCore import vtkPoints, vtkStringArray
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkDataSet, vtkPolyData
from vtkmodules.vtkFiltersCore import vtkTriangleFilter
from vtkmodules.vtkFiltersGeometry import vtkGeometryFilter

from sldv_core import InputError, ShapeMismatchError, TriangleMesh
from sldv_core.pose import pose_parts
from sldv_core.validation import as_points

__all__ = [
    "string_array",
    "mesh_to_polydata",
    "polydata_to_mesh",
    "points_polydata",
    "lines_of_sight_polydata",
    "head_polydata",
    "position_ellipsoid_polydata",
    "HEAD_PART_BODY",
    "HEAD_PART_X",
    "HEAD_PART_Y",
    "HEAD_PART_Z",
    "LOS_VISIBLE",
    "LOS_HIDDEN",
    "LOS_GRAZING",
]

#: Values of the ``part`` cell array of :func:`head_polydata`.
HEAD_PART_BODY, HEAD_PART_X, HEAD_PART_Y, HEAD_PART_Z = 0, 1, 2, 3
#: Values of the ``state`` cell array of :func:`lines_of_sight_polydata`.
LOS_VISIBLE, LOS_HIDDEN, LOS_GRAZING = 0, 1, 2
#: Incidence (degrees from the surface normal) above which a line of sight counts as grazing.
GRAZING_DEG = 75.0


def _vtk_points(pts: np.ndarray) -> vtkPoints:
    out = vtkPoints()
    out.SetDataTypeToDouble()
    out.SetData(nps.numpy_to_vtk(np.ascontiguousarray(pts, dtype=float), deep=True))
    return out


def _cells(conn: np.ndarray, size: int) -> vtkCellArray:
    """A cell array of ``len(conn) // size`` cells of ``size`` points each (offsets + connectivity form)."""
    conn = np.ascontiguousarray(conn, dtype=np.int64).ravel()
    offsets = np.arange(0, conn.size + 1, size, dtype=np.int64)
    cells = vtkCellArray()
    cells.SetData(nps.numpy_to_vtkIdTypeArray(offsets, deep=True), nps.numpy_to_vtkIdTypeArray(conn, deep=True))
    return cells


def _add_array(attributes, name: str, values) -> None:
    arr = np.asarray(values)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    if np.iscomplexobj(arr):
        raise InputError(f"array {name!r} is complex: split it into real and imaginary parts")
    vtk_arr = nps.numpy_to_vtk(np.ascontiguousarray(arr), deep=True)
    vtk_arr.SetName(name)
    attributes.AddArray(vtk_arr)


def mesh_to_polydata(mesh: TriangleMesh) -> vtkPolyData:
    """A :class:`sldv_core.TriangleMesh` as triangle ``vtkPolyData`` (same vertices and order, mm).

    Examples
    --------
    >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> pd = mesh_to_polydata(m)
    >>> pd.GetNumberOfPoints(), pd.GetNumberOfPolys()
    (3, 1)
    """
    if not isinstance(mesh, TriangleMesh):
        raise InputError(f"mesh must be a sldv_core.TriangleMesh; got {type(mesh).__name__}")
    out = vtkPolyData()
    out.SetPoints(_vtk_points(mesh.vertices))
    out.SetPolys(_cells(mesh.faces, 3))
    return out


def polydata_to_mesh(ds: vtkDataSet) -> TriangleMesh:
    """Any VTK data set's outer surface as a :class:`sldv_core.TriangleMesh` (triangulated; mm assumed).

    Volume cells are reduced to their outer faces, polygons and strips are
    triangulated, lines and vertices are dropped. Raises ``InputError`` when
    nothing with an area is left (a point cloud, a wireframe, an empty set).

    Examples
    --------
    >>> m = TriangleMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> back = polydata_to_mesh(mesh_to_polydata(m))
    >>> back.n_faces, float(back.face_areas().sum())
    (2, 1.0)
    """
    if not isinstance(ds, vtkDataSet):
        raise InputError(f"expected a VTK data set; got {type(ds).__name__}")
    if isinstance(ds, vtkPolyData):
        surface = ds
    else:
        geo = vtkGeometryFilter()
        geo.SetInputData(ds)
        geo.Update()
        surface = geo.GetOutput()
    tri = vtkTriangleFilter()
    tri.SetInputData(surface)
    tri.PassVertsOff()
    tri.PassLinesOff()
    tri.Update()
    out = tri.GetOutput()
    if out.GetNumberOfPolys() == 0 or out.GetNumberOfPoints() == 0:
        raise InputError(
            f"the data set has no faces ({ds.GetNumberOfPoints()} points, "
            f"{ds.GetNumberOfCells()} cells, none with an area): a structure needs a surface"
        )
    pts = nps.vtk_to_numpy(out.GetPoints().GetData()).astype(float)
    conn = nps.vtk_to_numpy(out.GetPolys().GetConnectivityArray()).astype(np.int64).reshape(-1, 3)
    return TriangleMesh(pts, conn)


def points_polydata(points: ArrayLike, arrays: dict | None = None) -> vtkPolyData:
    """Points as ``vtkPolyData`` with one vertex cell each and point-data arrays.

    Parameters
    ----------
    points : array_like, shape (n, 3)
    arrays : dict of str to array_like, optional
        Point arrays, each of length n ((n,) or (n, k)); booleans become 0/1.

    Examples
    --------
    >>> pd = points_polydata([[0, 0, 0], [1, 0, 0]], {"id": [7, 8]})
    >>> pd.GetNumberOfVerts(), pd.GetPointData().GetArray("id").GetValue(1)
    (2, 8)
    """
    pts = as_points(points)
    out = vtkPolyData()
    out.SetPoints(_vtk_points(pts))
    out.SetVerts(_cells(np.arange(len(pts)), 1))
    for name, values in (arrays or {}).items():
        arr = np.asarray(values)
        if arr.shape[:1] != (len(pts),):
            raise ShapeMismatchError(f"array {name!r} has {arr.shape[:1]} rows for {len(pts)} points")
        _add_array(out.GetPointData(), str(name), arr)
    return out


def lines_of_sight_polydata(
    head_position: ArrayLike, points: ArrayLike, *, visible=None, incidence_deg=None
) -> vtkPolyData:
    """One line from the head to each point, with its state as cell data.

    Parameters
    ----------
    head_position : array_like, shape (3,)
        Where the beams leave the head (mm).
    points : array_like, shape (n, 3)
    visible : array_like of bool, shape (n,), optional
        False where the structure hides the point from the head.
    incidence_deg : array_like, shape (n,), optional
        Angle between the beam and the surface normal.

    Returns
    -------
    vtkPolyData
        Points: the head (index 0) then the n points; n line cells; cell
        arrays ``state`` (:data:`LOS_VISIBLE`, :data:`LOS_HIDDEN`,
        :data:`LOS_GRAZING` above :data:`GRAZING_DEG`), ``visible`` (0/1),
        ``length_mm`` and, when given, ``incidence_deg``.

    Examples
    --------
    >>> pd = lines_of_sight_polydata([0, 0, 1000], [[0, 0, 0], [10, 0, 0]], visible=[True, False])
    >>> pd.GetNumberOfLines(), pd.GetCellData().GetArray("state").GetValue(1)
    (2, 1)
    """
    head = as_points(head_position, "head_position")
    if len(head) != 1:
        raise ShapeMismatchError(f"head_position must have shape (3,); got {head.shape}")
    pts = as_points(points)
    n = len(pts)
    vis = np.ones(n, bool) if visible is None else np.asarray(visible, dtype=bool).ravel()
    if vis.shape != (n,):
        raise ShapeMismatchError(f"visible has {vis.size} values for {n} points")
    state = np.where(vis, LOS_VISIBLE, LOS_HIDDEN).astype(np.int32)
    out = vtkPolyData()
    out.SetPoints(_vtk_points(np.vstack([head, pts])))
    conn = np.column_stack([np.zeros(n, np.int64), np.arange(1, n + 1)])
    out.SetLines(_cells(conn, 2))
    if incidence_deg is not None:
        inc = np.asarray(incidence_deg, dtype=float).ravel()
        if inc.shape != (n,):
            raise ShapeMismatchError(f"incidence_deg has {inc.size} values for {n} points")
        state[vis & (inc > GRAZING_DEG)] = LOS_GRAZING
        _add_array(out.GetCellData(), "incidence_deg", inc)
    _add_array(out.GetCellData(), "state", state)
    _add_array(out.GetCellData(), "visible", vis)
    _add_array(out.GetCellData(), "length_mm", np.linalg.norm(pts - head, axis=1))
    return out


def string_array(name: str, values) -> vtkStringArray:
    """A named VTK string array of ``values`` (each converted with ``str``), for point or field data.

    Examples
    --------
    >>> arr = string_array("point_id", [1, "a"])
    >>> arr.GetName(), arr.GetNumberOfValues(), arr.GetValue(0)
    ('point_id', 2, '1')
    """
    arr = vtkStringArray()
    arr.SetName(name)
    for s in values:
        arr.InsertNextValue(str(s))
    return arr


def _matrix_and_translation(pose):
    rot, T = pose_parts(pose)  # the core's one check of anything posed
    return np.asarray(rot.as_matrix(), dtype=float), T


def head_polydata(pose, *, size_mm: float) -> vtkPolyData:
    """A head glyph: a box at the head origin and its frame axes, placed by the pose.

    Parameters
    ----------
    pose : sldv_core.Pose or sldv_core.PoseResult
        Head to structure.
    size_mm : float
        Length of each frame axis; the box edge is 0.4 of it.

    Returns
    -------
    vtkPolyData
        The box's 6 quads then 3 axis lines (x, y, z of the head frame);
        cell array ``part`` (:data:`HEAD_PART_BODY`, :data:`HEAD_PART_X`...);
        field data ``R`` (1 x 9, row-major), ``T`` (1 x 3, mm) and, when the
        pose has one, ``covariance`` (1 x 36).

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Pose
    >>> pd = head_polydata(Pose(Rotation.identity(), [0, 0, 1000.0]), size_mm=50)
    >>> pd.GetNumberOfPolys(), pd.GetNumberOfLines(), pd.GetBounds()[5]
    (6, 3, 1050.0)
    """
    R, T = _matrix_and_translation(pose)
    size = float(size_mm)
    if not (np.isfinite(size) and size > 0):
        raise InputError(f"size_mm must be a positive number; got {size_mm!r}")
    h = 0.2 * size
    corners = np.array([[x, y, z] for z in (-h, h) for y in (-h, h) for x in (-h, h)])
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    axes = np.array([[0, 0, 0], [size, 0, 0], [0, size, 0], [0, 0, size]], dtype=float)
    local = np.vstack([corners, axes])
    pts = T + local @ R.T
    out = vtkPolyData()
    out.SetPoints(_vtk_points(pts))
    out.SetPolys(_cells(quads, 4))
    out.SetLines(_cells(np.array([[8, 9], [8, 10], [8, 11]]), 2))
    # Cell order in vtkPolyData: verts, lines, polys, strips: lines come first.
    part = np.array([HEAD_PART_X, HEAD_PART_Y, HEAD_PART_Z] + [HEAD_PART_BODY] * 6, dtype=np.int32)
    _add_array(out.GetCellData(), "part", part)
    _add_array(out.GetFieldData(), "R", R.reshape(1, 9))
    _add_array(out.GetFieldData(), "T", T.reshape(1, 3))
    cov = getattr(pose, "covariance", None)
    if cov is not None:
        _add_array(out.GetFieldData(), "covariance", np.asarray(cov, dtype=float).reshape(1, 36))
    return out


def position_ellipsoid_polydata(
    pose, *, confidence: float = 0.95, exaggeration: float = 1.0, resolution: int = 24
) -> vtkPolyData | None:
    """The confidence ellipsoid of the head position (translation block of the pose covariance).

    The surface ``(x - T)^T C^-1 (x - T) = k^2`` with ``k^2`` the chi-square
    quantile with 3 degrees of freedom (7.81 for 95 %), its semi-axes
    multiplied by ``exaggeration`` (say so in the legend). None when the
    pose has no covariance.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Pose
    >>> cov = np.diag([0, 0, 0, 1.0, 4.0, 9.0])
    >>> pd = position_ellipsoid_polydata(Pose(Rotation.identity(), [0, 0, 0], cov))
    >>> round(pd.GetBounds()[5], 2)  # the pole: sqrt(7.815) * 3 mm
    8.39
    """
    from scipy.special import chdtri  # chi-square quantile; lighter to import than scipy.stats
    from vtkmodules.vtkFiltersSources import vtkSphereSource

    cov = getattr(pose, "covariance", None)
    if cov is None:
        return None
    _, T = pose_parts(pose)
    c = np.asarray(cov, dtype=float)[3:, 3:]
    if not (0 < confidence < 1):
        raise InputError(f"confidence must be in (0, 1); got {confidence!r}")
    k = float(np.sqrt(chdtri(3, 1.0 - confidence))) * float(exaggeration)
    w, vecs = np.linalg.eigh(0.5 * (c + c.T))
    a = vecs * (k * np.sqrt(np.clip(w, 0.0, None)))  # columns: semi-axes
    sphere = vtkSphereSource()
    sphere.SetRadius(1.0)
    sphere.SetThetaResolution(int(resolution))
    sphere.SetPhiResolution(int(resolution))
    sphere.Update()
    out = vtkPolyData()
    out.DeepCopy(sphere.GetOutput())
    unit = nps.vtk_to_numpy(out.GetPoints().GetData()).astype(float)
    out.SetPoints(_vtk_points(T + unit @ a.T))
    out.GetPointData().Initialize()
    _add_array(out.GetFieldData(), "confidence", np.array([confidence]))
    _add_array(out.GetFieldData(), "exaggeration", np.array([float(exaggeration)]))
    return out
