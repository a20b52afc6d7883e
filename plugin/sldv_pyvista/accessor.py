"""The ``mesh.sldv`` accessor on PyVista ``PolyData`` and ``UnstructuredGrid``.

Registered through pyvista's ``pyvista.accessors`` entry point (group name
``sldv``, value this module's path): pyvista imports this module the first
time a data set's ``.sldv`` is looked up. Importing it directly registers it too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv
from scipy.spatial import cKDTree

from sldv_core import Campaign, FusionResult, InputError, TriangleMesh
from sldv_vtk import campaign_fusion, fusion_point_arrays, polydata_to_mesh, velocity_line

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["SLDVAccessor", "measurement_cloud", "interpolate_to"]

#: Point arrays that :meth:`SLDVAccessor.attach` writes on the mesh (interpolated velocity, mm/s).
MESH_ARRAYS = ("ods_real", "ods_imag", "magnitude")


def measurement_cloud(points, fusion: FusionResult, *, line: int = 0, normals=None, point_ids=None) -> pv.PolyData:
    """The measurement points as ``PolyData`` with :func:`sldv_vtk.fusion_point_arrays`.

    Examples
    --------
    >>> from sldv_core import fuse
    >>> res = fuse(np.eye(3)[None], [[1.0, 2.0, 2.0]])
    >>> cloud = measurement_cloud([[0, 0, 0]], res)
    >>> float(cloud["magnitude"][0])
    3.0
    """
    pts = np.asarray(points, dtype=float)
    if len(pts) != len(fusion.velocity):
        raise InputError(f"{len(pts)} points for a fusion result of {len(fusion.velocity)} points")
    cloud = pv.PolyData(pts)
    for name, values in fusion_point_arrays(fusion, line=line, normals=normals).items():
        cloud.point_data[name] = values
    if point_ids is not None:
        cloud.point_data["point_id"] = np.array([str(p) for p in point_ids])
    return cloud


def interpolate_to(targets, points, values, *, k: int = 4) -> np.ndarray:
    """Inverse-distance interpolation of ``values`` (at ``points``) onto ``targets``; exact at coincident points.

    Rows of ``values`` that are not finite are left out (points not fused).

    Examples
    --------
    >>> interpolate_to([[0, 0, 0], [1, 0, 0], [0.5, 0, 0]], [[0, 0, 0], [1, 0, 0]], [[0.0], [2.0]]).ravel().tolist()
    [0.0, 2.0, 1.0]
    """
    vals = np.asarray(values)
    ok = np.isfinite(vals.reshape(len(vals), -1)).all(axis=1)
    if not ok.any():
        raise InputError("no finite values to interpolate (no point was fused)")
    src = np.asarray(points, dtype=float)[ok]
    vals = vals[ok]
    kk = int(min(k, len(src)))
    dist, idx = cKDTree(src).query(np.asarray(targets, dtype=float), k=kk)
    if kk == 1:
        dist, idx = dist[:, None], idx[:, None]
    exact = dist[:, 0] < 1e-9
    w = 1.0 / np.where(dist > 1e-9, dist, 1.0) ** 2
    w[exact] = 0.0
    w[exact, 0] = 1.0
    w /= w.sum(axis=1, keepdims=True)
    shape = (len(w),) + vals.shape[1:]
    return np.einsum("tk,tk...->t...", w, vals[idx]).reshape(shape)


@pv.register_dataset_accessor("sldv", pv.PolyData)
@pv.register_dataset_accessor("sldv", pv.UnstructuredGrid)
class SLDVAccessor:
    """The ``mesh.sldv`` of a PyVista mesh: ``mesh.sldv.to_core()``, ``.attach(...)``, ``.warp_ods(...)``.

    Parameters
    ----------
    dataset : pyvista.PolyData or pyvista.UnstructuredGrid
        The mesh whose ``.sldv`` this is (pyvista makes it on first use).

    Examples
    --------
    >>> grid = pv.Plane(i_resolution=2, j_resolution=2)
    >>> grid.sldv.to_core().n_faces
    8
    """

    def __init__(self, dataset: pv.DataSet) -> None:
        self._ds = dataset

    def to_core(self) -> TriangleMesh:
        """The surface as a :class:`sldv_core.TriangleMesh` (triangulated, surface extracted, mm).

        Returns
        -------
        TriangleMesh
            The outer surface's triangles (volume cells become their outer faces).

        Raises
        ------
        InputError
            A data set with no faces (a point cloud or wireframe).
        """
        return polydata_to_mesh(self._ds)

    def attach(
        self,
        source: FusionResult | Campaign,
        *,
        points: ArrayLike | None = None,
        normals: ArrayLike | None = None,
        line: int = 0,
        point_ids: Sequence[str] | None = None,
    ) -> pv.PolyData:
        """Attach a fused ODS: point arrays on the measurement points, and the velocity on this mesh.

        Parameters
        ----------
        source : sldv_core.FusionResult or sldv_core.Campaign
            A campaign is fused first (:func:`sldv_vtk.campaign_fusion`) and
            gives its own points, normals and ids.
        points : array_like, shape (n, 3)
            Measurement points, needed with a ``FusionResult``.
        normals : array_like, shape (n, 3), optional
            Surface normals at the points, for the in- and out-of-plane arrays.
        line : int
            Frequency line.
        point_ids : list of str, optional
            The points' ids, as the point array ``point_id``.

        Returns
        -------
        pyvista.PolyData
            The measurement points with the arrays of
            :data:`sldv_vtk.ARRAY_NAMES`. This mesh gets the point arrays
            ``ods_real``, ``ods_imag`` (n_vertices, 3) and ``magnitude``,
            interpolated from the fused points (exact where a vertex is a
            measurement point), for :meth:`warp_ods`.
        """
        if isinstance(source, Campaign):
            fusion = campaign_fusion(source)
            points = source.points if points is None else points
            normals = source.normals if normals is None else normals
            point_ids = source.point_ids if point_ids is None else point_ids
        elif isinstance(source, FusionResult):
            fusion = source
            if points is None:
                raise InputError("attach(fusion) needs the measurement points: attach(fusion, points=...)")
        else:
            raise InputError(f"attach takes a FusionResult or a Campaign; got {type(source).__name__}")
        cloud = measurement_cloud(points, fusion, line=line, normals=normals, point_ids=point_ids)
        vel = velocity_line(fusion, line)
        both = np.hstack([vel.real, vel.imag if np.iscomplexobj(vel) else np.zeros_like(vel.real)])
        at_mesh = interpolate_to(self._ds.points, cloud.points, both)
        self._ds.point_data["ods_real"] = at_mesh[:, :3]
        self._ds.point_data["ods_imag"] = at_mesh[:, 3:]
        self._ds.point_data["magnitude"] = np.sqrt((at_mesh**2).sum(axis=1))
        return cloud

    def warp_ods(self, phase_deg: float = 0.0, scale: float | None = None) -> pv.DataSet:
        """A copy of the mesh moved by ``scale * Re((ods_real + i ods_imag) exp(i phase))``.

        Parameters
        ----------
        phase_deg : float, default 0.0
            The phase, degrees.
        scale : float, optional
            Millimetres of displacement per mm/s; default: the largest velocity
            amplitude moves 10 % of the mesh diagonal.

        Returns
        -------
        pyvista.DataSet
            The moved copy, with the point array ``displacement`` (mm) and the scale in
            its field data ``ods_scale``.

        Raises
        ------
        InputError
            No ODS attached (:meth:`attach`), or a scale that is not a positive number.

        Examples
        --------
        >>> from sldv_core import fuse
        >>> plane = pv.Plane(i_resolution=1, j_resolution=1)
        >>> res = fuse(np.eye(3)[None].repeat(4, axis=0), np.tile([0, 0, 1j], (4, 1)))
        >>> _ = plane.sldv.attach(res, points=plane.points)
        >>> plane.sldv.warp_ods(90, scale=2.0).points[:, 2].round(6).tolist()
        [-2.0, -2.0, -2.0, -2.0]
        """
        if "ods_real" not in self._ds.point_data:
            raise InputError("no ODS on this mesh: call mesh.sldv.attach(fusion_or_campaign) first")
        ph = np.radians(float(phase_deg))
        disp = self._ds.point_data["ods_real"] * np.cos(ph) - self._ds.point_data["ods_imag"] * np.sin(ph)
        if scale is None:
            top = float(np.max(self._ds.point_data["magnitude"])) if self._ds.n_points else 0.0
            diag = float(self._ds.length)
            scale = 0.1 * diag / top if top > 0 else 1.0
        elif not (np.isfinite(scale) and scale > 0):
            raise InputError(f"scale must be a positive number (mm per mm/s); got {scale!r}")
        out = self._ds.copy()
        out.point_data["displacement"] = disp * scale
        out.points = self._ds.points + disp * scale
        out.field_data["ods_scale"] = np.array([float(scale)])
        return out
