"""The fused result of a campaign as its readers show it: stored or not, stale or not, and as CSV.

:func:`campaign_result` is what ``sldv report``, ``export``, ``correlate`` and the
viewers show: the stored fusion (:meth:`~sldv_core.campaign.Campaign.load_fusion`)
with its notes, or a fusion in memory that says it is not what the file holds.
:func:`iter_ods_csv` writes a result as CSV text, piece by piece.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InputError
from ..fusion import MIN_HEADS, FusionResult, LineFuser, noise_estimated_note
from ._beams import beam_note
from ._fusion import fuse_campaign
from ._fusion_store import StoredFusion

if TYPE_CHECKING:
    from ._campaign import Campaign

__all__ = [
    "load_fusion",
    "result_from_stored",
    "campaign_result",
    "stale_fusion",
    "ods_at_campaign_points",
    "ods_csv",
    "iter_ods_csv",
    "NO_LDV_NOISE",
    "ODS_CSV_HEADER",
]

#: The note of a fusion made without LDV noise that no point measured by more than 3 heads could
#: estimate: its stated uncertainty is the pose term only.
NO_LDV_NOISE = (
    "no LDV noise given (neither --ldv-sigma nor the campaign's ldv_sigma_mm_s) and none estimated (no point "
    "measured by more than 3 heads): equal weights, and the uncertainty holds the pose term only"
)


def result_from_stored(f: StoredFusion, lines: slice = slice(None)) -> FusionResult:
    """The :class:`FusionResult` of a stored fusion over ``lines`` (the body of ``Campaign.load_fusion``)."""
    info = f.info or {}
    noise = _noise(info)
    fz = LineFuser.from_parts(
        f.point_arrays,
        sign=info.get("sign", 1.0),
        max_condition=info.get("max_condition", 100.0),
        min_heads=info.get("min_heads", MIN_HEADS),
        noise_estimate=(noise.get("sigma_mm_s"), noise.get("dof", 0)) if noise["source"] == "estimated" else None,
    )
    velocity = f.read("velocity", lines)
    fz.observe(velocity)
    res = fz.result(velocity, point_ids=f.point_ids, frequency_hz=np.asarray(f.frequency_hz)[lines])
    return dataclasses.replace(res, placement_ids=list(f.placement_ids), info=dict(info), ldv_noise=noise["source"])


def _noise(info: dict) -> dict:
    """A fusion's ``info["ldv_noise"]``; one stored by an older sldv has none: given or not by its v_sigma_mm_s."""
    noise = info.get("ldv_noise")
    if isinstance(noise, dict) and noise.get("source") in ("given", "estimated", "none"):
        return noise
    return {"source": "none" if info.get("v_sigma_mm_s") is None else "given", "sigma_mm_s": None, "dof": 0}


def uff_note(fusion: FusionResult) -> str:
    """Give the notes of a fusion in the 80 characters of a UFF dataset 55's ID line 5.

    Parameters
    ----------
    fusion : FusionResult
        A campaign's fusion, with its notes and ``info``.

    Returns
    -------
    str
        A stale fusion, the source of its LDV noise and the beams that miss their points, in
        short; "" when there is nothing to say.

    Examples
    --------
    >>> from sldv_core.fusion import fuse
    >>> import numpy as np
    >>> e = np.eye(3)[None].repeat(2, 0)
    >>> uff_note(fuse(e, np.ones((2, 3)), ldv_sigma_mm_s=0.1))
    ''
    """
    info = fusion.info or {}
    parts = []
    if any(n.startswith("the stored fusion is out of date") for n in fusion.notes):
        parts.append("stale fusion")
    noise = (
        _noise(info)
        if "ldv_noise" in info or "v_sigma_mm_s" in info
        else {  # a fusion made in memory: its own fields say it
            "source": fusion.ldv_noise,
            "sigma_mm_s": fusion.ldv_sigma_estimate_mm_s,
            "dof": fusion.ldv_sigma_dof,
        }
    )
    if noise["source"] == "estimated":
        parts.append(f"LDV noise est. {float(noise['sigma_mm_s']):.3g} mm/s ({int(noise['dof'])} dof)")
    elif noise["source"] == "none":
        parts.append("no LDV noise (pose term only)")
    n_miss = ((info.get("beam_check") or {}).get("n_misses")) or 0
    if n_miss:
        parts.append(f"{n_miss} beams miss their points")
    return "; ".join(parts)


def fusion_notes(info: dict) -> list:
    """The notes a fusion's info gives: where its LDV noise came from, and the beams that miss their points."""
    notes = []
    noise = _noise(info or {})
    if noise["source"] == "estimated":
        notes.append(noise_estimated_note(float(noise["sigma_mm_s"]), int(noise["dof"])))
    elif noise["source"] == "none":
        notes.append(NO_LDV_NOISE)
    beams = beam_note((info or {}).get("beam_check"))
    if beams:
        notes.append(beams)
    return notes


def load_fusion(campaign: Campaign, *, lines: slice = slice(None)) -> FusionResult:
    """Read the fused result stored in a campaign (by ``Campaign.store_fusion`` or ``sldv fuse``).

    The same as ``campaign.load_fusion(lines=lines)``.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    lines : slice
        Frequency lines to read (default: all). The covariance's pose term
        uses the mean square motion over these lines.

    Returns
    -------
    FusionResult
        The stored result.

    Raises
    ------
    InputError
        The campaign holds no fused result.
    """
    return campaign.load_fusion(lines=lines)


def campaign_result(campaign: Campaign, *, lines: slice = slice(None), **options: Any) -> FusionResult:
    """Give the fused ODS that every reader of results shows, with :attr:`~sldv_core.fusion.FusionResult.notes`.

    The stored fusion when the campaign holds one (:func:`load_fusion`): the result ``sldv fuse``
    made, with its placements and settings, noted when it is out of date (:func:`stale_fusion`) or
    was made without LDV noise. Without a stored fusion, or with ``options`` (those of
    :func:`fuse_campaign`: ``placement_ids``, ``min_heads``, ``max_condition``,
    ``ldv_sigma_mm_s``) asking for another one, the campaign is fused in memory, and the first
    note says that what is shown is not what the file holds.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    lines : slice
        Frequency lines of a stored fusion to read (default: all).
    **options
        Settings of a fusion in memory instead of the stored one.

    Returns
    -------
    FusionResult
        With its notes.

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
    >>> _ = c.store_fusion(fuse_campaign(c, ldv_sigma_mm_s=0.2))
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
        notes += fusion_notes(stored.info or {})
        return dataclasses.replace(load_fusion(campaign, lines=lines), notes=tuple(notes))
    where = getattr(campaign, "path", None)
    settings = ", ".join(f"{k} {v}" for k, v in sorted(options.items())) or "the default settings"
    notes = [
        f"not stored: fused in memory with {settings}; this is not the fusion "
        + (f"{where} holds" if stored is not None else f"of {where or 'the campaign'}: run `sldv fuse` to store one")
    ]
    res = fuse_campaign(campaign, **options)
    return dataclasses.replace(res, notes=tuple(notes + fusion_notes(res.info)))


def stale_fusion(campaign: Campaign, *, stored: StoredFusion | None = None) -> str:
    """Say why the campaign's stored fusion is older than its inputs, in one line.

    A result stored by :meth:`~sldv_core.Campaign.store_fusion` keeps
    :meth:`~sldv_core.Campaign.inputs_stamp` of what it read; a measurement of
    its placements added or replaced since, or a pose set again, makes it stale.
    Results stored in memory or by an older sldv carry no stamp: "" then.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    stored : StoredFusion, optional
        The campaign's :meth:`~sldv_core.Campaign.fusion`, when the caller has it already.

    Returns
    -------
    str
        The reason, or "" when it is not stale (or it cannot tell).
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


def ods_at_campaign_points(campaign: Campaign, fusion: FusionResult) -> np.ndarray:
    """Give the fused velocity in the campaign's point order (NaN where not fused).

    A result stored before more points were added covers fewer points: those rows are NaN.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    fusion : FusionResult
        A fusion of it, its velocity in memory.

    Returns
    -------
    ndarray, shape (n_points, 3, n_lines)
        One row per point of the campaign.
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


def ods_csv(campaign: Campaign, fusion: FusionResult) -> str:
    """Write the fused ODS as CSV text: one row per point and frequency line (header :data:`ODS_CSV_HEADER`).

    Velocities in mm/s (real and imaginary parts, structure frame), ``s*_re``
    the 1-sigma uncertainty of the real parts (empty without a covariance),
    empty velocity fields where the point was not fused. Numbers are written
    with 17 significant digits (they read back exactly). A big result is better
    written piece by piece: :func:`iter_ods_csv`.

    Parameters
    ----------
    campaign : Campaign
        The campaign (its points and their coordinates).
    fusion : FusionResult
        A fusion of it, its velocity in memory.

    Returns
    -------
    str
        The whole text.
    """
    return "".join(iter_ods_csv(campaign, fusion))


def iter_ods_csv(
    campaign: Campaign,
    fusion: FusionResult,
    *,
    rows_per_piece: int = 100_000,
    progress: Callable[[int, int], None] | None = None,
) -> Iterator[str]:
    """Write :func:`ods_csv`'s text in pieces of about ``rows_per_piece`` rows (whole points), for a file.

    The text of 10 000 points x 1600 lines is about 5 GB: held whole, it ran a 24 GB machine
    out of memory; in pieces the memory is the fused result and one piece.

    Parameters
    ----------
    campaign : Campaign
        The campaign (its points and their coordinates).
    fusion : FusionResult
        A fusion of it, its velocity in memory.
    rows_per_piece : int
        About how many rows a piece holds.
    progress : callable, optional
        ``progress(done, n_points)`` after each piece.

    Yields
    ------
    str
        The header first, then the rows of whole points.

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
