"""Fuse a whole campaign: the stored placements and measurements to the 3D ODS, block by block.

:class:`FusionBlocks` is the one implementation behind ``sldv fuse``, ``sldv
demo`` and the examples. Everything comes from the campaign: the point ids,
each placement's scanner, estimated pose (with its covariance) and LDV sign,
and each measurement's scanner inputs, which give its line of sight
(:func:`~sldv_core.fusion.line_of_sight`). The readings stream through
:class:`~sldv_core.fusion.LineFuser` in blocks of frequency lines, so a large
campaign is never held twice. Fusing only reads: :func:`fuse_campaign` gathers
the blocks into one result, and :meth:`~sldv_core.campaign.Campaign.store_fusion`
stores a result, or fuses and stores a :func:`fuse_campaign_blocks` block by block
(memory bounded by two blocks whatever the campaign's size).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._campaign import Campaign

from .. import validation as v
from ..exceptions import InputError
from ..fusion import MIN_HEADS, FusionResult, LineFuser, line_of_sight, pose_direction_covariance
from ._beams import beam_info, stack_misses

__all__ = ["fuse_campaign", "fuse_campaign_blocks", "FusionBlocks", "fusion_inputs", "write_fusion"]


def _placements(campaign, placement_ids, min_heads: int) -> list:
    known = list(campaign.placements)
    pids = known if placement_ids is None else [str(p) for p in placement_ids]
    for pid in pids:
        if pid not in campaign.placements:
            raise InputError(f"no placement {pid!r} in this campaign (placements: {', '.join(known) or 'none'})")
    if len(set(pids)) != len(pids):
        raise InputError(f"placement_ids repeat a placement: {', '.join(pids)}")
    if len(pids) < min_heads:
        raise InputError(
            f"fusion needs at least {min_heads} placements; the campaign has {len(pids)}"
            + (f" ({', '.join(pids)})" if pids else "")
        )
    for pid in pids:
        if campaign.placements[pid].pose is None:
            raise InputError(f"placement {pid!r} has no estimated pose; register it first")
    return pids


def fusion_inputs(
    campaign: Campaign, placement_ids: list, inputs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Give the lines of sight, their pose covariances, the measured mask and the signs of placements.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    placement_ids : list of str
        Its placements, in the order of ``inputs``' columns.
    inputs : ndarray, shape (n_points, n_placements, 2)
        Scanner inputs of each measurement, NaN where there is none (as ``Campaign.stack`` gives).

    Returns
    -------
    e : ndarray, shape (n_points, n_placements, 3)
        Unit vectors toward each head (any unit vector where not measured).
    e_cov : ndarray, shape (n_points, n_placements, 3, 3)
        Direction covariance from each pose's covariance (zero without one).
    measured : ndarray of bool, shape (n_points, n_placements)
        A measurement exists and its inputs were recorded (without them there is no line of sight).
    signs : list of int
        Each placement's LDV sign.
    """
    n, h = inputs.shape[:2]
    e = np.zeros((n, h, 3))
    e[:, :, 2] = 1.0
    e_cov = np.zeros((n, h, 3, 3))
    measured = np.isfinite(inputs).all(axis=2)
    signs = []
    for j, pid in enumerate(placement_ids):
        pl = campaign.placements[pid]
        have = measured[:, j]
        if have.any():
            e[have, j] = line_of_sight(pl.scanner, pl.pose, inputs[have, j])
        if pl.pose.covariance is not None:
            e_cov[:, j] = pose_direction_covariance(pl.pose.covariance, e[:, j])
        signs.append(int(pl.ldv_sign))
    return e, e_cov, measured, signs


def _positive_int(value, name: str, least: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        what = "a positive integer" if least == 1 else f"an integer >= {least}"
        raise InputError(f"{name} must be {what}; got {value!r}")
    return int(value)


class FusionBlocks:
    """A campaign's fusion, checked and ready, fused one block of frequency lines at a time.

    Made by :func:`fuse_campaign_blocks`. Nothing is read before the first block
    and nothing is ever written: :func:`fuse_campaign` gathers the blocks into one
    result, :meth:`~sldv_core.campaign.Campaign.store_fusion` stores each block as
    it comes (memory bounded by a block or two).

    Parameters
    ----------
    campaign : Campaign
        With at least ``min_heads`` registered placements and their spectra.
    placement_ids : list of str, optional
        Placements to fuse (default: all, in the campaign's order).
    min_heads : int
        Fuse a point only when at least this many placements measured it.
    max_condition : float
        Points whose direction matrix has a larger condition number are not fused.
    ldv_sigma_mm_s : float or array_like, shape (n_placements,), optional
        LDV noise standard deviation (mm/s); default the campaign's ``meta["ldv_sigma_mm_s"]``,
        else estimated from the residuals where more than 3 heads measured a point.
    lines_per_block : int
        Frequency lines read and fused at a time (bounds the memory used).
    beam_tolerance_mm : float, optional
        A fixed tolerance of the beam check (:func:`beam_misses`) instead of the derived one.

    Attributes
    ----------
    placement_ids : list of str
        The placements fused, column by column.
    point_ids : list of str
        The points, row by row (all the campaign's).
    frequency_hz : ndarray, shape (n_lines,)
        The campaign's frequency axis.
    """

    def __init__(
        self,
        campaign: Campaign,
        *,
        placement_ids: list | None = None,
        min_heads: int = MIN_HEADS,
        max_condition: float = 100.0,
        ldv_sigma_mm_s: float | np.ndarray | None = None,
        lines_per_block: int = 256,
        beam_tolerance_mm: float | None = None,
    ):
        self.lines_per_block = _positive_int(lines_per_block, "lines_per_block")
        self.min_heads = _positive_int(min_heads, "min_heads", MIN_HEADS)
        self.max_condition = max_condition
        self.placement_ids = _placements(campaign, placement_ids, self.min_heads)
        if ldv_sigma_mm_s is None:
            ldv_sigma_mm_s = (getattr(campaign, "meta", None) or {}).get("ldv_sigma_mm_s")
        self.ldv_sigma_mm_s = ldv_sigma_mm_s
        self.point_ids = list(campaign.point_ids)
        self.frequency_hz = _frequency_axis(campaign, self.placement_ids)
        # Taken before the first read: a row appended meanwhile makes the result look older, never newer.
        self.inputs_stamp = campaign.inputs_stamp(self.placement_ids)  # (None for a campaign in memory)
        self._campaign = campaign
        self._fuser = None
        if beam_tolerance_mm is not None:
            beam_tolerance_mm = float(v.positive(beam_tolerance_mm, "beam_tolerance_mm"))
        self.beam_tolerance_mm = beam_tolerance_mm
        self.beam_check: dict | None = None  # known once the first block is read

    @property
    def n_lines(self) -> int:
        """How many frequency lines the fusion covers."""
        return len(self.frequency_hz)

    def iter_blocks(self, *, in_place: bool = False) -> Iterator[tuple[slice, np.ndarray]]:
        """Fuse the campaign block by block of lines.

        Parameters
        ----------
        in_place : bool
            Fuse each block over its readings (no array per block): a block's velocity is then a
            view into a reused buffer, valid until the block after the next is read (what a
            background writer needs, and no more).

        Yields
        ------
        lines : slice
            The block's frequency lines.
        velocity : complex ndarray, shape (n_points, 3, b)
            Their fused velocity (NaN where a point was not fused).
        """
        self._fuser = None
        # Reused arrays (no page faults per block): one when each block is consumed before the next is
        # read; two when a background write still reads a block (fused in place) while the next is read.
        blocks = self._campaign.iter_stack(
            placement_ids=self.placement_ids, lines_per_block=self.lines_per_block, reuse=2 if in_place else 1
        )
        for block in blocks:
            sl = block.lines
            if self._fuser is None:
                inputs = np.asarray(block.inputs, dtype=float)
                e, e_cov, measured, signs = fusion_inputs(self._campaign, self.placement_ids, inputs)
                # Each beam through its placement's pose must pass through the point it is stored under.
                misses, checked = stack_misses(
                    self._campaign, self.placement_ids, inputs, tolerance_mm=self.beam_tolerance_mm
                )
                self.beam_check = beam_info(misses, checked, self.beam_tolerance_mm)
                self._fuser = LineFuser(
                    e,
                    measured,
                    ldv_sigma_mm_s=self.ldv_sigma_mm_s,
                    e_cov=e_cov,
                    max_condition=self.max_condition,
                    sign=signs,
                    min_heads=self.min_heads,
                )
            n_block = block.values.shape[2]
            vel = self._fuser.apply(block.values, in_place=in_place)
            del block  # before the next block is read: one block of readings alive at a time
            yield slice(sl.start, sl.start + n_block), vel
            del vel
        if self._fuser is None:
            raise InputError("no measurements to fuse")

    def __iter__(self) -> Iterator[tuple[slice, np.ndarray]]:
        return self.iter_blocks()

    def _started(self) -> LineFuser:
        if self._fuser is None:
            raise InputError("the fusion has not started: iterate its blocks first")
        return self._fuser

    def parts(self) -> dict:
        """Give the per-point arrays that fix this fusion (known once the first block is fused).

        Returns
        -------
        dict of str to ndarray
            As :meth:`~sldv_core.fusion.LineFuser.parts`.
        """
        return self._started().parts()

    @property
    def info(self) -> dict:
        """What the stored fusion records about itself: settings, points fused, inputs stamp."""
        info = _info(self._started(), self.ldv_sigma_mm_s, self.lines_per_block, self.inputs_stamp)
        info["beam_check"] = self.beam_check
        return info

    def result(self, velocity: np.ndarray | None = None) -> FusionResult:
        """Give the result of the blocks fused so far.

        Parameters
        ----------
        velocity : ndarray, shape (n_points, 3, n_lines), optional
            Their velocity gathered (None: it was not kept).

        Returns
        -------
        FusionResult
            With ``point_ids``, ``placement_ids``, ``frequency_hz`` and ``info``.
        """
        res = self._started().result(velocity, point_ids=self.point_ids, frequency_hz=self.frequency_hz)
        return dataclasses.replace(res, placement_ids=list(self.placement_ids), info=self.info)


def fuse_campaign_blocks(
    campaign: Campaign,
    *,
    placement_ids: list | None = None,
    min_heads: int = MIN_HEADS,
    max_condition: float = 100.0,
    ldv_sigma_mm_s: float | np.ndarray | None = None,
    lines_per_block: int = 256,
    beam_tolerance_mm: float | None = None,
) -> FusionBlocks:
    """Set up a campaign's fusion to run block by block (for storing a large one with bounded memory).

    The options are checked now and the stamp of the inputs taken; nothing is
    fused until the blocks are iterated, and nothing is written. Give the result
    to :meth:`~sldv_core.campaign.Campaign.store_fusion` to fuse and store each
    block as it comes (``sldv fuse`` does this).

    Parameters
    ----------
    campaign : Campaign
        With at least ``min_heads`` registered placements and their spectra.
    placement_ids : list of str, optional
        Placements to fuse (default: all, in the campaign's order).
    min_heads : int
        Fuse a point only when at least this many placements measured it.
    max_condition : float
        Points whose direction matrix has a larger condition number are not fused.
    ldv_sigma_mm_s : float or array_like, shape (n_placements,), optional
        LDV noise standard deviation (mm/s); default the campaign's ``meta["ldv_sigma_mm_s"]``.
    lines_per_block : int
        Frequency lines read and fused at a time.
    beam_tolerance_mm : float, optional
        A fixed tolerance of the beam check instead of the derived one.

    Returns
    -------
    FusionBlocks
        Iterate it for ``(lines, velocity)`` blocks, or store it.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=4)
    >>> c = Campaign.create(pathlib.Path(tempfile.mkdtemp()) / "run.sldv", point_ids=rig.point_ids,
    ...                     points=rig.measurement_points)
    >>> for k, head in enumerate(rig.heads):
    ...     pid = c.add_placement(rig.scanner, pose=head)
    ...     x = aim(rig.scanner, head, rig.measurement_points).inputs
    ...     c.append_measurements(pid, rig.point_ids, np.repeat(rig.measure_los(k, x)[:, None], 3, axis=1),
    ...                           frequency_hz=[40.0, 45.0, 50.0], inputs=x)
    >>> stored = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=2))  # two blocks, each stored
    >>> stored.velocity is None, c.load_fusion().velocity.shape
    (True, (4, 3, 3))
    >>> c.close()
    """
    return FusionBlocks(
        campaign,
        placement_ids=placement_ids,
        min_heads=min_heads,
        max_condition=max_condition,
        ldv_sigma_mm_s=ldv_sigma_mm_s,
        lines_per_block=lines_per_block,
        beam_tolerance_mm=beam_tolerance_mm,
    )


def fuse_campaign(
    campaign: Campaign,
    *,
    placement_ids: list | None = None,
    min_heads: int = MIN_HEADS,
    max_condition: float = 100.0,
    ldv_sigma_mm_s: float | np.ndarray | None = None,
    lines_per_block: int = 256,
    progress: Callable[[int, int], None] | None = None,
    beam_tolerance_mm: float | None = None,
) -> FusionResult:
    """Fuse a campaign's line-of-sight spectra into the 3D ODS of every measurement point.

    The campaign is only read (a read-only one fuses too); store the result with
    :meth:`~sldv_core.campaign.Campaign.store_fusion`.

    Parameters
    ----------
    campaign : Campaign
        With at least ``min_heads`` registered placements and their spectra
        (measurements with ``frequency_hz`` and scanner ``inputs``).
    placement_ids : list of str, optional
        Placements to fuse (default: all, in the campaign's order).
    min_heads : int
        Fuse a point only when at least this many placements measured it.
    max_condition : float
        Points whose direction matrix has a larger condition number are not fused.
    ldv_sigma_mm_s : float or array_like, shape (n_placements,), optional
        LDV noise standard deviation (mm/s, each of the real and imaginary
        parts): weights and the LDV term of the covariance. Default: the
        campaign's ``meta["ldv_sigma_mm_s"]`` when it has one, else unweighted,
        with the noise estimated from the residuals of the points measured by
        more than 3 heads (:attr:`~sldv_core.fusion.FusionResult.ldv_noise`).
    lines_per_block : int
        Frequency lines read and fused at a time (the readings held at once).
    progress : callable, optional
        ``progress(lines_done, n_lines)`` after each block.
    beam_tolerance_mm : float, optional
        A fixed tolerance of the beam check instead of the derived one: the measurements whose
        beam misses its point are named in ``info["beam_check"]`` (:func:`beam_misses`).

    Returns
    -------
    FusionResult
        ``velocity`` (n_points, 3, n_lines), with ``point_ids``, ``placement_ids``,
        ``frequency_hz`` and ``info``; the covariance from the LDV noise and the pose covariances.

    Raises
    ------
    InputError
        Fewer than ``min_heads`` placements, an unknown placement id, a
        placement without a pose, no spectra to fuse.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=12)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "run.sldv"
    >>> c = Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    >>> for k, head in enumerate(rig.heads):
    ...     pid = c.add_placement(rig.scanner, pose=head)       # the true pose, for the example
    ...     inputs = aim(rig.scanner, head, rig.measurement_points).inputs
    ...     for point, x in zip(rig.point_ids, inputs):
    ...         c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[rig.frequency_hz],
    ...                              inputs=x)
    >>> res = fuse_campaign(c, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    >>> res.velocity.shape, int(res.fused.sum()), res.point_ids == rig.point_ids
    ((12, 3, 1), 12, True)
    >>> bool(np.abs(res.velocity[:, :, 0] - rig.velocity(rig.measurement_points)).max() < 2.0)
    True
    >>> _ = c.store_fusion(res)       # now sldv report, export and the viewers show it
    >>> c.close()
    """
    blocks = FusionBlocks(
        campaign,
        placement_ids=placement_ids,
        min_heads=min_heads,
        max_condition=max_condition,
        ldv_sigma_mm_s=ldv_sigma_mm_s,
        lines_per_block=lines_per_block,
        beam_tolerance_mm=beam_tolerance_mm,
    )
    velocity = np.empty((len(blocks.point_ids), 3, blocks.n_lines), dtype=complex)
    for sl, vel in blocks.iter_blocks():
        velocity[:, :, sl] = vel
        del vel
        if progress is not None:
            progress(sl.stop, blocks.n_lines)
    return blocks.result(velocity)


def write_fusion(
    campaign: Campaign, fusion: FusionResult | FusionBlocks, *, progress: Callable[[int, int], None] | None = None
) -> FusionResult:
    """Store ``fusion`` (a FusionResult or FusionBlocks) in ``campaign``: the body of ``Campaign.store_fusion``."""
    if isinstance(fusion, FusionBlocks):
        return _store_streamed(campaign, fusion, progress)
    if not isinstance(fusion, FusionResult):
        raise InputError(f"store_fusion needs a FusionResult or FusionBlocks; got {type(fusion).__name__}")
    if fusion.placement_ids is None or fusion.point_ids is None or fusion.frequency_hz is None:
        raise InputError(
            "store_fusion needs a campaign's fusion (of fuse_campaign or load_fusion): this result has no "
            "placement ids, point ids or frequency axis"
        )
    vel = fusion.velocity
    if vel is None:
        raise InputError("this result's velocity is not in memory (it was streamed into a file); nothing to store")
    vel = vel if vel.ndim == 3 else vel[:, :, None]
    parts = fusion.parts()
    campaign.check_writable()
    writer = campaign.fusion_writer(
        placement_ids=fusion.placement_ids,
        point_ids=fusion.point_ids,
        frequency_hz=fusion.frequency_hz,
        point_arrays=parts,
        info=dict(fusion.info),
    )
    try:
        n = vel.shape[2]
        step = int((fusion.info or {}).get("lines_per_block") or 256)
        for a in range(0, n, step):  # one transaction per block, stored in small pieces
            writer.write_block(slice(a, min(a + step, n)), {"velocity": vel[:, :, a : a + step]})
            if progress is not None:
                progress(min(a + step, n), n)
        writer.commit()
    finally:
        writer.abort()  # after an error or Ctrl-C (no-op once committed)
    return fusion


def _store_streamed(campaign, blocks: FusionBlocks, progress) -> FusionResult:
    campaign.check_writable()  # before the work, not after it
    writer = None
    try:
        # Fused in place over its readings, each block is written from there in the background while
        # the next is read into the other buffer: write_block waits for the previous write first.
        for sl, vel in blocks.iter_blocks(in_place=True):
            if writer is None:
                writer = campaign.fusion_writer(
                    placement_ids=blocks.placement_ids,
                    point_ids=blocks.point_ids,
                    frequency_hz=blocks.frequency_hz,
                    point_arrays=blocks.parts(),
                    info=blocks.info,
                    background=True,
                )
            writer.write_block(sl, {"velocity": vel})  # stored in small pieces
            del vel
            if progress is not None:
                progress(sl.stop, blocks.n_lines)
        writer.info = blocks.info  # complete now: the noise estimate pools every block
        writer.commit()
    finally:
        if writer is not None:
            writer.abort()  # after an error or Ctrl-C: stops the background write (no-op once committed)
    return blocks.result(None)


def _frequency_axis(campaign, pids) -> np.ndarray:
    """The campaign's frequency axis (``iter_stack`` checks that every measurement shares it)."""
    for pid in pids:
        measured = campaign.measured_points(pid)
        if measured:
            m = campaign.measurement(pid, next(iter(measured)))
            if m.frequency_hz is None:
                raise InputError("fusion needs spectra (measurements with frequency_hz); found time series")
            return np.asarray(m.frequency_hz, dtype=float)
    raise InputError("no measurements to fuse")


def _info(fuser: LineFuser, ldv_sigma_mm_s, lines_per_block, stamp=None) -> dict:
    sig = None if ldv_sigma_mm_s is None else np.asarray(ldv_sigma_mm_s, dtype=float).tolist()
    return {
        "method": "sldv fuse_campaign: weighted least squares per point",
        "max_condition": fuser.max_condition,
        "min_heads": fuser.min_heads,
        "sign": fuser.sign.tolist(),
        "v_sigma_mm_s": sig,
        "convention": FusionResult.__dataclass_fields__["convention"].default,
        "n_fused": int(fuser.fused.sum()),
        "lines_per_block": int(lines_per_block),
        "inputs_stamp": stamp,
        "ldv_noise": _noise_info(fuser, ldv_sigma_mm_s),
    }


def _noise_info(fuser: LineFuser, ldv_sigma_mm_s) -> dict:
    """Where the LDV noise came from: given, estimated from the residuals (with its value and dof), or none."""
    if ldv_sigma_mm_s is not None:
        return {"source": "given", "sigma_mm_s": None, "dof": 0}
    sigma, dof = fuser.noise_estimate()
    return {"source": "none" if sigma is None else "estimated", "sigma_mm_s": sigma, "dof": dof}
