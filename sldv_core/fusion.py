"""3D velocity from line-of-sight velocities measured from three or more placements.

docs/models.md section 4: for head (placement) ``k`` aimed at a point, ``e_k = -R_k u_k``
is the unit vector from the point toward the head (structure frame) and the
LDV reads ``v_k = sign_k * e_k . v``; ``sign_k = +1`` (motion toward the head
positive, as in chen-zhu-2016) unless the instrument says otherwise. With the
rows of ``E`` the ``sign_k e_k``, the fused velocity is the (weighted) least
squares solution of ``E v = [v_1 ... v_m]``; for three heads that is
``E^-1 v``. Works per point, vectorised over points and over frequency lines
(complex amplitudes) or time samples (real).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _validation as v
from .aiming import _pose_parts
from .exceptions import InputError, NonFiniteError, ShapeMismatchError

__all__ = ["line_of_sight", "pose_direction_covariance", "fuse", "FusionResult", "SIGN_CONVENTION"]

SIGN_CONVENTION = ("v_los[k] = sign[k] * (e_k . v), e_k the unit vector from the point toward head k "
                   "(structure frame); sign +1: motion toward the head reads positive")

MIN_HEADS = 3


def line_of_sight(scanner, pose, inputs) -> np.ndarray:
    """Unit vectors from the measured points toward the head, structure frame: ``e = -R u``.

    Parameters
    ----------
    scanner : Scanner
    pose : Pose or PoseResult
        Head to structure.
    inputs : array_like, shape (n, 2)
        Scanner inputs the points were measured with.

    Returns
    -------
    ndarray, shape (n, 3)

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Scanner, Pose
    >>> sc = Scanner.from_preset("zeng-1996")
    >>> line_of_sight(sc, Pose(Rotation.identity(), [0, 0, -1000.0]), [[0.0, 0.0]]).tolist()
    [[-0.0, -0.0, -1.0]]
    """
    x = v.as_inputs(inputs)
    rot, _ = _pose_parts(pose)
    _, u = scanner.rays(x)
    return -rot.apply(u) if len(x) else np.zeros((0, 3))


def _skew(e: np.ndarray) -> np.ndarray:
    k = np.zeros(e.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -e[..., 2], e[..., 1]
    k[..., 1, 0], k[..., 1, 2] = e[..., 2], -e[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -e[..., 1], e[..., 0]
    return k


def pose_direction_covariance(pose_covariance, e) -> np.ndarray:
    """Covariance of line-of-sight directions due to the head's pose uncertainty.

    With ``R_true = exp([w]x) R`` (``w`` the rotation-vector error in the
    structure frame, the convention of :class:`~sldv_core.pose.Pose`), a
    direction moves by ``de = w x e = -[e]x w``, so ``Cov(e) = [e]x C_w [e]x^T``.
    For fixed inputs the beam direction does not depend on the translation.

    Parameters
    ----------
    pose_covariance : array_like, shape (6, 6)
        Of (w rad, translation mm), e.g. ``PoseResult.covariance``.
    e : array_like, shape (n, 3) or (3,)
        Unit directions (structure frame).

    Returns
    -------
    ndarray, shape (n, 3, 3)

    Examples
    --------
    >>> import numpy as np
    >>> c = np.diag([1e-6, 1e-6, 0.0, 1.0, 1.0, 1.0])  # rotation about z is exact
    >>> pose_direction_covariance(c, [0, 0, 1.0])[0].round(12).tolist()
    [[1e-06, 0.0, 0.0], [0.0, 1e-06, 0.0], [0.0, 0.0, 0.0]]
    """
    c = v.as_array(pose_covariance, "pose_covariance")
    if c.shape != (6, 6):
        raise ShapeMismatchError(f"pose_covariance must have shape (6, 6); got {c.shape}")
    cw = c[:3, :3]
    if not np.allclose(cw, cw.T, rtol=1e-8, atol=1e-15 + 1e-8 * np.abs(cw).max()):
        raise InputError("pose_covariance is not symmetric")
    ee = v.as_points(e, "e")
    k = _skew(ee)
    return k @ cw @ np.swapaxes(k, -1, -2)


@dataclass
class FusionResult:
    """Fused 3D velocities with their conditioning and uncertainty.

    Attributes
    ----------
    velocity : ndarray, shape (n_points, 3) or (n_points, 3, n_lines)
        Structure-frame velocity (mm/s, or the unit of ``v_los``), real or
        complex like ``v_los``; NaN where the point was not fused.
    condition : ndarray, shape (n_points,)
        Condition number of ``E`` (rows: the directions of the heads that
        measured the point); ``inf`` when singular or fewer than 3 heads.
    fused : ndarray of bool, shape (n_points,)
    n_heads : ndarray of int, shape (n_points,)
        Heads that measured each point (finite ``v_los`` on every line).
    reason : list of str
        Why a point was not fused ("" when it was).
    covariance : ndarray, shape (n_points, 3, 3), or None
        First-order covariance of the fused velocity from the LDV noise and
        the direction (pose) uncertainty. Real data: of each sample; complex
        data: of the real part. With several lines/samples the direction term
        uses the mean square motion over them (see :meth:`line_covariance`
        for one line). NaN where not fused; None without ``v_sigma``/``e_cov``.
    covariance_imag : ndarray, shape (n_points, 3, 3), or None
        Complex data: the same for the imaginary part. (The pose term makes
        the real and imaginary errors correlated; that cross-covariance is
        not reported.)
    sign : ndarray, shape (n_heads,)
        Sign setting of each head, see :data:`SIGN_CONVENTION`.
    convention : str
    max_condition : float
    """

    velocity: np.ndarray
    condition: np.ndarray
    fused: np.ndarray
    n_heads: np.ndarray
    reason: list
    covariance: np.ndarray | None
    covariance_imag: np.ndarray | None
    sign: np.ndarray
    max_condition: float
    convention: str = SIGN_CONVENTION
    _estimator: np.ndarray | None = field(default=None, repr=False)
    _var_v: np.ndarray | None = field(default=None, repr=False)
    _e_cov: np.ndarray | None = field(default=None, repr=False)

    @property
    def is_complex(self) -> bool:
        return bool(np.iscomplexobj(self.velocity))

    def line_covariance(self, line: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Covariances (real part, imaginary part or None) of one line or sample, each (n_points, 3, 3)."""
        if self.covariance is None:
            raise InputError("no covariance: fuse() was called without v_sigma or e_cov")
        vel = self.velocity if self.velocity.ndim == 2 else self.velocity[:, :, int(line)]
        parts = [vel.real, vel.imag] if self.is_complex else [vel]
        out = [_covariance(self._estimator, self._var_v, self._e_cov, p[:, :, None], self.fused) for p in parts]
        return out[0], (out[1] if self.is_complex else None)

    def in_plane_out_of_plane(self, normals) -> tuple[np.ndarray, np.ndarray]:
        """Split the velocity into in-plane and out-of-plane parts relative to surface normals.

        Parameters
        ----------
        normals : array_like, shape (n_points, 3)
            Surface normal at each point (normalised here; its orientation
            sets the sign of the out-of-plane part).

        Returns
        -------
        in_plane : ndarray, shape like ``velocity``
            ``v - (n . v) n``.
        out_of_plane : ndarray, shape (n_points,) or (n_points, n_lines)
            ``n . v``.

        Examples
        --------
        >>> import numpy as np
        >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])
        >>> res = fuse(e, [[1.0, 2.0, 3.0]])
        >>> inp, out = res.in_plane_out_of_plane([[0, 0, 2.0]])
        >>> inp.tolist(), out.tolist()
        ([[1.0, 2.0, 0.0]], [3.0])
        """
        n = v.as_points(normals, "normals")
        if len(n) != len(self.velocity):
            raise ShapeMismatchError(f"normals has {len(n)} rows for {len(self.velocity)} points")
        length = np.linalg.norm(n, axis=1)
        if np.any(length == 0):
            raise InputError(f"normals row {int(np.argmin(length))} is the zero vector")
        n = n / length[:, None]
        if self.velocity.ndim == 2:
            out = np.einsum("pi,pi->p", n, self.velocity)
            return self.velocity - n * out[:, None], out
        out = np.einsum("pi,pil->pl", n, self.velocity)
        return self.velocity - n[:, :, None] * out[:, None, :], out

    def out_of_plane_sigma(self, normals) -> tuple[np.ndarray, np.ndarray | None]:
        """Standard deviation of ``n . v`` from :attr:`covariance` (real part; imaginary part or None)."""
        if self.covariance is None:
            raise InputError("no covariance: fuse() was called without v_sigma or e_cov")
        n = v.as_points(normals, "normals")
        n = n / np.linalg.norm(n, axis=1, keepdims=True)

        def sd(c):
            return None if c is None else np.sqrt(np.einsum("pi,pij,pj->p", n, c, n))

        return sd(self.covariance), sd(self.covariance_imag)


def _covariance(a: np.ndarray, var_v: np.ndarray, e_cov, motion: np.ndarray, fused: np.ndarray) -> np.ndarray:
    """``A diag(var_v + v^T C_k v) A^T`` with the motion's mean square over its last axis."""
    var = var_v.copy()
    if e_cov is not None:
        m = np.einsum("pil,pjl->pij", motion, motion) / motion.shape[-1]
        m = np.where(fused[:, None, None], m, 0.0)
        var = var + np.einsum("phij,pij->ph", e_cov, m)
    cov = np.einsum("pih,ph,pjh->pij", a, var, a)
    cov[~fused] = np.nan
    return cov


def _per_head(value, name: str, n_points: int, n_heads: int, tail: tuple = ()) -> np.ndarray:
    arr = v.as_array(value, name)
    full = (n_points, n_heads) + tail
    if arr.shape == tail and not tail:
        return np.broadcast_to(arr, full)
    if arr.shape == (n_heads,) + tail:
        return np.broadcast_to(arr, full)
    if arr.shape == full:
        return arr
    options = [(n_heads,) + tail, full] if tail else [(), (n_heads,), full]
    raise ShapeMismatchError(f"{name} must have shape {' or '.join(map(str, options))}; got {arr.shape}")


def fuse(e, v_los, *, v_sigma=None, e_cov=None, max_condition: float = 100.0, sign=1) -> FusionResult:
    """Fuse line-of-sight velocities from three or more heads into 3D velocities.

    Parameters
    ----------
    e : array_like, shape (n_points, n_heads, 3)
        Unit vectors from each point toward each head, structure frame
        (:func:`line_of_sight`). Must be finite: give any unit vector for a
        head that did not measure the point.
    v_los : array_like, shape (n_points, n_heads) or (n_points, n_heads, n_lines)
        Readings, real (time samples) or complex (amplitude per frequency
        line), mm/s. NaN marks "not measured by this head"; a head with NaN
        on any line is left out for that point.
    v_sigma : float or array_like, shape (n_heads,) or (n_points, n_heads), optional
        LDV noise standard deviation per reading (for complex data: of the
        real part and of the imaginary part, each), mm/s. Used as least
        squares weights and for :attr:`FusionResult.covariance`.
    e_cov : array_like, shape (n_heads, 3, 3) or (n_points, n_heads, 3, 3), optional
        Covariance of each direction (:func:`pose_direction_covariance`).
    max_condition : float
        Points whose ``E`` has a larger condition number are not fused.
    sign : {1, -1} or array_like of those, shape (n_heads,)
        Sign setting of each head (see :data:`SIGN_CONVENTION`).

    Returns
    -------
    FusionResult

    Examples
    --------
    >>> import numpy as np
    >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]],
    ...               [[1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]]])
    >>> res = fuse(e, [[1.0, 2.0, 2.0], [1.0, np.nan, 2.0]], v_sigma=0.1)
    >>> res.velocity.round(9).tolist()
    [[1.0, 2.0, 1.0], [nan, nan, nan]]
    >>> res.fused.tolist(), res.reason[1]
    ([True, False], 'seen by 2 of 3 heads (need 3)')
    >>> np.sqrt(np.diag(res.covariance[0])).round(4).tolist()
    [0.1, 0.1, 0.1458]
    """
    ee = v.as_array(e, "e")
    if ee.ndim != 3 or ee.shape[-1] != 3:
        raise ShapeMismatchError(f"e must have shape (n_points, n_heads, 3); got {ee.shape}")
    n_points, n_heads = ee.shape[:2]
    if n_heads < MIN_HEADS:
        raise InputError(f"fusion needs at least {MIN_HEADS} heads (placements); e has {n_heads}")
    length = np.linalg.norm(ee, axis=-1)
    bad = np.abs(length - 1.0) > 1e-6
    if bad.any():
        i, k = (int(j) for j in np.argwhere(bad)[0])
        raise InputError(f"e must hold unit vectors; e[{i}, {k}] has length {length[i, k]:.6g}")
    try:
        y = np.asarray(v_los)
        if not (np.issubdtype(y.dtype, np.floating) or np.issubdtype(y.dtype, np.complexfloating)):
            y = y.astype(float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"v_los must be numeric: {exc}") from None
    if y.ndim not in (2, 3) or y.shape[:2] != (n_points, n_heads):
        raise ShapeMismatchError(
            f"v_los must have shape ({n_points}, {n_heads}) or ({n_points}, {n_heads}, n_lines) to match e; "
            f"got {y.shape}"
        )
    y3 = y if y.ndim == 3 else y[:, :, None]
    if y3.shape[2] == 0:
        raise ShapeMismatchError("v_los has no lines (its last axis is empty)")
    finite = np.isfinite(y3)
    measured = finite.all(axis=-1)
    del finite
    if not measured.all():
        # Only the readings already found non-finite need the (slower) infinity check.
        gaps = np.argwhere(~measured)
        inf = np.isinf(y3[~measured])
        if inf.any():
            j, line = (int(k) for k in np.argwhere(inf)[0])
            where = (int(gaps[j, 0]), int(gaps[j, 1])) + ((line,) if y.ndim == 3 else ())
            raise NonFiniteError(f"v_los contains infinity (first at index {where}); use NaN for 'not measured'")
        y3 = y3.copy()
        y3[~measured] = 0
    sgn = v.as_array(sign, "sign")
    if sgn.shape not in ((), (n_heads,)):
        raise ShapeMismatchError(f"sign must be +1/-1 or one per head, shape ({n_heads},); got shape {sgn.shape}")
    sgn = np.broadcast_to(sgn, (n_heads,))
    if not np.all(np.abs(sgn) == 1):
        raise InputError(f"sign must be +1 or -1 per head; got {np.asarray(sgn).tolist()}")
    cmax = v.positive(max_condition, "max_condition")
    sig2 = None
    if v_sigma is not None:
        sig = _per_head(v_sigma, "v_sigma", n_points, n_heads)
        if np.any(sig <= 0):
            raise InputError("v_sigma must be positive")
        sig2 = np.asarray(sig, dtype=float) ** 2
    ecov = None
    if e_cov is not None:
        ecov = np.asarray(_per_head(e_cov, "e_cov", n_points, n_heads, (3, 3)))

    mask = measured.astype(float)
    rows = ee * np.asarray(sgn, dtype=float)[None, :, None] * mask[:, :, None]
    count = measured.sum(axis=1)
    sv = np.linalg.svd(rows, compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(sv[:, 2] > 1e-12 * sv[:, 0], sv[:, 0] / sv[:, 2], np.inf)
    cond[count < MIN_HEADS] = np.inf
    fused = (count >= MIN_HEADS) & (cond <= cmax)

    # Weighted least squares A = (E^T W E)^-1 E^T W; unit weights without v_sigma.
    w = mask if sig2 is None else mask / sig2
    ew = rows * w[:, :, None]                         # (p, h, 3) = W E
    normal = np.einsum("phi,phj->pij", ew, rows)
    normal[~fused] = np.eye(3)                        # keep the batch solvable; result discarded below
    a = np.linalg.solve(normal, np.swapaxes(ew, 1, 2))  # (p, 3, h)
    a[~fused] = 0.0
    vel = np.matmul(a, y3)
    vel[~fused] = np.nan

    cov = cov_im = None
    var_v = None
    if sig2 is not None or ecov is not None:
        var_v = np.zeros((n_points, n_heads)) if sig2 is None else np.where(measured, sig2, 0.0)
        if np.iscomplexobj(vel):
            cov = _covariance(a, var_v, ecov, vel.real, fused)
            cov_im = _covariance(a, var_v, ecov, vel.imag, fused)
        else:
            cov = _covariance(a, var_v, ecov, vel, fused)
    reasons = [""] * n_points
    for i in np.flatnonzero(~fused):
        if count[i] < MIN_HEADS:
            reasons[i] = f"seen by {int(count[i])} of {n_heads} heads (need {MIN_HEADS})"
        elif not np.isfinite(cond[i]):
            reasons[i] = "directions of the heads are coplanar (E is singular)"
        else:
            reasons[i] = f"condition number {cond[i]:.4g} > max_condition {cmax:g}"
    return FusionResult(
        velocity=vel if y.ndim == 3 else vel[:, :, 0], condition=cond, fused=fused, n_heads=count,
        reason=reasons, covariance=cov, covariance_imag=cov_im, sign=np.array(sgn, dtype=float),
        max_condition=cmax, _estimator=a, _var_v=var_v, _e_cov=ecov,
    )
