"""A placement plan: the heads chosen, with their coverage, conditioning and predicted uncertainty."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..pose import Pose

__all__ = ["PlacementPlan", "HeadPlan", "describe_position", "OBJECTIVE"]


OBJECTIVE = (
    "maximise the points covered (seen by >= 3 heads inside the scanner's limits, unhidden, within "
    "the incidence limit, condition <= max_condition); then minimise the mean predicted 1-sigma of "
    "the fused velocity over the covered points"
)


@dataclass(frozen=True)
class HeadPlan:
    """One planned (or fixed) placement.

    Parameters
    ----------
    label : str
        ``H1``, ``H2``... for planned heads, the placement id for fixed ones.
    position_mm, aim_mm : ndarray, shape (3,)
        Where the head stands (its frame origin) and where its zero-input beam points.
    pose : Pose
        Planned pose (head to structure), with the predicted covariance (or None).
    existing : bool
        A fixed placement given to the planner.
    targets : list of str
        Registration targets the head sees (used for the predicted pose covariance).
    input_range : ndarray, shape (2, 2)
        ``[[x_min, x_max], [y_min, y_max]]`` of the inputs needed for its points and targets.
    n_points_seen : int
        Measurement points the head sees.
    """

    label: str
    position_mm: np.ndarray
    aim_mm: np.ndarray
    pose: Pose
    existing: bool
    targets: list
    input_range: np.ndarray
    n_points_seen: int

    @property
    def pose_covariance(self) -> np.ndarray | None:
        """Predicted 6x6 pose covariance (rotation vector, rad; translation, mm), or None."""
        return self.pose.covariance

    @property
    def pose_std(self) -> np.ndarray | None:
        """Standard deviations of (rotation vector, rad; translation, mm), shape (6,), or None."""
        c = self.pose.covariance
        return None if c is None else np.sqrt(np.diag(c))


@dataclass
class PlacementPlan:
    """The planned placements and what they predict, per head and per point.

    Parameters
    ----------
    heads : list of HeadPlan
        The placements, fixed ones first.
    points : ndarray, shape (n, 3)
        The measurement points, mm.
    seen : ndarray of bool, shape (n, n_heads)
        Head k measures point i (inside limits, unhidden, within the incidence limit).
    incidence_deg : ndarray, shape (n, n_heads)
        Angle between each head's beam and the point's normal, degrees.
    condition : ndarray, shape (n,)
        Condition number of ``E`` from the heads that see the point (inf: fewer than 3).
    covered : ndarray of bool, shape (n,)
        Seen by >= 3 heads with condition <= ``max_condition``.
    covariance : ndarray, shape (n, 3, 3)
        Predicted covariance of the fused velocity (each of the real and the imaginary part), NaN if not covered.
    sigma_mm_s : ndarray, shape (n,)
        ``sqrt(trace(covariance) / 3)``: predicted 1-sigma per component.
    coverage : float
        Share of the points covered.
    condition_median, condition_max : float
        Over the covered points (NaN when none is).
    structure_bounds : ndarray, shape (2, 3)
        Bounding box of the structure (or of the points), mm.
    max_incidence_deg : float
        The incidence limit the plan was made with, degrees.
    objective : str
        The objective, in words.
    diagnostics : dict
        Candidates, evaluations, starts, engine, seconds.
    """

    heads: list
    points: np.ndarray
    seen: np.ndarray
    incidence_deg: np.ndarray
    condition: np.ndarray
    covered: np.ndarray
    covariance: np.ndarray
    sigma_mm_s: np.ndarray
    coverage: float
    condition_median: float
    condition_max: float
    structure_bounds: np.ndarray
    max_incidence_deg: float
    objective: str = OBJECTIVE
    diagnostics: dict = field(default_factory=dict)

    @property
    def poses(self) -> list:
        """The planned poses, in head order (what :meth:`SimulatedRig.with_heads` takes)."""
        return [h.pose for h in self.heads]

    @property
    def sigma_median(self) -> float:
        """Median predicted 1-sigma of the fused velocity over the covered points, mm/s (NaN when none is)."""
        s = self.sigma_mm_s[self.covered]
        return float(np.median(s)) if len(s) else math.nan

    def describe(self) -> list[str]:
        """Say where each head stands, in plain words, relative to the structure's bounding box.

        Returns
        -------
        list of str
            One line per head, ``"H1: 1.2 m in front of the +Y face, ..."``.
        """
        return [f"{h.label}: {describe_position(h.position_mm, self.structure_bounds)}" for h in self.heads]

    def to_dict(self) -> dict:
        """Describe the plan as a JSON-ready dict (what ``sldv plan --format json`` prints).

        Returns
        -------
        dict
            The heads, the coverage and conditioning, per-point figures and the diagnostics.
        """

        def num(x):
            return None if not np.isfinite(x) else float(x)

        return {
            "heads": [
                {
                    "label": h.label,
                    "position_mm": h.position_mm.tolist(),
                    "aim_mm": h.aim_mm.tolist(),
                    "existing": h.existing,
                    "targets": list(h.targets),
                    "input_range": h.input_range.tolist(),
                    "points_seen": h.n_points_seen,
                    "pose_std": None if h.pose_std is None else h.pose_std.tolist(),
                    "quaternion_xyzw": h.pose.rotation.as_quat().tolist(),
                    "where": describe_position(h.position_mm, self.structure_bounds),
                }
                for h in self.heads
            ],
            "coverage": float(self.coverage),
            "points_covered": int(self.covered.sum()),
            "points": int(len(self.points)),
            "condition_median": num(self.condition_median),
            "condition_max": num(self.condition_max),
            "sigma_median_mm_s": num(self.sigma_median),
            "sigma_max_mm_s": num(np.nanmax(self.sigma_mm_s)) if self.covered.any() else None,
            "max_incidence_deg": self.max_incidence_deg,
            "objective": self.objective,
            "per_point": {
                "heads_seen": self.seen.sum(axis=1).tolist(),
                "condition": [num(c) for c in self.condition],
                "sigma_mm_s": [num(s) for s in self.sigma_mm_s],
            },
            "diagnostics": {
                k: (float(x) if isinstance(x, (float, np.floating)) else x) for k, x in self.diagnostics.items()
            },
        }

    def summary(self) -> str:
        """Print-ready text: a table of the heads, the coverage and conditioning, and where to put each tripod.

        Returns
        -------
        str
            Several lines, no trailing newline.
        """
        lines = [
            f"placement plan: {len(self.heads)} heads, {int(self.covered.sum())}/{len(self.points)} points "
            f"covered ({100 * self.coverage:.1f} %), condition median {self.condition_median:.3f}, "
            f"worst {self.condition_max:.3f}; predicted fused 1-sigma median {self.sigma_median:.4g} mm/s",
            f"{'head':<5} {'x mm':>9} {'y mm':>9} {'z mm':>9} {'standoff':>9} {'points':>7} {'targets':>7} "
            f"{'inputs X':>17} {'inputs Y':>17}",
        ]
        for h in self.heads:
            r = h.input_range
            lines.append(
                f"{h.label + ('*' if h.existing else ''):<5} {h.position_mm[0]:9.1f} {h.position_mm[1]:9.1f} "
                f"{h.position_mm[2]:9.1f} {np.linalg.norm(h.position_mm - h.aim_mm):9.1f} "
                f"{h.n_points_seen:7d} {len(h.targets):7d} "
                f"{f'[{r[0, 0]:.2f}, {r[0, 1]:.2f}]':>17} {f'[{r[1, 0]:.2f}, {r[1, 1]:.2f}]':>17}"
            )
        if any(h.existing for h in self.heads):
            lines.append("(* fixed placement given to the planner)")
        lines += self.describe()
        lost = np.flatnonzero(~self.covered)
        if len(lost):
            lines.append(f"not covered: {len(lost)} points (first: {', '.join(str(i) for i in lost[:8])})")
        d = self.diagnostics
        if d:
            lines.append(
                f"search: {d.get('candidates', 0)} candidate positions ({d.get('feasible', 0)} usable), "
                f"{d.get('evaluated', 0)} head evaluations, {d.get('seconds', 0.0):.2f} s, "
                f"ray casting {d.get('engine', '?')}"
            )
        return "\n".join(lines)


def describe_position(position: ArrayLike, bounds: ArrayLike) -> str:
    """Say where a position is, in words, relative to a bounding box (z up; "left" as seen from the position).

    Parameters
    ----------
    position : array_like, shape (3,)
        The position, mm.
    bounds : array_like, shape (2, 3)
        ``[[x0, y0, z0], [x1, y1, z1]]`` of the box, mm.

    Returns
    -------
    str
        The nearest side face and the distance to it, the height, and the offset from the centre line.

    Examples
    --------
    >>> describe_position([150.0, 1400.0, 900.0], [[0, 0, -5.0], [300, 200, 0]])
    '1.2 m in front of the +Y face, 0.9 m above the top, in line with the centre'
    >>> describe_position([-800.0, 300.0, -20.0], [[0, 0, -50.0], [300, 200, 0]])
    '0.8 m in front of the -X face, at mid height, 0.2 m left of centre'
    """
    p = v.as_array(position, "position")
    b = v.as_array(bounds, "bounds")
    lo, hi = b[0], b[1]
    c = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo), 1e-9)
    d = p - c
    axis = int(np.argmax(np.abs(d[:2]) / half[:2]))
    sign = 1.0 if d[axis] >= 0 else -1.0
    face = f"{'+' if sign > 0 else '-'}{'XY'[axis]}"
    dist = abs(d[axis]) - half[axis]
    where = [f"{dist / 1000:.1f} m in front of the {face} face" if dist > 0 else f"over the {face} half"]
    if p[2] > hi[2]:
        where.append(f"{(p[2] - hi[2]) / 1000:.1f} m above the top")
    elif p[2] < lo[2]:
        where.append(f"{(lo[2] - p[2]) / 1000:.1f} m below the bottom")
    else:
        where.append("at mid height")
    normal = np.zeros(3)
    normal[axis] = sign
    right = np.cross(-normal, [0.0, 0.0, 1.0])  # looking back at the structure, z up
    off = float(d @ right)
    other = 1 - axis
    if abs(off) < max(0.1 * half[other], 50.0):
        where.append("in line with the centre")
    else:
        where.append(f"{abs(off) / 1000:.1f} m {'right' if off > 0 else 'left'} of centre")
    return ", ".join(where)
