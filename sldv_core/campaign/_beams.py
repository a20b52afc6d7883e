"""The beam check of a campaign: the stored measurements whose beam misses the point they are labelled with.

Each measurement's scanner inputs, through its placement's pose, give a beam
(:func:`~sldv_core.fusion.beam_check`); it must pass within the tolerance of the
point it is stored under. ``sldv fuse`` records the misses with the fusion
(its ``info["beam_check"]``), and every reader of results notes them
(:func:`~sldv_core.campaign.campaign_result`); ``sldv report`` lists them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..exceptions import InputError
from ..fusion import BEAM_FLOOR_MM, BEAM_SIGMAS, beam_check

if TYPE_CHECKING:
    from ._campaign import Campaign

__all__ = ["BeamMiss", "beam_misses", "beam_checker", "beam_info", "beam_note", "beam_lines", "stack_misses"]

#: The misses a stored fusion's info keeps, at most (the count is kept whole).
KEPT = 1000


@dataclass(frozen=True)
class BeamMiss:
    """A stored measurement whose beam misses the point it is labelled with (:func:`beam_misses`).

    Parameters
    ----------
    placement_id : str
        The placement it is stored under.
    point_id : str
        The point it is labelled with.
    miss_mm : float
        Distance from the point to the beam of its scanner inputs through the placement's pose, mm.
    tolerance_mm : float
        The tolerance it exceeds, mm.
    """

    placement_id: str
    point_id: str
    miss_mm: float
    tolerance_mm: float

    def __str__(self) -> str:
        return f"{self.placement_id} {self.point_id}: {self.miss_mm:.3g} mm > {self.tolerance_mm:.3g} mm"


def stack_misses(
    campaign: Campaign, placement_ids: list, inputs: np.ndarray, *, tolerance_mm: float | None = None
) -> tuple[list, int]:
    """Check every measurement of a stack's inputs (n_points, n_placements, 2): the misses and the count checked."""
    points = np.asarray(campaign.points, dtype=float)
    ids = list(campaign.point_ids)
    misses, checked = [], 0
    for j, pid in enumerate(placement_ids):
        pl = campaign.placements[pid]
        have = np.flatnonzero(np.isfinite(inputs[:, j]).all(axis=1))
        if pl.pose is None or not have.size:
            continue
        sigma = (pl.diagnostics or {}).get("input_sigma")
        miss, tol = beam_check(
            pl.scanner,
            pl.pose,
            inputs[have, j],
            points[have],
            input_sigma=None if sigma is None else float(sigma),
            tolerance_mm=tolerance_mm,
        )
        checked += len(have)
        bad = ~(miss <= tol)
        misses += [BeamMiss(pid, ids[i], float(m), float(t)) for i, m, t in zip(have[bad], miss[bad], tol[bad])]
    return misses, checked


def beam_misses(
    campaign: Campaign, *, placement_ids: list | None = None, tolerance_mm: float | None = None
) -> list[BeamMiss]:
    """Name the stored measurements whose beam misses the point they are labelled with.

    The beam of a measurement is its scanner inputs through its placement's pose
    (:func:`~sldv_core.fusion.beam_check`); it misses when the point is farther from it than the
    tolerance: :data:`~sldv_core.fusion.BEAM_SIGMAS` standard deviations of the miss that the
    pose covariance and the pose fit's input noise explain, at least
    :data:`~sldv_core.fusion.BEAM_FLOOR_MM`, or ``tolerance_mm``. Placements without a pose,
    and measurements without inputs, are not checked.

    Parameters
    ----------
    campaign : Campaign
        The campaign (its spectra are read for one line, for their inputs).
    placement_ids : list of str, optional
        The placements to check (default: all).
    tolerance_mm : float, optional
        A fixed tolerance, mm, instead of the derived one.

    Returns
    -------
    list of BeamMiss
        Placement by placement, in point order; empty when every beam passes.

    Examples
    --------
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=6)
    >>> c = Campaign(point_ids=rig.point_ids, points=rig.measurement_points)
    >>> for k, head in enumerate(rig.heads):
    ...     pid = c.add_placement(rig.scanner, pose=head)
    ...     x = aim(rig.scanner, rig.heads[1 if k == 0 else k], rig.measurement_points).inputs  # P1: P2's list
    ...     c.append_measurements(pid, rig.point_ids, np.ones((6, 1)), frequency_hz=[45.0], inputs=x)
    >>> misses = beam_misses(c)
    >>> len(misses), {m.placement_id for m in misses}, misses[0].miss_mm > 100
    (6, {'P1'}, True)
    """
    pids = list(campaign.placements) if placement_ids is None else [str(p) for p in placement_ids]
    for pid in pids:
        if pid not in campaign.placements:
            raise InputError(f"no placement {pid!r} in this campaign")
    if not pids or not campaign.n_measurements:
        return []
    block = next(iter(campaign.iter_stack(placement_ids=pids, lines_per_block=1)))
    return stack_misses(campaign, pids, np.asarray(block.inputs, dtype=float), tolerance_mm=tolerance_mm)[0]


def beam_info(misses: list, checked: int, tolerance_mm: float | None) -> dict:
    """The ``info["beam_check"]`` a fusion stores: how it checked, the count, and the misses (at most 1000)."""
    return {
        "tolerance_mm": None if tolerance_mm is None else float(tolerance_mm),
        "floor_mm": BEAM_FLOOR_MM,
        "sigmas": BEAM_SIGMAS,
        "n_checked": int(checked),
        "n_misses": len(misses),
        "misses": [[m.placement_id, m.point_id, m.miss_mm, m.tolerance_mm] for m in misses[:KEPT]],
    }


def _from_info(check: dict) -> list:
    return [BeamMiss(str(p), str(q), float(m), float(t)) for p, q, m, t in check.get("misses", [])]


def _tolerance_words(check: dict) -> str:
    if check.get("tolerance_mm") is not None:
        return f"tolerance {check['tolerance_mm']:g} mm"
    return (
        f"tolerance {check.get('sigmas', BEAM_SIGMAS):g} sigma of the pose and input uncertainty, "
        f"at least {check.get('floor_mm', BEAM_FLOOR_MM):g} mm"
    )


def beam_note(check: dict | None, *, named: int = 5) -> str:
    """The one-line note of a fusion's beam check ("" when every beam passed or none was checked)."""
    if not check or not check.get("n_misses"):
        return ""
    misses = _from_info(check)
    per = {}
    for m in misses:
        per[m.placement_id] = per.get(m.placement_id, 0) + 1
    shown = ", ".join(str(m) for m in misses[:named])
    more = check["n_misses"] - min(named, len(misses))
    return (
        f"the beams of {check['n_misses']} of {check['n_checked']} measurements miss the points they are labelled "
        f"with ({_tolerance_words(check)}; "
        + ", ".join(f"{p}: {n}" for p, n in per.items())
        + f"): {shown}"
        + (f" and {more} more" if more > 0 else "")
        + "; their inputs may be another head's scan list: scan them again or remove them"
    )


def beam_lines(check: dict | None, *, limit: int = 20) -> list[str]:
    """Give the lines of ``sldv fuse`` and ``sldv report`` on the beam check: every miss named, up to ``limit``.

    Parameters
    ----------
    check : dict or None
        The beam check a stored fusion keeps (``FusionResult.info["beam_check"]``); None for a
        fusion stored by an older sldv.
    limit : int, default 20
        Misses named one a line; the rest are counted.

    Returns
    -------
    list of str
        The lines.

    Examples
    --------
    >>> beam_lines(None)
    ['Beam check: not made (the fusion was stored by an older sldv); run `sldv fuse` again']
    """
    if not check:
        return ["Beam check: not made (the fusion was stored by an older sldv); run `sldv fuse` again"]
    n, checked = check.get("n_misses", 0), check.get("n_checked", 0)
    head = f"Beam check ({_tolerance_words(check)}): "
    if not n:
        return [head + f"the beams of all {checked} measurements pass through their points"]
    misses = _from_info(check)
    lines = [head + f"the beams of {n} of {checked} measurements miss the points they are labelled with"]
    lines += [f"  beam misses: {m}" for m in misses[:limit]]
    if n > limit:
        lines.append(f"  ... and {n - limit} more")
    return lines


def beam_checker(
    campaign: Campaign, placement_id: str, *, tolerance_mm: float | None = None
) -> Callable[[str, ArrayLike], BeamMiss | None] | None:
    """Make the check a scan runs on each point as it stores it: whether its beam passes through the point.

    Parameters
    ----------
    campaign : Campaign
        The campaign the scan stores into (the placement's pose and scanner, the points).
    placement_id : str
        The placement scanned.
    tolerance_mm : float, optional
        A fixed tolerance, mm, instead of the derived one (as in :func:`beam_misses`).

    Returns
    -------
    callable or None
        ``check(point_id, inputs)``: the :class:`BeamMiss` when the beam of ``inputs`` misses
        the point, else None. None when the placement has no pose yet (nothing to check against).

    Raises
    ------
    InputError
        No such placement.

    Examples
    --------
    >>> from sldv_core import Campaign, SimulatedRig, aim
    >>> rig = SimulatedRig.default(seed=1, n_points=3)
    >>> c = Campaign(point_ids=rig.point_ids, points=rig.measurement_points)
    >>> pid = c.add_placement(rig.scanner, pose=rig.heads[0])
    >>> x = aim(rig.scanner, rig.heads[0], rig.measurement_points).inputs
    >>> check = beam_checker(c, pid)
    >>> check(rig.point_ids[0], x[0]) is None      # the beam of the first point's inputs passes through it
    True
    >>> rig.point_ids[:3], str(check(rig.point_ids[0], x[2])).split(":")[0]  # the third point's inputs miss the first
    (['1', '2', '3'], 'P1 1')
    """
    if placement_id not in campaign.placements:
        known = ", ".join(campaign.placements) or "none"
        raise InputError(f"no placement {placement_id!r} in this campaign (placements: {known})")
    pl = campaign.placements[placement_id]
    if pl.pose is None:
        return None
    if tolerance_mm is not None:
        tolerance_mm = float(v.positive(tolerance_mm, "tolerance_mm"))
    row = {p: i for i, p in enumerate(campaign.point_ids)}
    points = np.asarray(campaign.points, dtype=float)
    sigma = (pl.diagnostics or {}).get("input_sigma")

    def check(point_id: str, inputs: ArrayLike) -> BeamMiss | None:
        i = row.get(str(point_id))
        x = np.asarray(inputs, dtype=float).reshape(1, 2)
        if i is None or not np.all(np.isfinite(x)):
            return None  # the store names an unknown point; no inputs, no beam
        miss, tol = beam_check(
            pl.scanner,
            pl.pose,
            x,
            points[i : i + 1],
            input_sigma=None if sigma is None else float(sigma),
            tolerance_mm=tolerance_mm,
        )
        return None if miss[0] <= tol[0] else BeamMiss(str(placement_id), str(point_id), float(miss[0]), float(tol[0]))

    return check
