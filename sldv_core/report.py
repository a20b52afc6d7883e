"""Checks of a campaign's results against known truth, and their text report.

Used by ``sldv demo`` and by tests: pose errors relative to a true pose (with
the Mahalanobis distance under the estimate's covariance), the coverage of
fused-velocity uncertainty ellipsoids, and plain-text tables.
"""

from __future__ import annotations

import numpy as np
from scipy import special

from .pose import Pose

__all__ = ["pose_error", "ellipsoid_inside", "pose_table", "fusion_summary"]


def pose_error(estimate: Pose, truth: Pose) -> dict:
    """Rotation and translation error of an estimated pose.

    Returns ``rotation_deg`` (angle of ``R_true R_est^T``), ``translation_mm``
    (``|T_est - T_true|``), ``delta`` (6,) = (w rad, dT mm) with
    ``R_true = exp([w]x) R_est`` and ``dT = T_true - T_est`` (the convention of
    :attr:`Pose.covariance`), and ``mahalanobis`` = ``sqrt(delta^T C^-1 delta)``
    (NaN without a covariance).

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> est = Pose(Rotation.identity(), [0, 0, 0.0], covariance=np.diag([1e-6] * 3 + [1.0] * 3))
    >>> err = pose_error(est, Pose(Rotation.from_rotvec([0, 0, 1e-3]), [0, 2.0, 0]))
    >>> round(err["translation_mm"], 6), round(err["mahalanobis"], 6)
    (2.0, 2.236068)
    """
    w = (truth.rotation * estimate.rotation.inv()).as_rotvec()
    dt = np.asarray(truth.translation, float) - np.asarray(estimate.translation, float)
    delta = np.concatenate([w, dt])
    maha = float("nan")
    if estimate.covariance is not None:
        try:
            maha = float(np.sqrt(delta @ np.linalg.solve(estimate.covariance, delta)))
        except np.linalg.LinAlgError:
            pass
    return {"rotation_deg": float(np.degrees(np.linalg.norm(w))), "translation_mm": float(np.linalg.norm(dt)),
            "delta": delta, "mahalanobis": maha}


def ellipsoid_inside(estimate, truth, covariance, *, level: float = 0.95) -> np.ndarray:
    """Whether each truth lies inside the estimate's ``level`` ellipsoid (chi-square, 3 dof).

    Parameters
    ----------
    estimate, truth : array_like, shape (n, 3), real
    covariance : array_like, shape (n, 3, 3)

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


def pose_table(rows) -> str:
    """Text table of per-placement poses; ``rows`` are dicts from :func:`placement_row`."""
    head = (f"{'placement':<9} {'targets':>7} {'rms res V':>9}  {'T x':>9} {'T y':>9} {'T z':>9}  "
            f"{'T std (x,y,z) mm':>18}  {'R std deg':>9}  {'|dT| mm':>7} {'dR deg':>7} {'Mahal.':>6}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['placement']:<9} {r['targets']:>7d} {r['rms']:9.2e}  {r['T'][0]:9.2f} {r['T'][1]:9.2f} "
            f"{r['T'][2]:9.2f}  {r['T_std'][0]:5.2f},{r['T_std'][1]:5.2f},{r['T_std'][2]:5.2f}  "
            f"{r['rot_std_deg']:9.4f}  {r['dT']:7.3f} {r['dR']:7.4f} {r['maha']:6.2f}")
    return "\n".join(lines)


def placement_row(placement_id: str, result, truth: Pose | None) -> dict:
    """One row of :func:`pose_table` from a PoseResult and the true pose (or None)."""
    std = result.std if result.std is not None else np.full(6, np.nan)
    err = pose_error(result.pose, truth) if truth is not None else {"translation_mm": np.nan,
                                                                     "rotation_deg": np.nan, "mahalanobis": np.nan}
    return {"placement": placement_id, "targets": int((~result.outlier).sum()), "rms": result.rms_residual_input,
            "T": result.translation, "T_std": std[3:], "rot_std_deg": float(np.degrees(np.linalg.norm(std[:3]))),
            "dT": err["translation_mm"], "dR": err["rotation_deg"], "maha": err["mahalanobis"]}


def fusion_summary(fusion, truth=None, *, point_ids=None, level: float = 0.95) -> tuple[str, dict]:
    """Text lines on a single-line fusion result (conditioning, error vs truth, ellipsoid coverage).

    ``fusion`` is a :class:`~sldv_core.fusion.FusionResult` with ``velocity``
    of shape (n, 3) (complex); ``truth`` (n, 3) complex or None. Returns the text and
    the numbers. ``point_ids`` name the points in the list of those not fused.
    """
    vel = None if fusion.velocity is None else (fusion.velocity if fusion.velocity.ndim == 2
                                                 else fusion.velocity[:, :, 0])
    ok = fusion.fused
    n = len(ok)
    cond = fusion.condition[ok]
    stats_: dict = {"n_points": n, "n_fused": int(ok.sum())}
    need = getattr(fusion, "min_heads", 3)
    lines = [f"fused: {int(ok.sum())} of {n} points (need {need} heads, condition number <= {fusion.max_condition:g})"]
    if cond.size:
        lines.append(f"condition number of E: min {cond.min():.3g}, median {np.median(cond):.3g}, "
                     f"max {cond.max():.3g}")
        stats_.update(cond_min=float(cond.min()), cond_median=float(np.median(cond)), cond_max=float(cond.max()))
    bad = [(i, r) for i, r in enumerate(fusion.reason) if r]
    for i, r in bad[:5]:
        name = f"point {point_ids[i]!r}" if point_ids is not None else f"point #{i}"
        lines.append(f"  not fused: {name}: {r}")
    if len(bad) > 5:
        lines.append(f"  ... and {len(bad) - 5} more not fused")
    if fusion.covariance is not None and ok.any():
        sd = np.sqrt(np.einsum("pii->pi", fusion.covariance[ok]))
        lines.append("1-sigma uncertainty (real part), median over points: "
                     f"x {np.median(sd[:, 0]):.3g}, y {np.median(sd[:, 1]):.3g}, z {np.median(sd[:, 2]):.3g} mm/s")
    if truth is not None and vel is not None and ok.any():
        t = np.asarray(truth)[ok]
        d = vel[ok] - t
        err = np.sqrt((np.abs(d) ** 2).sum(axis=1))
        ref = float(np.sqrt((np.abs(t) ** 2).sum(axis=1).mean()))
        rms = float(np.sqrt((err**2).mean()))
        comp = np.sqrt((np.abs(d) ** 2).mean(axis=0))
        lines.append(f"fused ODS error vs truth: rms |dv| {rms:.3g} mm/s ({100 * rms / ref:.3g} % of rms |v| "
                     f"{ref:.4g} mm/s), max {err.max():.3g} mm/s")
        lines.append(f"  rms error per component: x {comp[0]:.3g}, y {comp[1]:.3g}, z {comp[2]:.3g} mm/s")
        stats_.update(rms_error=rms, max_error=float(err.max()), rms_truth=ref, rms_error_xyz=comp.tolist())
        if fusion.covariance is not None:
            parts = [("real", vel.real, np.asarray(truth).real, fusion.covariance)]
            if fusion.covariance_imag is not None:
                parts.append(("imaginary", vel.imag, np.asarray(truth).imag, fusion.covariance_imag))
            for name, est, tru, cov in parts:
                inside = ellipsoid_inside(est[ok], tru[ok], cov[ok], level=level)
                k = int(inside.sum())
                lines.append(f"truth within its {100 * level:g} % ellipsoid ({name} part): {k} of {int(ok.sum())} "
                             f"points ({100 * k / ok.sum():.1f} %)")
                stats_[f"inside_{name}"] = k
    return "\n".join(lines), stats_
