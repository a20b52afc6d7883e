"""Fusion results as named point arrays, and the ODS displacement for warping.

One naming for both plugins (PyVista and ParaView), so that the same array
means the same thing in either. Velocities are mm/s in the structure frame.
"""

from __future__ import annotations

import math

import numpy as np

from sldv_core import FusionResult, InputError, ShapeMismatchError
from sldv_core.validation import finite, line_index

__all__ = ["fusion_point_arrays", "ods_displacement", "velocity_line", "reason_code", "REASON_CODES", "ARRAY_NAMES"]

#: Integer codes of the ``reason`` point array (why a point was not fused).
REASON_CODES = {
    "fused": 0,
    "too few heads": 1,
    "coplanar directions": 2,
    "ill-conditioned": 3,
    "other": 9,
}

#: What each array of :func:`fusion_point_arrays` holds.
ARRAY_NAMES = {
    "velocity_real": "(n, 3) real part of the fused velocity, mm/s",
    "velocity_imag": "(n, 3) imaginary part (zeros for real data), mm/s",
    "magnitude": "(n,) |v| = sqrt(sum_k |v_k|^2), the amplitude of the velocity vector, mm/s",
    "out_of_plane": "(n,) |n . v|, amplitude along the surface normal, mm/s (with normals)",
    "in_plane": "(n, 3) |v_k - (n . v) n_k| per component, amplitude of the in-plane part, mm/s (with normals)",
    "in_plane_magnitude": "(n,) amplitude of the in-plane part, mm/s (with normals)",
    "uncertainty_95": "(n,) 1.96 x the largest standard deviation of the velocity (real + imaginary "
    "covariance), mm/s; NaN without a covariance or where not fused",
    "condition": "(n,) condition number of the head directions",
    "n_heads": "(n,) heads that measured the point",
    "fused": "(n,) 1 where fused, 0 where not",
    "reason": "(n,) why not fused, see REASON_CODES (0: fused)",
}


def reason_code(text: str) -> int:
    """The :data:`REASON_CODES` value of one ``FusionResult.reason`` string.

    Examples
    --------
    >>> reason_code(""), reason_code("seen by 2 of 3 heads (need 3)")
    (0, 1)
    """
    if not text:
        return REASON_CODES["fused"]
    if text.startswith("seen by"):
        return REASON_CODES["too few heads"]
    if "coplanar" in text:
        return REASON_CODES["coplanar directions"]
    if text.startswith("condition number"):
        return REASON_CODES["ill-conditioned"]
    return REASON_CODES["other"]


def _check(fusion) -> FusionResult:
    if not isinstance(fusion, FusionResult):
        raise InputError(f"expected a sldv_core.FusionResult; got {type(fusion).__name__}")
    return fusion


def velocity_line(fusion: FusionResult, line: int = 0) -> np.ndarray:
    """The (n, 3) velocity of one frequency line (complex or real), NaN where not fused.

    Examples
    --------
    >>> from sldv_core import fuse
    >>> res = fuse(np.eye(3)[None], [[1.0, 2.0, 3.0]])
    >>> velocity_line(res).tolist()
    [[1.0, 2.0, 3.0]]
    """
    vel = _check(fusion).velocity
    k = line_index(line, 1 if vel.ndim == 2 else vel.shape[2])  # not -1: a slip, not "the last line"
    return vel if vel.ndim == 2 else vel[:, :, k]


def fusion_point_arrays(fusion: FusionResult, *, line: int = 0, normals=None) -> dict:
    """Point arrays of one frequency line, named as in :data:`ARRAY_NAMES`.

    Parameters
    ----------
    fusion : sldv_core.FusionResult
    line : int
        Frequency line (0 for a single-line result).
    normals : array_like, shape (n, 3), optional
        Surface normals at the points; adds ``out_of_plane``, ``in_plane``
        and ``in_plane_magnitude``.

    Returns
    -------
    dict of str to ndarray
        Every array has n rows. Not-fused points carry NaN velocities.

    Examples
    --------
    >>> from sldv_core import fuse
    >>> res = fuse(np.eye(3)[None], [[3.0j, 0.0, 4.0]])
    >>> a = fusion_point_arrays(res, normals=[[0, 0, 1]])
    >>> float(a["magnitude"][0]), float(a["out_of_plane"][0]), a["in_plane"][0].tolist()
    (5.0, 4.0, [3.0, 0.0, 0.0])
    """
    vel = velocity_line(fusion, line)
    n = len(vel)
    if np.iscomplexobj(vel) and not np.asarray(fusion.fused).all():
        # NaN in both parts where not fused (a result stored by an older sldv has NaN + 0j there)
        vel = np.where(np.asarray(fusion.fused)[:, None], vel, complex(np.nan, np.nan))
    out = {
        "velocity_real": np.ascontiguousarray(vel.real, dtype=float),
        "velocity_imag": np.ascontiguousarray(vel.imag if np.iscomplexobj(vel) else np.zeros_like(vel), dtype=float),
        "magnitude": np.sqrt((np.abs(vel) ** 2).sum(axis=1)),
    }
    if normals is not None:
        try:
            nrm = np.asarray(normals, dtype=float)
        except (TypeError, ValueError):
            raise InputError("normals must be numeric with shape (n, 3)") from None
        if nrm.shape != (n, 3):
            raise ShapeMismatchError(f"normals must have shape ({n}, 3); got {nrm.shape}")
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = nrm / np.where(length > 0, length, np.nan)
        along = np.einsum("pi,pi->p", nrm, vel)
        in_plane = vel - nrm * along[:, None]
        out["out_of_plane"] = np.abs(along)
        out["in_plane"] = np.abs(in_plane)
        out["in_plane_magnitude"] = np.sqrt((np.abs(in_plane) ** 2).sum(axis=1))
    u95 = np.full(n, np.nan)
    if fusion.covariance is not None:
        c_re, c_im = fusion.line_covariance(line if fusion.velocity.ndim == 3 else 0)
        c = c_re if c_im is None else c_re + c_im
        ok = np.isfinite(c).all(axis=(1, 2))
        if ok.any():
            u95[ok] = 1.96 * np.sqrt(np.clip(np.linalg.eigvalsh(c[ok])[:, -1], 0.0, None))
    out["uncertainty_95"] = u95
    out["condition"] = np.asarray(fusion.condition, dtype=float)
    out["n_heads"] = np.asarray(fusion.n_heads, dtype=np.int32)
    out["fused"] = np.asarray(fusion.fused, dtype=np.uint8)
    out["reason"] = np.array([reason_code(r) for r in fusion.reason], dtype=np.int32)
    return out


def ods_displacement(fusion: FusionResult, *, line: int = 0, phase_deg: float = 0.0) -> np.ndarray:
    """``Re(v exp(i phase))`` of one line, (n, 3), zero where not fused: the vector for Warp By Vector.

    Examples
    --------
    >>> from sldv_core import fuse
    >>> res = fuse(np.eye(3)[None], [[1j, 0.0, 2.0]])
    >>> ods_displacement(res, phase_deg=90).round(12).tolist()
    [[-1.0, 0.0, 0.0]]
    """
    vel = velocity_line(fusion, line)
    ph = math.radians(finite(phase_deg, "phase_deg"))  # NaN would draw every point as not moving
    snap = (vel * np.exp(1j * ph)).real if np.iscomplexobj(vel) else vel * math.cos(ph)
    return np.where(np.isfinite(snap), snap, 0.0)
