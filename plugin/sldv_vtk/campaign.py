"""A whole campaign as one ``vtkMultiBlockDataSet``; its fused ODS.

Blocks, by name: ``structure`` (the mesh, or an empty poly data), ``points``
(measurement points with the fusion arrays when a fusion is given),
``heads`` (one block per registered placement, named by its id) and
``lines_of_sight`` (one block per placement: head to each point it measured).
"""

from __future__ import annotations

import contextlib

import numpy as np
from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet, vtkMultiBlockDataSet, vtkPolyData

from sldv_core import Campaign, FileFormatError, FusionResult, InputError
from sldv_core.campaign import campaign_result

from .geometry import head_polydata, lines_of_sight_polydata, mesh_to_polydata, points_polydata, string_array
from .results import fusion_point_arrays, ods_displacement

__all__ = [
    "campaign_multiblock",
    "campaign_fusion",
    "opened_campaign",
    "head_size_mm",
    "heads_per_point",
    "fusion_missing",
    "BLOCK_NAMES",
]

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


def campaign_fusion(campaign: Campaign, *, max_condition: float | None = None) -> FusionResult:
    """The campaign's fused ODS as every reader shows it: :func:`sldv_core.campaign.campaign_result`.

    The stored fusion when the file holds one (with notes when it is out of date or was made
    without LDV noise); else, or with ``max_condition`` given, a fusion in memory whose first note
    says that it is not what the file holds. Raises ``InputError`` (from the core) when there is
    nothing to fuse.
    """
    if not isinstance(campaign, Campaign):
        raise InputError(f"expected a sldv_core.Campaign; got {type(campaign).__name__}")
    options = {} if max_condition is None else {"max_condition": float(max_condition)}
    return campaign_result(campaign, **options)


def heads_per_point(campaign: Campaign) -> np.ndarray:
    """How many registered placements have measured each point (int, one per point), before any fusion.

    Examples
    --------
    >>> from sldv_core import Scanner, Pose
    >>> from scipy.spatial.transform import Rotation
    >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [10, 0, 0]])
    >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"), pose=Pose(Rotation.identity(), [0, 0, -900.0]))
    >>> c.append_measurement(pid, "b", [1j], frequency_hz=[45.0], inputs=[0, 0])
    >>> heads_per_point(c).tolist()
    [0, 1]
    """
    index = {p: i for i, p in enumerate(campaign.point_ids)}
    count = np.zeros(len(index), dtype=np.int32)
    for pid, pl in campaign.placements.items():
        if pl.pose is not None:
            rows = [index[p] for p in campaign.measured_points(pid) if p in index]
            count[rows] += 1
    return count


def fusion_missing(campaign: Campaign, *, counts: np.ndarray | None = None) -> str:
    """What a campaign in progress lacks before it can be fused, in words ("" when nothing is missing).

    Fusion needs :data:`sldv_core.fusion.MIN_HEADS` registered placements that measured the
    same point. Says how many placements are registered (and which are not), and how many
    points that many heads have measured so far.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    counts : ndarray, optional
        :func:`heads_per_point` of it, when already at hand.

    Returns
    -------
    str
        One line, or ``""``.

    Examples
    --------
    >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [10, 0, 0]])
    >>> fusion_missing(c)
    'not fused yet: 0 of the 3 registered placements fusion needs; 0 of 2 points measured by 3 heads'
    """
    from sldv_core.fusion import MIN_HEADS

    counts = heads_per_point(campaign) if counts is None else np.asarray(counts)
    registered = [pid for pid, pl in campaign.placements.items() if pl.pose is not None]
    unregistered = [pid for pid, pl in campaign.placements.items() if pl.pose is None]
    n_ok = int((counts >= MIN_HEADS).sum())
    if len(registered) >= MIN_HEADS and n_ok:
        return ""
    what = []
    if len(registered) < MIN_HEADS:
        names = f" ({', '.join(registered)})" if registered else ""
        what.append(f"{len(registered)}{names} of the {MIN_HEADS} registered placements fusion needs")
        if unregistered:
            what.append(f"not registered: {', '.join(unregistered)}")
    what.append(f"{n_ok} of {len(counts)} points measured by {MIN_HEADS} heads")
    return "not fused yet: " + "; ".join(what)


@contextlib.contextmanager
def opened_campaign(path):
    """``with opened_campaign(path) as c:`` a campaign file to make blocks of (``pv.read``).

    Opened read-only, not loaded: a fusion streams from the file and no
    measurement is held in memory (loading took 12.6 s and 2.75 GB at 10 000
    points x 3 placements x 1600 lines). Make the blocks inside the ``with``: once
    closed, the campaign still gives its points, placements and measured points,
    but not measured values. A file that can only be loaded (format version 1) is
    loaded; a damaged one raises the error loading gives. (The ParaView reader
    loads the campaign: each of its time steps reads that line's readings.)
    """
    try:
        campaign = Campaign.open(path, readonly=True)
    except FileFormatError:
        yield Campaign.load(path)
        return
    with campaign:
        yield campaign


def _named(mb: vtkMultiBlockDataSet, index: int, name: str, block) -> None:
    mb.SetBlock(index, block)
    mb.GetMetaData(index).Set(vtkCompositeDataSet.NAME(), name)


def campaign_multiblock(
    campaign: Campaign, *, fusion: FusionResult | None = None, line: int = 0, phase_deg: float = 0.0
) -> vtkMultiBlockDataSet:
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
        holds ``name``; without a fusion the points have ``n_heads_measured`` (registered
        placements that measured each) and the field data ``sldv_missing`` says what fusing
        still needs (:func:`fusion_missing`), and, with a fusion that has notes (:attr:`FusionResult.notes`), the string
        array ``sldv_notes``, on the points block too.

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
            raise InputError(
                f"the fusion result has {len(fusion.velocity)} points; the campaign has {len(campaign.points)}"
            )
        arrays.update(fusion_point_arrays(fusion, line=line, normals=campaign.normals))
        arrays["ods_displacement"] = ods_displacement(fusion, line=line, phase_deg=phase_deg)
    if fusion is None:  # a campaign in progress: which points are measured, by how many heads
        arrays["n_heads_measured"] = heads_per_point(campaign)
    if len(campaign.points):
        points = points_polydata(campaign.points, arrays)
        points.GetPointData().AddArray(string_array("point_id", campaign.point_ids))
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
        los = lines_of_sight_polydata(pl.pose.translation, campaign.points[measured]) if measured else vtkPolyData()
        _named(lines, k, pid, los)
        k += 1
    _named(mb, 2, BLOCK_NAMES[2], heads)
    _named(mb, 3, BLOCK_NAMES[3], lines)
    mb.GetFieldData().AddArray(string_array("name", [campaign.name]))
    if fusion is None:
        missing = fusion_missing(campaign, counts=arrays["n_heads_measured"])
        if missing:  # what it lacks before it can be fused, wherever the blocks go
            mb.GetFieldData().AddArray(string_array("sldv_missing", [missing]))
    if fusion is not None and fusion.notes:  # what the shown result rests on: with it, wherever it goes
        mb.GetFieldData().AddArray(string_array("sldv_notes", list(fusion.notes)))
        points.GetFieldData().AddArray(string_array("sldv_notes", list(fusion.notes)))
    return mb
