"""Fuse a whole campaign: the stored placements and measurements to the 3D ODS, block by block.

:func:`fuse_campaign` is the one implementation behind ``sldv fuse``, ``sldv
demo`` and the examples. Everything comes from the campaign: the point ids,
each placement's scanner, estimated pose (with its covariance) and LDV sign,
and each measurement's scanner inputs, which give its line of sight
(:func:`~sldv_core.fusion.line_of_sight`). The readings stream through
:class:`~sldv_core.fusion.LineFuser` in blocks of frequency lines, so a large
campaign is never held twice; with ``store=True`` each fused block is written
back to the campaign file as it is made.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..exceptions import InputError
from ..fusion import MIN_HEADS, FusionResult, LineFuser, line_of_sight, pose_direction_covariance

__all__ = [
    "fuse_campaign",
    "load_fusion",
    "fusion_inputs",
    "ods_at_campaign_points",
    "ods_csv",
    "iter_ods_csv",
    "stale_fusion",
    "campaign_result",
    "NO_LDV_NOISE",
    "ODS_CSV_HEADER",
]

#: The note of a fusion made without LDV noise: its stated uncertainty is the pose term only.
NO_LDV_NOISE = (
    "no LDV noise given (neither --ldv-sigma nor the campaign's ldv_sigma_mm_s): equal weights, and the "
    "uncertainty holds the pose term only"
)


def _blocks(campaign, pids: list, lines_per_block: int, buffers: int):
    # Reused arrays (no page faults per block): one when each block is consumed before the next is
    # read; two when a background write still reads a block (fused in place) while the next is read.
    return campaign.iter_stack(placement_ids=pids, lines_per_block=lines_per_block, reuse=buffers)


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


def fusion_inputs(campaign, placement_ids, inputs) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Lines of sight, their pose covariances, the measured mask and the signs, from stored placements.

    Parameters
    ----------
    campaign : Campaign
    placement_ids : list of str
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


def fuse_campaign(
    campaign,
    *,
    placement_ids=None,
    min_heads: int = MIN_HEADS,
    max_condition: float = 100.0,
    ldv_sigma_mm_s=None,
    lines_per_block: int = 256,
    store: bool = False,
    keep_velocity: bool = True,
    progress=None,
) -> FusionResult:
    """Fuse a campaign's line-of-sight spectra into the 3D ODS of every measurement point.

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
        campaign's ``meta["ldv_sigma_mm_s"]`` when it has one, else unweighted.
    lines_per_block : int
        Frequency lines read and fused at a time (bounds the memory used).
    store : bool
        Write the result into the campaign, block by block (it replaces an
        earlier one when committed at the end); read it back with :func:`load_fusion`.
    keep_velocity : bool
        Return the velocity of every line. With ``store=True`` and
        ``keep_velocity=False`` the result's ``velocity`` is None (it is in the
        file), so memory stays at about one block whatever the campaign's size.
    progress : callable, optional
        ``progress(lines_done, n_lines)`` after each block.

    Returns
    -------
    FusionResult
        ``velocity`` (n_points, 3, n_lines), with ``point_ids`` and ``frequency_hz``;
        the covariance from the LDV noise and the pose covariances.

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
    >>> c.close()
    """
    if isinstance(lines_per_block, bool) or not isinstance(lines_per_block, (int, np.integer)) or lines_per_block < 1:
        raise InputError(f"lines_per_block must be a positive integer; got {lines_per_block!r}")
    if isinstance(min_heads, bool) or not isinstance(min_heads, (int, np.integer)) or min_heads < MIN_HEADS:
        raise InputError(f"min_heads must be an integer >= {MIN_HEADS}; got {min_heads!r}")
    if not store and not keep_velocity:
        raise InputError("keep_velocity=False needs store=True (the velocity would be lost)")
    pids = _placements(campaign, placement_ids, int(min_heads))
    if ldv_sigma_mm_s is None:
        ldv_sigma_mm_s = (getattr(campaign, "meta", None) or {}).get("ldv_sigma_mm_s")
    if store:
        campaign.check_writable()  # before the work, not after it
    point_ids = list(campaign.point_ids)
    freq_all = _frequency_axis(campaign, pids)
    # Taken before the first read: a row appended meanwhile makes the result look older, never newer.
    stamp = campaign.inputs_stamp(pids) if store else None  # (None for a campaign in memory)
    fuser = writer = velocity = None
    in_place = store and not keep_velocity  # fused over its readings, written from there in the background
    done = 0
    try:
        for block in _blocks(campaign, pids, int(lines_per_block), 2 if in_place else 1):
            sl = block.lines
            if fuser is None:
                e, e_cov, measured, signs = fusion_inputs(campaign, pids, np.asarray(block.inputs, dtype=float))
                fuser = LineFuser(
                    e,
                    measured,
                    ldv_sigma_mm_s=ldv_sigma_mm_s,
                    e_cov=e_cov,
                    max_condition=max_condition,
                    sign=signs,
                    min_heads=int(min_heads),
                )
                if keep_velocity:
                    velocity = np.empty((len(point_ids), 3, len(freq_all)), dtype=complex)
                if store:
                    # Blocks are stored on a thread of their own while the next is read and fused.
                    writer = campaign.fusion_writer(
                        placement_ids=pids,
                        point_ids=point_ids,
                        frequency_hz=freq_all,
                        point_arrays=fuser.parts(),
                        info=_info(fuser, ldv_sigma_mm_s, lines_per_block, stamp),
                        background=True,
                    )
            n_block = block.values.shape[2]
            # In place, the block's array holds the result until its background write is done:
            # write_block waits for the previous write, so the array read next is free again.
            vel = fuser.apply(block.values, in_place=in_place)
            del block  # before the next block is read: one block of readings alive at a time
            if velocity is not None:
                velocity[:, :, sl] = vel
            if writer is not None:
                writer.write_block(slice(sl.start, sl.start + n_block), {"velocity": vel})  # stored in small pieces
            del vel
            done += n_block
            if progress is not None:
                progress(done, len(freq_all))
        if fuser is None:
            raise InputError("no measurements to fuse")
        if writer is not None:
            writer.commit()
    finally:
        if writer is not None:
            writer.abort()  # after an error or Ctrl-C: stops the background write (no-op once committed)
    return fuser.result(velocity, point_ids=point_ids, frequency_hz=freq_all)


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


def load_fusion(campaign, *, lines=slice(None)) -> FusionResult:
    """The fused result stored in a campaign (by ``fuse_campaign(store=True)`` or ``sldv fuse``).

    Parameters
    ----------
    campaign : Campaign
    lines : slice
        Frequency lines to read (default: all). The covariance's pose term
        uses the mean square motion over these lines.

    Raises
    ------
    InputError
        The campaign holds no fused result.
    """
    f = campaign.fusion()
    if f is None:
        where = f" in {campaign.path}" if getattr(campaign, "path", None) else ""
        raise InputError(f"no fused result{where}; run `sldv fuse` (fuse_campaign(..., store=True)) first")
    info = f.info or {}
    fz = LineFuser.from_parts(
        f.point_arrays,
        sign=info.get("sign", 1.0),
        max_condition=info.get("max_condition", 100.0),
        min_heads=info.get("min_heads", MIN_HEADS),
    )
    velocity = f.read("velocity", lines)
    fz.observe(velocity)
    return fz.result(velocity, point_ids=f.point_ids, frequency_hz=np.asarray(f.frequency_hz)[lines])


def campaign_result(campaign, *, lines=slice(None), **options) -> FusionResult:
    """The fused ODS that every reader of results shows, with :attr:`~sldv_core.fusion.FusionResult.notes`.

    The stored fusion when the campaign holds one (:func:`load_fusion`): the result ``sldv fuse``
    made, with its placements and settings, noted when it is out of date (:func:`stale_fusion`) or
    was made without LDV noise. Without a stored fusion, or with ``options`` (those of
    :func:`fuse_campaign`: ``placement_ids``, ``min_heads``, ``max_condition``,
    ``ldv_sigma_mm_s``) asking for another one, the campaign is fused in memory, and the first
    note says that what is shown is not what the file holds.

    Parameters
    ----------
    campaign : Campaign
    lines : slice
        Frequency lines of a stored fusion to read (default: all).
    **options
        Settings of a fusion in memory instead of the stored one.

    Returns
    -------
    FusionResult

    Raises
    ------
    InputError
        Nothing to fuse (fewer placements than ``min_heads`` with measurements).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=12)
    >>> c = Campaign.create(pathlib.Path(tempfile.mkdtemp()) / "run.sldv", point_ids=rig.point_ids,
    ...                     points=rig.measurement_points, normals=rig.normals)
    >>> for k, head in enumerate(rig.heads):
    ...     pid = c.add_placement(rig.scanner, pose=head)
    ...     for point, x in zip(rig.point_ids, aim(rig.scanner, head, rig.measurement_points).inputs):
    ...         c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[45.0], inputs=x)
    >>> campaign_result(c).notes[0].startswith("not stored: fused in memory with the default settings")
    True
    >>> _ = fuse_campaign(c, ldv_sigma_mm_s=0.2, store=True)
    >>> campaign_result(c).notes           # the stored one, as sldv fuse made it
    ()
    >>> c.append_measurement("P1", rig.point_ids[0], [1j], frequency_hz=[45.0], replace=True)
    >>> campaign_result(c).notes[0]  # doctest: +ELLIPSIS
    'the stored fusion is out of date: measurements or poses of P1, P2, P3 changed since it was made ...'
    """
    stored = campaign.fusion()
    if stored is not None and not options:
        notes = []
        stale = stale_fusion(campaign, stored=stored)
        if stale:
            notes.append(stale)
        if (stored.info or {}).get("v_sigma_mm_s") is None:
            notes.append(NO_LDV_NOISE)
        return dataclasses.replace(load_fusion(campaign, lines=lines), notes=tuple(notes))
    where = getattr(campaign, "path", None)
    settings = ", ".join(f"{k} {v}" for k, v in sorted(options.items())) or "the default settings"
    notes = [
        f"not stored: fused in memory with {settings}; this is not the fusion "
        + (f"{where} holds" if stored is not None else f"of {where or 'the campaign'}: run `sldv fuse` to store one")
    ]
    if options.get("ldv_sigma_mm_s") is None and not (getattr(campaign, "meta", None) or {}).get("ldv_sigma_mm_s"):
        notes.append(NO_LDV_NOISE)
    res = fuse_campaign(campaign, **options)
    return dataclasses.replace(res, notes=tuple(notes))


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
    }


def stale_fusion(campaign, *, stored=None) -> str:
    """Why the campaign's stored fusion is older than its inputs, in one line; "" when it is not (or unknown).

    A result stored by ``fuse_campaign(..., store=True)`` keeps
    :meth:`~sldv_core.Campaign.inputs_stamp` of what it read; a measurement of
    its placements added or replaced since, or a pose set again, makes it stale.
    Results stored in memory or by an older sldv carry no stamp: "" then.
    ``stored``: the campaign's :meth:`~sldv_core.Campaign.fusion`, when the caller has it already.
    """
    f = campaign.fusion() if stored is None else stored
    then = (f.info or {}).get("inputs_stamp") if f is not None else None
    if not isinstance(then, dict) or getattr(campaign, "path", None) is None:
        return ""
    try:
        now = campaign.inputs_stamp(f.placement_ids)
    except InputError:  # a placement it used is gone
        return "the stored fusion is out of date: a placement it used is no longer in the campaign; run `sldv fuse`"
    if now == then:
        return ""
    return (
        f"the stored fusion is out of date: measurements or poses of {', '.join(f.placement_ids)} changed "
        f"since it was made ({now['n_measurements']} measurements now, {then.get('n_measurements')} then); "
        "run `sldv fuse` again"
    )


ODS_CSV_HEADER = (
    "point_id,x_mm,y_mm,z_mm,frequency_hz,vx_re,vx_im,vy_re,vy_im,vz_re,vz_im,sx_re,sy_re,sz_re,condition,n_heads,fused"
)


def ods_at_campaign_points(campaign, fusion: FusionResult) -> np.ndarray:
    """The fused velocity (n_points, 3, n_lines) in the campaign's point order (NaN where not fused).

    A result stored before more points were added covers fewer points: those rows are NaN.
    """
    if fusion.velocity is None:
        raise InputError("the fused result's velocity is not in memory; read it with load_fusion()")
    vel = fusion.velocity if fusion.velocity.ndim == 3 else fusion.velocity[:, :, None]
    ids = list(campaign.point_ids)
    if fusion.point_ids is None or list(fusion.point_ids) == ids:
        return vel
    row = {p: i for i, p in enumerate(fusion.point_ids)}
    out = np.full((len(ids), 3, vel.shape[2]), complex(np.nan, np.nan))
    for i, p in enumerate(ids):
        if p in row:
            out[i] = vel[row[p]]
    return out


def ods_csv(campaign, fusion: FusionResult) -> str:
    """The fused ODS as CSV text: one row per point and frequency line (header :data:`ODS_CSV_HEADER`).

    Velocities in mm/s (real and imaginary parts, structure frame), ``s*_re``
    the 1-sigma uncertainty of the real parts (empty without a covariance),
    empty velocity fields where the point was not fused. Numbers are written
    with 17 significant digits (they read back exactly). A big result is better
    written piece by piece: :func:`iter_ods_csv`.
    """
    return "".join(iter_ods_csv(campaign, fusion))


def iter_ods_csv(campaign, fusion: FusionResult, *, rows_per_piece: int = 100_000, progress=None):
    """:func:`ods_csv`'s text in pieces of about ``rows_per_piece`` rows (whole points), for a file.

    ``progress(done, n_points)`` is called after each piece. The text of
    10 000 points x 1600 lines is about 5 GB: held whole, it ran a 24 GB machine
    out of memory; in pieces the memory is the fused result and one piece.

    Examples
    --------
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=3)
    >>> c = Campaign(point_ids=rig.point_ids, points=rig.measurement_points)
    >>> for k, head in enumerate(rig.heads):
    ...     pid = c.add_placement(rig.scanner, pose=head)
    ...     x = aim(rig.scanner, head, rig.measurement_points).inputs
    ...     c.append_measurements(pid, rig.point_ids, np.repeat(rig.measure_los(k, x)[:, None], 2, axis=1),
    ...                           frequency_hz=[50.0, 60.0], inputs=x)
    >>> res = fuse_campaign(c)
    >>> pieces = list(iter_ods_csv(c, res, rows_per_piece=2))  # the header, then one point (2 lines) a piece
    >>> len(pieces), "".join(pieces) == ods_csv(c, res), pieces[1].count("\\n")
    (4, True, 2)
    """
    vel = ods_at_campaign_points(campaign, fusion)
    n, _, n_lines = vel.shape
    freq = np.atleast_1d(fusion.frequency_hz) if fusion.frequency_hz is not None else np.arange(n_lines, dtype=float)
    ids = list(campaign.point_ids)
    index = {p: i for i, p in enumerate(fusion.point_ids or ids)}
    rows = np.array([index.get(p, -1) for p in ids])
    have = rows >= 0
    per_point = np.full((n, 6), np.nan)  # sx, sy, sz, condition, n_heads, fused
    per_point[:, 4:] = 0
    if fusion.covariance is not None:
        per_point[have, :3] = np.sqrt(np.einsum("pii->pi", fusion.covariance[rows[have]]))
    per_point[have, 3] = fusion.condition[rows[have]]
    per_point[have, 4] = fusion.n_heads[rows[have]]
    per_point[have, 5] = fusion.fused[rows[have]]
    fused = per_point[:, 5] == 1
    points = np.asarray(campaign.points, dtype=float)
    # One %-format over all the rows of a piece at once (in C), not np.savetxt's Python loop over rows.
    # (n_heads and fused, the last two, are whole numbers and never NaN: "%d" takes them as floats.)
    row_fmt = ",".join(["%.17g"] * 14 + ["%d", "%d"])
    yield (
        "# sldv fused 3D ODS: velocity mm/s in the structure frame; "
        + fusion.convention
        + "\n"
        + "".join(f"# note: {note}\n" for note in getattr(fusion, "notes", ()))  # what the numbers rest on
        + ODS_CSV_HEADER
        + "\n"
    )
    step = max(1, int(rows_per_piece) // max(n_lines, 1))
    for a in range(0, n, step):
        b = min(n, a + step)
        k, ok = b - a, fused[a:b]
        comps = np.full((k, n_lines, 6), np.nan)
        v = np.moveaxis(vel[a:b], 2, 1)  # (k, lines, 3)
        comps[ok, :, 0::2] = v[ok].real
        comps[ok, :, 1::2] = v[ok].imag
        table = np.concatenate(
            [
                np.repeat(points[a:b], n_lines, axis=0),
                np.tile(freq, k)[:, None],
                comps.reshape(k * n_lines, 6),
                np.repeat(per_point[a:b], n_lines, axis=0),
            ],
            axis=1,
        )
        text = "\n".join([row_fmt] * len(table)) % tuple(table.ravel().tolist())
        del table, comps
        # A NaN means "no value": an empty field (numbers never contain "nan").
        body = text.replace("nan", "").splitlines()
        names = [p for p in ids[a:b] for _ in range(n_lines)]
        yield "".join([f"{p},{row}\n" for p, row in zip(names, body)])
        if progress is not None:
            progress(b, n)
