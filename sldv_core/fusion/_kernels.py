"""Closed-form 3x3 algebra for fusion, elementwise over points.

A batched SVD or ``numpy.linalg.solve`` on (n, 3, 3) arrays pays LAPACK's
per-matrix overhead; these closed forms are a few dozen elementwise array
operations, so fusing one line costs about as much as one batched solve.
Symmetric matrices are passed as their 6 components (00, 11, 22, 01, 02, 12).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SINGULAR", "gram", "sym3_extreme_eigenvalues", "sym3_inverse", "apply_in_place"]

# lambda_min / lambda_max below this: E is singular (the closed form resolves ~1e-16).
SINGULAR = 1e-13


def gram(rows: np.ndarray, weights: np.ndarray | None) -> tuple:
    """``E^T W E`` from rows (h, 3, p) and weights (h, p) or None: its 6 components (00, 11, 22, 01, 02, 12)."""
    wr = rows if weights is None else rows * weights[:, None, :]
    return tuple((wr[:, i] * rows[:, j]).sum(axis=0) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)))


def sym3_extreme_eigenvalues(m: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest eigenvalue of symmetric 3x3 matrices (components as from :func:`gram`).

    The trigonometric closed form (Smith 1961).
    """
    a00, a11, a22, a01, a02, a12 = m
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    safe = np.where(p > 0, p, 1.0)
    det_b = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    r = np.clip(det_b / (2.0 * safe**3), -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    hi = q + 2.0 * p * np.cos(phi)
    lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return np.maximum(lo, 0.0), hi


def sym3_inverse(m: tuple, keep: np.ndarray) -> tuple:
    """Inverse of symmetric 3x3 matrices by cofactors (well conditioned where ``keep``; 0 elsewhere)."""
    a00, a11, a22, a01, a02, a12 = m
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    scale = np.where(keep, 1.0 / np.where(keep, det, 1.0), 0.0)
    return (
        c00 * scale,
        (a00 * a22 - a02 * a02) * scale,
        (a00 * a11 - a01 * a01) * scale,
        c01 * scale,
        c02 * scale,
        (a01 * a02 - a00 * a12) * scale,
    )


IN_PLACE_CHUNK_BYTES = 4 << 20  # readings copied at a time by apply_in_place


def apply_in_place(estimator: np.ndarray, measured: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``estimator @ y`` per point, written over the readings' first 3 heads; returns that view (p, 3, b).

    ``estimator`` (p, 3, h) real, ``measured`` (p, h) bool (readings of unmeasured heads count as 0),
    ``y`` (p, h, b) writeable complex128 with h >= 3 and a contiguous last axis. The points go a
    few MB at a time through one small copy, so no second block-sized array is made: a streamed
    fusion keeps one array per block, whose result a background write can read while the next
    block goes into another.
    """
    p, h, b = y.shape
    pairs_all = y.view(np.float64)  # (p, h, 2b): a real product over (re, im) pairs, no complex upcast
    step = max(1, IN_PLACE_CHUNK_BYTES // max(1, h * b * 16))
    all_measured = bool(measured.all())
    for a in range(0, p, step):
        z = min(a + step, p)
        tmp = np.array(y[a:z])
        if not all_measured:
            tmp[~measured[a:z]] = 0
        np.matmul(estimator[a:z], tmp.view(np.float64), out=pairs_all[a:z, :3])
    return y[:, :3]
