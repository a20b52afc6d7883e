"""Each placement's readings as point arrays, and back: what the ParaView fusion filter fuses.

The campaign reader puts on the measurement points, for each registered
placement ``<id>``, ``los_real_<id>`` and ``los_imag_<id>`` (the LDV reading of
one frequency line, mm/s, NaN where that placement did not measure the point)
and ``los_dir_<id>`` (the unit vector from the point toward the head, structure
frame), with the field arrays ``placement_id`` and ``ldv_sign``. A fusion filter
reads them back into the ``e`` and ``v_los`` of :func:`sldv_core.fuse`. Also
here: :func:`empty_like`, the empty piece an MPI rank without data outputs.
"""

from __future__ import annotations

import numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSet, vtkMultiBlockDataSet, vtkPolyData

import sldv_core
from sldv_core import Campaign, InputError

from .algorithm import point_array
from .results import fusion_point_arrays

__all__ = ["placement_readings", "readings_from_points", "empty_fusion_arrays", "empty_like"]


def placement_readings(campaign: Campaign, line: int = 0) -> tuple[dict, list, list]:
    """Per-placement point arrays of one frequency line.

    Returns
    -------
    arrays : dict of str to ndarray
        ``los_real_<id>``, ``los_imag_<id>`` (n,) and ``los_dir_<id>`` (n, 3) of each
        placement with a pose.
    placement_ids : list of str
    ldv_signs : list of int

    Examples
    --------
    >>> arrays, ids, signs = placement_readings(Campaign(point_ids=["a"], points=[[0, 0, 0]]))
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: no measurements to stack
    """
    placements = [p for p in campaign.placements.values() if p.pose is not None]
    values, inputs, _ = campaign.stack(placement_ids=[p.placement_id for p in placements])
    arrays = {}
    for j, pl in enumerate(placements):
        have = np.isfinite(inputs[:, j]).all(axis=1) & np.isfinite(values[:, j, line])
        e = np.tile([0.0, 0.0, 1.0], (len(values), 1))  # placeholder where not measured (fusion skips it)
        if have.any():
            e[have] = sldv_core.line_of_sight(pl.scanner, pl.pose, inputs[have, j])
        v = np.where(have, values[:, j, line], np.nan)
        arrays[f"los_real_{pl.placement_id}"] = v.real
        arrays[f"los_imag_{pl.placement_id}"] = v.imag
        arrays[f"los_dir_{pl.placement_id}"] = e
    return arrays, [p.placement_id for p in placements], [p.ldv_sign for p in placements]


def readings_from_points(points: vtkDataSet) -> tuple[np.ndarray, np.ndarray, list]:
    """The ``e`` (n, h, 3), ``v_los`` (n, h) complex and signs (h,) that :func:`placement_readings` stored.

    Raises
    ------
    InputError
        The data set lacks the field array ``placement_id`` or a placement's arrays.
    """
    ids = points.GetFieldData().GetAbstractArray("placement_id")
    if ids is None:
        raise InputError("the input has no field array 'placement_id': give it the Points output of SLDVCampaignReader")
    pids = [ids.GetValue(i) for i in range(ids.GetNumberOfValues())]
    sign_arr = points.GetFieldData().GetArray("ldv_sign")
    signs = [1] * len(pids) if sign_arr is None else nps.vtk_to_numpy(sign_arr).astype(int).tolist()
    e, v = [], []
    for pid in pids:
        re_, im_, d = (point_array(points, f"los_{k}_{pid}") for k in ("real", "imag", "dir"))
        if re_ is None or im_ is None or d is None:
            raise InputError(f"the input lacks los_real_{pid}, los_imag_{pid} or los_dir_{pid}")
        e.append(d)
        v.append(re_ + 1j * im_)
    return np.stack(e, axis=1), np.stack(v, axis=1), signs


def empty_fusion_arrays() -> dict:
    """The arrays of :func:`~sldv_vtk.fusion_point_arrays` (and ``ods_displacement``) with no rows.

    Examples
    --------
    >>> a = empty_fusion_arrays()
    >>> a["velocity_real"].shape, a["ods_displacement"].shape
    ((0, 3), (0, 3))
    """
    one = sldv_core.fuse(np.eye(3)[None], np.zeros((1, 3)) + 0j)
    arrays = {k: v[:0] for k, v in fusion_point_arrays(one).items()}
    arrays["ods_displacement"] = np.zeros((0, 3))
    return arrays


def empty_like(data: vtkDataObject) -> vtkDataObject:
    """``data`` with no points or cells but all its point, cell and field arrays (zero tuples each).

    Under MPI the ranks that hold no data must still offer the same arrays:
    ParaView's filters reduce over array ranges on every rank, and would wait
    forever for a rank that lacks the array.

    Examples
    --------
    >>> from sldv_vtk import points_polydata
    >>> e = empty_like(points_polydata([[0, 0, 0]], {"v": [[1.0, 2, 3]]}))
    >>> e.GetNumberOfPoints(), e.GetPointData().GetArray("v").GetNumberOfComponents()
    (0, 3)
    """
    if isinstance(data, vtkMultiBlockDataSet):
        out = vtkMultiBlockDataSet()
        out.SetNumberOfBlocks(data.GetNumberOfBlocks())
        for k in range(data.GetNumberOfBlocks()):
            block = data.GetBlock(k)
            if block is not None:
                out.SetBlock(k, empty_like(block))
            if data.HasMetaData(k):
                out.GetMetaData(k).Copy(data.GetMetaData(k))
        return out
    out = data.NewInstance()
    pairs = [(data.GetFieldData(), out.GetFieldData())]
    if isinstance(data, vtkDataSet):
        pairs += [(data.GetPointData(), out.GetPointData()), (data.GetCellData(), out.GetCellData())]
    for src, dst in pairs:
        for k in range(src.GetNumberOfArrays()):
            arr = src.GetAbstractArray(k)
            empty = arr.NewInstance()
            empty.SetName(arr.GetName())
            empty.SetNumberOfComponents(arr.GetNumberOfComponents())
            empty.SetNumberOfTuples(0)
            dst.AddArray(empty)
    if isinstance(out, vtkPolyData):
        out.SetPoints(vtkPoints())
    return out
