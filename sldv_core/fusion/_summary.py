"""Checks of a fusion against known truth, and their text: conditioning, error and ellipsoid coverage.

Used by ``sldv demo``, ``sldv report`` and tests.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy import special

if TYPE_CHECKING:
    from ._result import FusionResult


def ellipsoid_inside(
    estimate: np.ndarray, truth: np.ndarray, covariance: np.ndarray, *, level: float = 0.95
) -> np.ndarray:
    """Tell whether each truth lies inside the estimate's ``level`` ellipsoid (chi-square, 3 dof).

    Parameters
    ----------
    estimate, truth : array_like, shape (n, 3), real
        The estimates and the true values.
    covariance : array_like, shape (n, 3, 3)
        The covariance of each estimate.
    level : float
        The probability the ellipsoid holds (0.95: 95 %).

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the truth is inside (False where anything is not finite).

    Examples
    --------
    >>> cov = np.broadcast_to(np.eye(3), (2, 3, 3))
    >>> ellipsoid_inside([[0, 0, 0.0], [0, 0, 0]], [[1.0, 1, 1], [3.0, 0, 0]], cov).tolist()
    [True, False]
    """
    d = np.asarray(truth, float) - np.asarray(estimate, float)
    c = np.asarray(covariance, float)
    ok = np.isfinite(d).all(axis=1) & np.isfinite(c).all(axis=(1, 2))
    out = np.zeros(len(d), dtype=bool)
    if ok.any():
        d2 = np.einsum("pi,pi->p", d[ok], np.linalg.solve(c[ok], d[ok][:, :, None])[:, :, 0])
        out[ok] = d2 <= special.chdtri(3, 1.0 - level)  # chi-square quantile, 3 dof
    return out


def fusion_summary(
    fusion: FusionResult, truth: np.ndarray | None = None, *, point_ids: list | None = None, level: float = 0.95
) -> tuple[str, dict]:
    """Describe a fusion result in text lines: conditioning, error against truth, ellipsoid coverage.

    A result of several lines is described by its first line.

    Parameters
    ----------
    fusion : FusionResult
        The result (its ``velocity`` (n, 3) or (n, 3, n_lines)).
    truth : array_like, shape (n, 3), optional
        The true velocity (complex), for the error and the coverage.
    point_ids : list of str, optional
        Names of the points in the list of those not fused.
    level : float
        Probability of the uncertainty ellipsoids whose coverage is counted.

    Returns
    -------
    text : str
        The lines, joined.
    stats : dict
        The numbers behind them (``n_fused``, ``rms_error``...).
    """
    vel = (
        None
        if fusion.velocity is None
        else (fusion.velocity if fusion.velocity.ndim == 2 else fusion.velocity[:, :, 0])
    )
    ok = fusion.fused
    n = len(ok)
    cond = fusion.condition[ok]
    stats_: dict = {"n_points": n, "n_fused": int(ok.sum())}
    need = getattr(fusion, "min_heads", 3)
    lines = [f"fused: {int(ok.sum())} of {n} points (need {need} heads, condition number <= {fusion.max_condition:g})"]
    if cond.size:
        lines.append(f"condition number of E: min {cond.min():.3g}, median {np.median(cond):.3g}, max {cond.max():.3g}")
        stats_.update(cond_min=float(cond.min()), cond_median=float(np.median(cond)), cond_max=float(cond.max()))
    bad = [(i, r) for i, r in enumerate(fusion.reason) if r]
    for i, r in bad[:5]:
        name = f"point {point_ids[i]!r}" if point_ids is not None else f"point #{i}"
        lines.append(f"  not fused: {name}: {r}")
    if len(bad) > 5:
        lines.append(f"  ... and {len(bad) - 5} more not fused")
    if fusion.covariance is not None and ok.any():
        sd = np.sqrt(np.einsum("pii->pi", fusion.covariance[ok]))
        lines.append(
            "1-sigma uncertainty (real part), median over points: "
            f"x {np.median(sd[:, 0]):.3g}, y {np.median(sd[:, 1]):.3g}, z {np.median(sd[:, 2]):.3g} mm/s"
        )
    if truth is not None and vel is not None and ok.any():
        t = np.asarray(truth)[ok]
        d = vel[ok] - t
        err = np.sqrt((np.abs(d) ** 2).sum(axis=1))
        ref = float(np.sqrt((np.abs(t) ** 2).sum(axis=1).mean()))
        rms = float(np.sqrt((err**2).mean()))
        comp = np.sqrt((np.abs(d) ** 2).mean(axis=0))
        lines.append(
            f"fused ODS error vs truth: rms |dv| {rms:.3g} mm/s ({100 * rms / ref:.3g} % of rms |v| "
            f"{ref:.4g} mm/s), max {err.max():.3g} mm/s"
        )
        lines.append(f"  rms error per component: x {comp[0]:.3g}, y {comp[1]:.3g}, z {comp[2]:.3g} mm/s")
        stats_.update(rms_error=rms, max_error=float(err.max()), rms_truth=ref, rms_error_xyz=comp.tolist())
        if fusion.covariance is not None:
            parts = [("real", vel.real, np.asarray(truth).real, fusion.covariance)]
            if fusion.covariance_imag is not None:
                parts.append(("imaginary", vel.imag, np.asarray(truth).imag, fusion.covariance_imag))
            for name, est, tru, cov in parts:
                inside = ellipsoid_inside(est[ok], tru[ok], cov[ok], level=level)
                k = int(inside.sum())
                lines.append(
                    f"truth within its {100 * level:g} % ellipsoid ({name} part): {k} of {int(ok.sum())} "
                    f"points ({100 * k / ok.sum():.1f} %)"
                )
                stats_[f"inside_{name}"] = k
    return "\n".join(lines), stats_
