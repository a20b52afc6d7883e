"""Checks of estimated poses against known truth, and their text table.

Used by ``sldv demo``, ``sldv report`` and tests: pose errors relative to a true pose (with the
Mahalanobis distance under the estimate's covariance), and a plain-text table of placements.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ._pose import Pose, PoseResult

__all__ = ["pose_error", "pose_table", "placement_row"]


def pose_error(estimate: Pose, truth: Pose) -> dict:
    """Measure the rotation and translation error of an estimated pose against the truth.

    Parameters
    ----------
    estimate : Pose
        The estimated pose, with its covariance if any.
    truth : Pose
        The true pose (a simulation's, or a reference measurement).

    Returns
    -------
    dict
        ``rotation_deg`` (angle of ``R_true R_est^T``), ``translation_mm``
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
    return {
        "rotation_deg": float(np.degrees(np.linalg.norm(w))),
        "translation_mm": float(np.linalg.norm(dt)),
        "delta": delta,
        "mahalanobis": maha,
    }


def pose_table(rows: Iterable[dict]) -> str:
    """Lay out per-placement poses as a text table.

    Parameters
    ----------
    rows : iterable of dict
        One dict per placement, from :func:`placement_row`.

    Returns
    -------
    str
        A header, a rule, and one line per placement: targets kept, rms residual, T and its
        standard deviations, the rotation's. The error columns (|dT| mm, dR deg, Mahal.) are
        shown only when some row has a true pose to compare with.
    """
    rows = list(rows)
    truth = any(np.isfinite(r["dT"]) for r in rows)
    head = (
        f"{'placement':<9} {'targets':>7} {'rms res V':>9}  {'T x':>9} {'T y':>9} {'T z':>9}  "
        f"{'T std (x,y,z) mm':>18}  {'R std deg':>9}"
        + (f"  {'|dT| mm':>7} {'dR deg':>7} {'Mahal.':>6}" if truth else "")
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['placement']:<9} {r['targets']:>7d} {r['rms']:9.2e}  {r['T'][0]:9.2f} {r['T'][1]:9.2f} "
            f"{r['T'][2]:9.2f}  {r['T_std'][0]:5.2f},{r['T_std'][1]:5.2f},{r['T_std'][2]:5.2f}  "
            f"{r['rot_std_deg']:9.4f}" + (f"  {r['dT']:7.3f} {r['dR']:7.4f} {r['maha']:6.2f}" if truth else "")
        )
    return "\n".join(lines)


def placement_row(placement_id: str, result: PoseResult, truth: Pose | None) -> dict:
    """Make one row of :func:`pose_table`.

    Parameters
    ----------
    placement_id : str
        The placement's id, shown in the first column.
    result : PoseResult
        The placement's estimated pose.
    truth : Pose or None
        The true pose, to show the errors against; None when unknown.

    Returns
    -------
    dict
        ``placement``, ``targets`` (kept), ``rms``, ``T``, ``T_std``, ``rot_std_deg``, and the
        errors ``dT`` (mm), ``dR`` (deg), ``maha`` (NaN without a truth).
    """
    std = result.std if result.std is not None else np.full(6, np.nan)
    err = (
        pose_error(result.pose, truth)
        if truth is not None
        else {"translation_mm": np.nan, "rotation_deg": np.nan, "mahalanobis": np.nan}
    )
    return {
        "placement": placement_id,
        "targets": int((~result.outlier).sum()),
        "rms": result.rms_residual_input,
        "T": result.translation,
        "T_std": std[3:],
        "rot_std_deg": float(np.degrees(np.linalg.norm(std[:3]))),
        "dT": err["translation_mm"],
        "dR": err["rotation_deg"],
        "maha": err["mahalanobis"],
    }
