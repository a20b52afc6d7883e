"""A whole campaign as one ``vtkMultiBlockDataSet``; its fused ODS.

Blocks, by name: ``structure`` (the mesh, or an empty poly data), ``points``
(measurement points with the fusion arrays when a fusion is given),
``heads`` (one block per registered placement, named by its id) and
``lines_of_sight`` (one block per placement: head to each point it measured).
"""

from __future__ import annotations

import numpy as np
from vtkmodules.vtkCommonCore import vtkStringArray
from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet, vtkMultiBlockDataSet, vtkPolyData

import sldv_core
from sldv_core import Campaign, FusionResult, InputError

from .geometry import head_polydata, lines_of_sight_polydata, mesh_to_polydata, points_polydata
from .results import fusion_point_arrays, ods_displacement

__all__ = ["campaign_multiblock", "campaign_fusion", "head_size_mm", "BLOCK_NAMES"]

#: Top-level block names of :func:`campaign_multiblock`, in order.
BLOCK_NAMES = ("structure", "points", "heads", "lines_of_sight")


def head_size_mm(campaign: Campaign) -> float:
    """A head glyph size that reads well: 8 % of the structure's (or the points') diagonal, at least 10 mm."""
    if campaign.mesh is not None:
        box = campaign.mesh.bounds()
    elif len(campaign.points):
        box = np.stack([campaign.points.min(axis=0), campaign.points.max(axis=0)])
    else:
        return 50.0
    return max(10.0, 0.08 * float(np.linalg.norm(box[1] - box[0])))


def campaign_fusion(campaign: Campaign, *, max_condition: float = 100.0) -> FusionResult:
    """The campaign's fused ODS: ``sldv_core.fuse_campaign`` when the core has it, else the same steps here.

    The local path (until the core's lands): stack the spectra, lines of
    sight from each placement's pose and the recorded inputs, pose
    covariances as direction uncertainty, each placement's LDV sign.
    Raises ``InputError`` when there is nothing to fuse.
    """
    if not isinstance(campaign, Campaign):
        raise InputError(f"expected a sldv_core.Campaign; got {type(campaign).__name__}")
    core = getattr(sldv_core, "fuse_campaign", None)
    if core is not None:
        return core(campaign, max_condition=max_condition)
    placements = [p for p in campaign.placements.values() if p.pose is not None]
    if len(placements) < 3:
        raise InputError(f"the campaign has {len(placements)} registered placements: fusion needs 3")
    try:
        values, inputs, _ = campaign.stack(placement_ids=[p.placement_id for p in placements])
    except InputError as exc:
        raise InputError(f"the campaign has no fused results to show: {exc}") from None
    n, h = values.shape[:2]
    e = np.zeros((n, h, 3))
    e[:, :, 2] = 1.0  # placeholder direction where a placement did not measure (fusion ignores it)
    e_cov = np.zeros((n, h, 3, 3))
    for j, pl in enumerate(placements):
        have = np.isfinite(inputs[:, j]).all(axis=1)
        if have.any():
            e[have, j] = sldv_core.line_of_sight(pl.scanner, pl.pose, inputs[have, j])
        values[~have, j] = np.nan  # a value without inputs has no known direction
        if pl.pose.covariance is not None:
            e_cov[:, j] = sldv_core.pose_direction_covariance(pl.pose.covariance, e[:, j])
    has_cov = any(pl.pose.covariance is not None for pl in placements)
    return sldv_core.fuse(e, values, e_cov=e_cov if has_cov else None, max_condition=max_condition,
                          sign=[pl.ldv_sign for pl in placements])


def _named(mb: vtkMultiBlockDataSet, index: int, name: str, block) -> None:
    mb.SetBlock(index, block)
    mb.GetMetaData(index).Set(vtkCompositeDataSet.NAME(), name)


def _string_array(name: str, values) -> vtkStringArray:
    arr = vtkStringArray()
    arr.SetName(name)
    for s in values:
        arr.InsertNextValue(str(s))
    return arr


def campaign_multiblock(campaign: Campaign, *, fusion: FusionResult | None = None, line: int = 0,
                        phase_deg: float = 0.0) -> vtkMultiBlockDataSet:
    """The campaign as a multiblock data set (blocks :data:`BLOCK_NAMES`).

    Parameters
    ----------
    campaign : sldv_core.Campaign
    fusion : sldv_core.FusionResult, optional
        Adds :func:`~sldv_vtk.fusion_point_arrays` of ``line`` to the points
        and ``ods_displacement`` (at ``phase_deg``) for Warp By Vector.
    line : int
    phase_deg : float

    Returns
    -------
    vtkMultiBlockDataSet
        The ``points`` block has the string array ``point_id`` and, when the
        campaign has them, ``normals``; the field data of the whole set
        holds ``name`` and, with a fusion, ``line``.

    Examples
    --------
    >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [10, 0, 0]])
    >>> mb = campaign_multiblock(c)
    >>> mb.GetNumberOfBlocks(), mb.GetBlock(1).GetNumberOfPoints()
    (4, 2)
    """
    if not isinstance(campaign, Campaign):
        raise InputError(f"expected a sldv_core.Campaign; got {type(campaign).__name__}")
    mb = vtkMultiBlockDataSet()
    structure = mesh_to_polydata(campaign.mesh) if campaign.mesh is not None else vtkPolyData()
    _named(mb, 0, BLOCK_NAMES[0], structure)

    arrays: dict = {}
    if campaign.normals is not None:
        arrays["normals"] = np.asarray(campaign.normals, dtype=float)
    if fusion is not None:
        if not isinstance(fusion, FusionResult):
            raise InputError(f"fusion must be a sldv_core.FusionResult; got {type(fusion).__name__}")
        if len(fusion.velocity) != len(campaign.points):
            raise InputError(f"the fusion result has {len(fusion.velocity)} points; the campaign has "
                             f"{len(campaign.points)}")
        arrays.update(fusion_point_arrays(fusion, line=line, normals=campaign.normals))
        arrays["ods_displacement"] = ods_displacement(fusion, line=line, phase_deg=phase_deg)
    if len(campaign.points):
        points = points_polydata(campaign.points, arrays)
        points.GetPointData().AddArray(_string_array("point_id", campaign.point_ids))
    else:
        points = vtkPolyData()
    _named(mb, 1, BLOCK_NAMES[1], points)

    heads, lines = vtkMultiBlockDataSet(), vtkMultiBlockDataSet()
    size = head_size_mm(campaign)
    index = {p: i for i, p in enumerate(campaign.point_ids)}
    k = 0
    for pid, pl in campaign.placements.items():
        if pl.pose is None:
            continue
        _named(heads, k, pid, head_polydata(pl.pose, size_mm=size))
        measured = sorted(index[p] for p in campaign.measured_points(pid) if p in index)
        los = (lines_of_sight_polydata(pl.pose.translation, campaign.points[measured]) if measured
               else vtkPolyData())
        _named(lines, k, pid, los)
        k += 1
    _named(mb, 2, BLOCK_NAMES[2], heads)
    _named(mb, 3, BLOCK_NAMES[3], lines)
    mb.GetFieldData().AddArray(_string_array("name", [campaign.name]))
    return mb
