"""A head's position from beams through known points: the least-squares meeting point of lines.

A placement whose readings carry beam directions (a three-head 3D SLDV's export, a
vibrometer that reports its own beam angles) needs no scanner model: each reading's
beam is the line through its known point along its direction ``e`` (from the point
toward the head, as ``docs/models.md`` defines it), and the head sits where those
lines meet. Real beams do not meet exactly (on three-head data they miss each
other by 3-5 mm), so the result carries each line's miss and names those above a
stated tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import DegenerateGeometryError, InputError, ShapeMismatchError
from ..validation import as_points, non_negative, positive, same_length

__all__ = ["BeamMeeting", "meet_beams", "DEFAULT_MAX_MISS_MM", "UNIT_TOLERANCE"]

#: Lines whose miss of the meeting point exceeds this are named (mm): real heads' beams meet within 3-5 mm.
DEFAULT_MAX_MISS_MM = 5.0
#: A direction whose length differs from 1 by more than this is refused, not normalised: it is
#: most likely not a direction at all (a position, or another column).
UNIT_TOLERANCE = 1e-3
#: Smallest eigenvalue of sum(I - e e^T) relative to the largest below which the lines are taken
#: as parallel: their meeting point along the common direction is then undetermined.
_PARALLEL_RATIO = 1e-8


@dataclass(frozen=True)
class BeamMeeting:
    """Where the beams through known points meet, with its uncertainty and each line's miss.

    Parameters
    ----------
    position : numpy.ndarray, shape (3,)
        The least-squares meeting point of the lines, in the structure frame (mm).
    covariance : numpy.ndarray, shape (3, 3)
        Its covariance (mm^2), ``sigma^2 (sum_i (I - e_i e_i^T))^-1``.
    miss_mm : numpy.ndarray, shape (n,)
        Each line's perpendicular distance from ``position`` (mm).
    ranges_mm : numpy.ndarray, shape (n,)
        Each point's distance to the head along its beam (mm); all positive.
    point_ids : list of str
        The points' ids, in the order given.
    sigma_mm : float
        The lines' scatter used for ``covariance`` (mm per line and axis).
    sigma_source : {"given", "residuals"}
        Whether ``sigma_mm`` was given or estimated from the misses with ``2 n - 3`` degrees of freedom.
    max_miss_mm : float
        The tolerance that ``over_tolerance`` applies.
    used : numpy.ndarray of bool, shape (n,)
        The beams that ``position`` rests on: a beam that missed the meeting point of the
        others by more than ``max_miss_mm`` was left out (while more than 3 remained).
    """

    position: np.ndarray
    covariance: np.ndarray
    miss_mm: np.ndarray
    ranges_mm: np.ndarray
    point_ids: list = field(repr=False)
    sigma_mm: float
    sigma_source: str
    max_miss_mm: float
    used: np.ndarray = field(repr=False, default=None)

    @property
    def std_mm(self) -> np.ndarray:
        """1-sigma of each coordinate of ``position`` (mm), shape (3,)."""
        return np.sqrt(np.diag(self.covariance))

    @property
    def over_tolerance(self) -> list:
        """Ids of the points whose line misses the meeting point by more than ``max_miss_mm``."""
        return [pid for pid, m in zip(self.point_ids, self.miss_mm) if m > self.max_miss_mm]

    def summary(self) -> str:
        """One line: the position, its 1-sigma, the largest miss and the lines over tolerance.

        Returns
        -------
        str
            The line, as ``sldv campaign import`` prints it.

        Examples
        --------
        >>> import numpy as np
        >>> head = np.array([0.0, 0.0, 1000.0])
        >>> pts = np.array([[0.0, 0, 0], [300, 0, 0], [0, 300, 0], [300, 300, 0], [150, 150, 10]])
        >>> aim = np.tile(head, (5, 1))
        >>> aim[4, 0] += 12  # point E's beam was aimed 12 mm beside the head
        >>> e = (aim - pts) / np.linalg.norm(aim - pts, axis=1)[:, None]
        >>> print(meet_beams(pts, e, point_ids=list("ABCDE")).summary())  # doctest: +NORMALIZE_WHITESPACE
        head at (0.0, 0.0, 1000.0) mm, 1-sigma (0.0, 0.0, 0.0) mm from 4 of 5 beams; largest miss
        11.89 mm (point E), tolerance 5 mm; over it: point E (sigma 2.2e-13 mm estimated from the misses)
        """
        worst = int(np.argmax(self.miss_mm))
        n, n_used = len(self.point_ids), int(np.count_nonzero(self.used))
        beams = f"{n} beams" if n_used == n else f"{n_used} of {n} beams"
        line = (
            "head at ({:.1f}, {:.1f}, {:.1f}) mm, 1-sigma ({:.1f}, {:.1f}, {:.1f}) mm from {}; ".format(
                *(np.round(self.position, 1) + 0.0), *self.std_mm, beams
            )
            + f"largest miss {self.miss_mm[worst]:.2f} mm (point {self.point_ids[worst]}), "
            + (f"tolerance {self.max_miss_mm:g} mm" if np.isfinite(self.max_miss_mm) else "no tolerance")
        )
        bad = self.over_tolerance
        if bad:
            shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
            line += f"; over it: point{'s' if len(bad) > 1 else ''} {shown}"
        if self.sigma_source == "residuals":
            line += f" (sigma {self.sigma_mm:.2g} mm estimated from the misses)"
        return line


def _point_ids(point_ids: Sequence[object] | None, n: int) -> list:
    if point_ids is None:
        return [str(i + 1) for i in range(n)]
    ids = [str(p) for p in point_ids]
    if len(ids) != n:
        raise ShapeMismatchError(f"point_ids has {len(ids)} entries for {n} beams")
    seen: set = set()
    dup = [p for p in ids if p in seen or seen.add(p)]
    if dup:
        raise InputError(f"point {dup[0]} has more than one beam; a head's beams need one row per point")
    return ids


def meet_beams(
    points: ArrayLike,
    directions: ArrayLike,
    *,
    point_ids: Sequence[object] | None = None,
    sigma_mm: float | None = None,
    max_miss_mm: float | None = DEFAULT_MAX_MISS_MM,
) -> BeamMeeting:
    """Estimate a head's position as the least-squares meeting point of its beams.

    Each beam is the line ``x_i + t e_i`` through a known point ``x_i`` along its unit
    direction ``e_i``, pointing from the point toward the head. The meeting point
    minimises the sum of squared perpendicular distances over the beams that agree,
    ``sum_i |(I - e_i e_i^T)(h - x_i)|^2``, which has the closed form
    ``h = A^-1 sum_i (I - e_i e_i^T) x_i`` with ``A = sum_i (I - e_i e_i^T)``. A beam that misses
    the meeting point of the others by more than ``max_miss_mm`` is left out of it, one at a
    time, the worst first, while more than 3 remain; its miss is then measured from the
    meeting point of the others, and it is named in ``over_tolerance``.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        The known points the beams pass through, in the structure frame (mm).
    directions : array_like, shape (n, 3)
        Unit beam directions from each point toward the head, in the same frame.
    point_ids : sequence, optional
        The points' ids, used in messages and ``over_tolerance`` (default: 1-based numbers).
    sigma_mm : float, optional
        Scatter of a line's position across the beam, per axis (mm). Default: estimated from
        the misses of the beams used, ``sqrt(sum miss^2 / (2 n - 3))``.
    max_miss_mm : float or None, default 5.0
        Beams that miss the meeting point by more than this are named and left out of it.
        None keeps every beam (plain least squares) and names none.

    Returns
    -------
    BeamMeeting
        The position, its covariance, each line's miss and range.

    Raises
    ------
    InputError
        Fewer than 2 beams; a direction that is not a unit vector; a direction that
        points away from the head (its point would lie beyond the head), named by point.
    DegenerateGeometryError
        The beams are parallel, so where they meet along them is undetermined.

    Examples
    --------
    >>> import numpy as np
    >>> head = np.array([200.0, -300.0, 1500.0])
    >>> pts = np.array([[0.0, 0, 0], [400, 0, 0], [0, 300, 0], [400, 300, 20]])
    >>> e = (head - pts) / np.linalg.norm(head - pts, axis=1)[:, None]
    >>> m = meet_beams(pts, e, point_ids=["A", "B", "C", "D"], sigma_mm=1.0)
    >>> np.round(m.position, 6).tolist()
    [200.0, -300.0, 1500.0]
    >>> m.over_tolerance
    []
    """
    x = as_points(points, "points")
    e = as_points(directions, "directions")
    n = same_length(points=x, directions=e)
    ids = _point_ids(point_ids, n)
    if n < 2:
        raise InputError(f"meeting point of the beams needs at least 2 beams; got {n}")
    tol = np.inf if max_miss_mm is None else non_negative(max_miss_mm, "max_miss_mm")
    norms = np.linalg.norm(e, axis=1)
    off = np.flatnonzero(np.abs(norms - 1.0) > UNIT_TOLERANCE)
    if off.size:
        i = int(off[0])
        raise InputError(
            f"direction of point {ids[i]} is not a unit vector (length {norms[i]:.6g})"
            + (f", and {off.size - 1} more" if off.size > 1 else "")
        )
    e = e / norms[:, None]  # within UNIT_TOLERANCE of 1: remove the rounding of the file
    proj = np.eye(3)[None, :, :] - e[:, :, None] * e[:, None, :]  # (n, 3, 3): I - e e^T
    px = np.einsum("nij,nj->ni", proj, x)
    # One beam recorded beside the head pulls a plain least-squares point toward itself, so that
    # good beams seem to miss too. Each round drops the beam that misses most the point where
    # the others meet, while that miss is over the tolerance and more than 3 beams are left.
    used = np.ones(n, dtype=bool)
    while True:
        A, b = proj[used].sum(axis=0), px[used].sum(axis=0)
        eig = np.linalg.eigvalsh(A)
        if eig[0] <= _PARALLEL_RATIO * eig[-1]:
            raise DegenerateGeometryError(
                f"the {int(used.sum())} beams are parallel, so where they meet along them is undetermined; "
                "beams through points spread across the structure are needed"
            )
        if used.sum() <= 3:
            break
        idx = np.flatnonzero(used)
        others = [np.linalg.solve(A - proj[i], b - px[i]) for i in idx]
        loo = np.array([np.linalg.norm(proj[i] @ (h_i - x[i])) for i, h_i in zip(idx, others)])
        worst = int(np.argmax(loo))
        if loo[worst] <= tol:
            break
        used[idx[worst]] = False
    h = np.linalg.solve(A, b)
    d = h - x
    ranges = np.einsum("ij,ij->i", d, e)  # along each beam, toward the head
    behind = np.flatnonzero(ranges <= 0.0)
    if behind.size:
        i = int(behind[0])
        raise InputError(
            f"direction of point {ids[i]} points away from the head: the beams meet "
            f"{-ranges[i]:.1f} mm behind that point"
            + (f" (and {behind.size - 1} more points)" if behind.size > 1 else "")
            + "; e must point from the point toward the head"
        )
    miss = np.linalg.norm(np.einsum("nij,nj->ni", proj, d), axis=1)
    if sigma_mm is None:
        dof = 2 * int(used.sum()) - 3  # two residual components per line, three unknowns
        sigma, source = float(np.sqrt(np.sum(miss[used] ** 2) / dof)), "residuals"
    else:
        sigma, source = positive(sigma_mm, "sigma_mm"), "given"
    cov = sigma**2 * np.linalg.inv(A)
    cov = 0.5 * (cov + cov.T)
    return BeamMeeting(
        position=h,
        covariance=cov,
        miss_mm=miss,
        ranges_mm=ranges,
        point_ids=ids,
        sigma_mm=sigma,
        sigma_source=source,
        max_miss_mm=tol,
        used=used,
    )
