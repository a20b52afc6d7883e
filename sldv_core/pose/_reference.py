"""The two published pose methods, as docs/models.md restates them (section 2).

They are kept faithful, not improved, so that their printed tables reproduce
and so that the ml method can be compared against them.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..exceptions import ConvergenceError
from ._scanner import Scanner


def _pair_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, 1)


def ranges_from_distances(
    scanner: Scanner, points: np.ndarray, inputs: np.ndarray, initial_ranges: np.ndarray, *, positive: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Ranges minimising the pairwise-distance mismatch; returns (ranges, head-frame points)."""
    s, u = scanner.unchecked_rays(inputs)
    i, j = _pair_index(len(points))
    d_struct = np.linalg.norm(points[i] - points[j], axis=1)

    def heads(L):
        return s + L[:, None] * u

    def fun(L):
        q = heads(L)
        return d_struct - np.linalg.norm(q[i] - q[j], axis=1)

    def jac(L):
        q = heads(L)
        diff = q[i] - q[j]
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-300)
        J = np.zeros((len(i), len(L)))
        rows = np.arange(len(i))
        J[rows, i] = -np.einsum("ij,ij->i", diff, u[i]) / dist
        J[rows, j] = np.einsum("ij,ij->i", diff, u[j]) / dist
        return J

    L0 = np.asarray(initial_ranges, dtype=float)
    if positive:
        sol = least_squares(
            fun,
            np.maximum(L0, 1e-6),
            jac=jac,
            bounds=(0.0, np.inf),
            method="trf",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=2000,
        )
    else:
        sol = least_squares(
            fun, L0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000 * (len(L0) + 1)
        )
    if not np.all(np.isfinite(sol.x)) or sol.status <= 0:
        raise ConvergenceError(f"range estimation from pairwise distances did not converge: {sol.message}")
    return sol.x, heads(sol.x)


def kabsch(head_points: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """chen-zhu-2016 step 2-3: R = V diag(1, 1, det(V U^T)) U^T from A = Y X^T."""
    mh, ms = head_points.mean(axis=0), points.mean(axis=0)
    Y = (head_points - mh).T
    X = (points - ms).T
    U, _, Vt = np.linalg.svd(Y @ X.T)
    V = Vt.T
    D = np.diag([1.0, 1.0, np.linalg.det(V @ U.T)])
    R = V @ D @ U.T
    return R, ms - R @ mh


def zeng_rotation(head_points: np.ndarray, points: np.ndarray) -> np.ndarray:
    """zeng-1996 step 2: rotation from the equivalent axis and the mean angle."""
    dL = head_points - head_points.mean(axis=0)
    dS = points - points.mean(axis=0)
    nL = np.linalg.norm(dL, axis=1)
    nS = np.linalg.norm(dS, axis=1)
    # a target at the centroid has no direction: its "unit vector" would be rounding noise
    keep = (nL > 1e-9 * nL.max()) & (nS > 1e-9 * nS.max())
    uL, uS = dL[keep] / nL[keep, None], dS[keep] / nS[keep, None]
    # k is perpendicular to every unit(d_S) - unit(d_L): the least singular vector.
    _, _, Vt = np.linalg.svd(uS - uL)
    k = Vt[-1]
    cos_tp = np.clip(np.einsum("ij,ij->i", uS, uL), -1.0, 1.0)
    cos_phi = uL @ k
    sin2_phi = 1.0 - cos_phi**2
    # targets on the axis carry no information about the angle
    ok = sin2_phi > 1e-9
    cos_t = np.clip(1.0 - (1.0 - cos_tp[ok]) / sin2_phi[ok], -1.0, 1.0)
    theta = float(np.mean(np.arccos(cos_t))) if ok.any() else 0.0
    best, best_err = None, np.inf
    for sign in (1.0, -1.0):
        R = Rotation.from_rotvec(sign * theta * k).as_matrix()
        err = float(np.sum((dL @ R.T - dS) ** 2))
        if err < best_err:
            best, best_err = R, err
    return best


def reference_pose(
    method: str, scanner: Scanner, points: np.ndarray, inputs: np.ndarray, initial_ranges: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Returns (R, T, ranges, head_points) of a reference method."""
    if method == "zeng-1996":
        L, q = ranges_from_distances(scanner, points, inputs, initial_ranges, positive=True)
        R = zeng_rotation(q, points)
        T = points.mean(axis=0) - R @ q.mean(axis=0)
    else:
        L, q = ranges_from_distances(scanner, points, inputs, initial_ranges, positive=False)
        R, T = kabsch(q, points)
    return R, T, L, q
