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

import numpy as np

from .. import validation as v
from ..exceptions import InputError, NonFiniteError, ShapeMismatchError
from ._kernels import SINGULAR, apply_in_place, gram, sym3_extreme_eigenvalues, sym3_inverse
from ._result import (
    MIN_HEADS,
    FusionResult,
    from_components,
    moment,
    noise_estimated_note,
    not_fused_value,
    velocity_covariance,
)

__all__ = ["fuse", "LineFuser"]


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


def fuse(
    e: np.ndarray,
    v_los: np.ndarray,
    *,
    ldv_sigma_mm_s: float | np.ndarray | None = None,
    e_cov: np.ndarray | None = None,
    max_condition: float = 100.0,
    sign: int | np.ndarray = 1,
    min_heads: int = MIN_HEADS,
    estimate_noise: bool = True,
) -> FusionResult:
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
    ldv_sigma_mm_s : float or array_like, shape (n_heads,) or (n_points, n_heads), optional
        LDV noise standard deviation per reading (for complex data: of the
        real part and of the imaginary part, each), mm/s. Used as least
        squares weights and for :attr:`FusionResult.covariance`.
    e_cov : array_like, shape (n_heads, 3, 3) or (n_points, n_heads, 3, 3), optional
        Covariance of each direction (:func:`pose_direction_covariance`).
    max_condition : float
        Points whose ``E`` has a larger condition number are not fused.
    sign : {1, -1} or array_like of those, shape (n_heads,)
        Sign setting of each head (see :data:`SIGN_CONVENTION`).
    min_heads : int
        Fuse only points measured by at least this many heads (3 or more).
    estimate_noise : bool
        Without ``ldv_sigma_mm_s``, estimate the LDV noise from the least squares residuals of
        the points measured by more than 3 heads (:attr:`FusionResult.ldv_noise`), and use it
        for the covariance.

    Returns
    -------
    FusionResult
        The velocity of every point, with its conditioning and uncertainty.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]],
    ...               [[1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]]])
    >>> res = fuse(e, [[1.0, 2.0, 2.0], [1.0, np.nan, 2.0]], ldv_sigma_mm_s=0.1)
    >>> res.velocity.round(9).tolist()
    [[1.0, 2.0, 1.0], [nan, nan, nan]]
    >>> res.fused.tolist(), res.reason[1]
    ([True, False], 'seen by 2 of 3 heads (need 3)')
    >>> np.sqrt(np.diag(res.covariance[0])).round(4).tolist()
    [0.1, 0.1, 0.1458]
    """
    fz = LineFuser(
        e,
        None,
        ldv_sigma_mm_s=ldv_sigma_mm_s,
        e_cov=e_cov,
        max_condition=max_condition,
        sign=sign,
        min_heads=min_heads,
        estimate_noise=estimate_noise,
    )
    n_points, n_heads = fz.n_points, fz.n_heads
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
    measured = np.isfinite(y3).all(axis=-1)
    if not measured.all():
        # Only the readings already found non-finite need the (slower) infinity check.
        gaps = np.argwhere(~measured)
        inf = np.isinf(y3[~measured])
        if inf.any():
            j, line = (int(k) for k in np.argwhere(inf)[0])
            where = (int(gaps[j, 0]), int(gaps[j, 1])) + ((line,) if y.ndim == 3 else ())
            raise NonFiniteError(f"v_los contains infinity (first at index {where}); use NaN for 'not measured'")
    fz.set_measured(measured)
    vel = fz.apply(y3)
    return fz.result(vel if y.ndim == 3 else vel[:, :, 0])


def _as_real(a: np.ndarray) -> np.ndarray:
    """A block (n, k, b) as real numbers: complex as (re, im) pairs along the last axis (n, k, 2b), a view if it can."""
    if not np.iscomplexobj(a):
        return np.asarray(a, dtype=float)
    if a.dtype != np.complex128 or a.strides[-1] != a.itemsize:
        a = np.ascontiguousarray(a, dtype=np.complex128)
    return a.view(np.float64)


class LineFuser:
    """The per-point part of :func:`fuse`, applied to frequency lines block by block.

    Which heads measured each point, their directions and weights fix the
    estimator ``A = (E^T W E)^-1 E^T W`` of every point once; each block of
    lines is then one product ``A v``. :func:`fuse` is this on all lines at
    once; :func:`~sldv_core.campaign.fuse_campaign` streams a campaign
    through it without holding all its readings.

    Parameters
    ----------
    e : array_like, shape (n_points, n_heads, 3)
        Unit vectors from each point toward each head, as in :func:`fuse`.
    measured : array_like of bool, shape (n_points, n_heads), or None
        Whether each head measured each point; None: give it later with
        :meth:`set_measured`. A NaN reading of a measured point in some line
        makes that line of the point's velocity NaN.
    ldv_sigma_mm_s : float or array_like, optional
        LDV noise standard deviation, as in :func:`fuse`.
    e_cov : array_like, optional
        Covariance of each direction, as in :func:`fuse`.
    max_condition : float
        As in :func:`fuse`.
    sign : {1, -1} or array_like of those
        As in :func:`fuse`.
    min_heads : int
        As in :func:`fuse`.
    estimate_noise : bool
        As in :func:`fuse`: the residuals of every block applied are pooled.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]]])
    >>> fz = LineFuser(e, [[True, True, True]])
    >>> v = np.concatenate([fz.apply([[[1.0], [2.0], [2.0]]]), fz.apply([[[0.0], [0.0], [0.8]]])], axis=2)
    >>> fz.result(v).velocity.round(9).tolist()
    [[[1.0, 0.0], [2.0, 0.0], [1.0, 1.0]]]
    """

    def __init__(
        self,
        e: np.ndarray,
        measured: np.ndarray | None = None,
        *,
        ldv_sigma_mm_s: float | np.ndarray | None = None,
        e_cov: np.ndarray | None = None,
        max_condition: float = 100.0,
        sign: int | np.ndarray = 1,
        min_heads: int = MIN_HEADS,
        estimate_noise: bool = True,
    ):
        ee = v.as_array(e, "e")
        if ee.ndim != 3 or ee.shape[-1] != 3:
            raise ShapeMismatchError(f"e must have shape (n_points, n_heads, 3); got {ee.shape}")
        n_points, n_heads = ee.shape[:2]
        if isinstance(min_heads, bool) or not isinstance(min_heads, (int, np.integer)) or min_heads < MIN_HEADS:
            raise InputError(f"min_heads must be an integer >= {MIN_HEADS}; got {min_heads!r}")
        if n_heads < min_heads:
            raise InputError(f"fusion needs at least {min_heads} heads (placements); e has {n_heads}")
        # One copy as (head, component, point): every step below is then elementwise on contiguous rows.
        et = np.ascontiguousarray(np.moveaxis(ee, 0, -1))
        length = np.sqrt(et[:, 0] ** 2 + et[:, 1] ** 2 + et[:, 2] ** 2).T
        bad = np.abs(length - 1.0) > 1e-6
        if bad.any():
            i, k = (int(j) for j in np.argwhere(bad)[0])
            raise InputError(f"e must hold unit vectors; e[{i}, {k}] has length {length[i, k]:.6g}")
        sgn = v.as_array(sign, "sign")
        if sgn.shape not in ((), (n_heads,)):
            raise ShapeMismatchError(f"sign must be +1/-1 or one per head, shape ({n_heads},); got shape {sgn.shape}")
        sgn = np.broadcast_to(sgn, (n_heads,))
        if not np.all(np.abs(sgn) == 1):
            raise InputError(f"sign must be +1 or -1 per head; got {np.asarray(sgn).tolist()}")
        self.n_points, self.n_heads, self.min_heads = n_points, n_heads, int(min_heads)
        self.max_condition = v.positive(max_condition, "max_condition")
        self.sign = np.array(sgn, dtype=float)
        self._sig2 = None
        if ldv_sigma_mm_s is not None:
            sig = _per_head(ldv_sigma_mm_s, "ldv_sigma_mm_s", n_points, n_heads)
            if np.any(sig <= 0):
                raise InputError("ldv_sigma_mm_s must be positive")
            self._sig2 = np.asarray(sig, dtype=float) ** 2
        self._ecov = None
        if e_cov is not None:
            self._ecov = np.asarray(_per_head(e_cov, "e_cov", n_points, n_heads, (3, 3)))
        self._et = et
        self._estimate_noise = bool(estimate_noise) and self._sig2 is None
        self._noise_rows = None
        self._rss, self._dof = 0.0, 0
        self._lines = 0
        self._moments: list | None = None
        self._complex = False
        if measured is not None:
            self.set_measured(measured)

    def set_measured(self, measured: np.ndarray) -> None:
        """Fix which heads measured each point: this solves every point's estimator.

        Parameters
        ----------
        measured : array_like of bool, shape (n_points, n_heads)
            Whether each head measured each point.
        """
        meas = np.asarray(measured, dtype=bool)
        if meas.shape != (self.n_points, self.n_heads):
            raise ShapeMismatchError(f"measured must have shape ({self.n_points}, {self.n_heads}); got {meas.shape}")
        n_points, n_heads = self.n_points, self.n_heads
        count = meas.sum(axis=1)
        all_measured = bool(meas.all())
        mask_t = None if all_measured else np.ascontiguousarray(meas.T, dtype=float)  # (h, p)
        if all_measured:
            rows = self._et if np.all(self.sign == 1) else self._et * self.sign[:, None, None]
        else:
            rows = self._et * (self.sign[:, None, None] * mask_t[:, None, :])  # (h, 3, p): rows of E
        # cond(E) = sqrt(lambda_max / lambda_min) of E^T E: closed-form eigenvalues of a
        # symmetric 3x3, far cheaper than a batched SVD and exact to ~eps cond^2.
        g = gram(rows, None)
        lo, hi = sym3_extreme_eigenvalues(g)
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = np.where(lo > SINGULAR * hi, np.sqrt(hi / lo), np.inf)
        cond[count < MIN_HEADS] = np.inf
        fused = (count >= self.min_heads) & (cond <= self.max_condition)
        # Weighted least squares A = (E^T W E)^-1 E^T W; unit weights without ldv_sigma_mm_s.
        if self._sig2 is None or self._sig2.min() == self._sig2.max():
            # Equal weights give the same estimator as none (the rows are masked already).
            inv, wrows = sym3_inverse(g, fused), rows  # 0 where not fused
            scale = 1.0 if self._sig2 is None else float(self._sig2.flat[0])
        else:
            w_t = (1.0 if mask_t is None else mask_t) / self._sig2.T
            inv = sym3_inverse(gram(rows, w_t), fused)
            wrows = rows * w_t[:, None, :]  # (h, 3, p): W E
            scale = 1.0
        # With weights 1/sigma^2, A diag(sigma^2) A^T = (E^T W E)^-1: the LDV term of the covariance.
        self._ldv_cov = None if self._sig2 is None else tuple(c * scale for c in inv)
        a_t = np.empty((3, n_heads, n_points))  # (component, head, point)
        for i, (c0, c1, c2) in enumerate(((0, 3, 4), (3, 1, 5), (4, 5, 2))):
            a_t[i] = inv[c0] * wrows[:, 0] + inv[c1] * wrows[:, 1] + inv[c2] * wrows[:, 2]
        self._a_t = a_t
        self.estimator = np.ascontiguousarray(np.moveaxis(a_t, -1, 0))  # (p, 3, h)
        self.measured, self.n_measured, self.condition, self.fused = meas, count, cond, fused
        # Points with more than 3 heads leave residuals r = M y, M = D - D E (E^T E)^-1 E^T D the
        # projector on the residual space of the heads that measured them (D, unit weights: no noise
        # given). Its unit eigenvectors B span that space: |r|^2 = |B^T y|^2, pooled over points and
        # lines into the noise estimate, worked out from the readings alone.
        self._rss, self._dof = 0.0, 0
        self._noise_rows = None
        if self._estimate_noise:
            rows_ = np.flatnonzero(fused & (count > MIN_HEADS))
            if rows_.size:
                self._noise_rows = rows_
                self._noise_every = rows_.size == n_points  # then no copy of the rows per block
                self._noise_measured_all = bool(meas[rows_].all())
                self._noise_dof = (count[rows_] - MIN_HEADS).astype(np.int64)
                er = np.moveaxis(rows[:, :, rows_], 2, 0)  # (r, h, 3), zero rows where not measured
                every = np.ones(rows_.size, bool)
                ginv = from_components(sym3_inverse(tuple(c[rows_] for c in g), every), every)
                proj = -np.matmul(np.matmul(er, ginv), np.swapaxes(er, 1, 2))
                proj[:, np.arange(n_heads), np.arange(n_heads)] += meas[rows_]
                w, vec = np.linalg.eigh(proj)  # eigenvalues 0 or 1, ascending: the last n_heads - 3 span it
                k = n_heads - MIN_HEADS
                self._noise_basis = np.ascontiguousarray(np.swapaxes(vec[:, :, -k:] * w[:, None, -k:], 1, 2))
        self._var_v = None
        if self._sig2 is not None or self._ecov is not None:
            self._var_v = np.zeros((n_points, n_heads)) if self._sig2 is None else np.where(meas, self._sig2, 0.0)

    def apply(self, v_los: np.ndarray, *, out: np.ndarray | None = None, in_place: bool = False) -> np.ndarray:
        """Fuse a block of lines: (n_points, n_heads, b) readings to (n_points, 3, b) velocity.

        Readings of heads that did not measure a point are ignored (any value, NaN included).

        Parameters
        ----------
        v_los : array_like, shape (n_points, n_heads, b)
            The readings of the block.
        out : ndarray, shape (n_points, 3, b), optional
            A C-contiguous complex128 array that receives complex readings' velocity (a stream
            of blocks then allocates no result per block).
        in_place : bool
            Write the velocity over the readings of the first 3 heads instead and return that
            view of ``v_los``, which must be a writeable C-contiguous complex128 array.

        Returns
        -------
        ndarray, shape (n_points, 3, b)
            The fused velocity (NaN where a point is not fused).
        """
        if not hasattr(self, "fused"):
            raise InputError("LineFuser.apply() needs set_measured() first")
        if self._noise_rows is not None:
            self._count_residuals(v_los)  # before an in-place fusion writes over the readings
        return self._apply(v_los, out=out, in_place=in_place)

    def _count_residuals(self, v_los) -> None:
        """Add a block's residual sum of squares ``|B^T y|^2`` and its degrees of freedom (before it is fused).

        ``B`` spans the residual space of each point (see :meth:`set_measured`), so no fused velocity
        is needed: the readings can then be fused in place, and nothing cancels.
        """
        y = np.asarray(v_los)
        if y.ndim != 3 or y.shape[:2] != (self.n_points, self.n_heads):
            return  # apply names the error
        f = _as_real(y if self._noise_every else y[self._noise_rows])  # complex: (re, im) pairs
        basis = self._noise_basis  # (r, k, h)
        rss = None
        for j in range(basis.shape[1]):
            z = None
            for k in range(basis.shape[2]):
                term = basis[:, j, k, None] * f[:, k]
                if not self._noise_measured_all:
                    term[~self.measured[self._noise_rows, k]] = 0.0  # any reading (NaN too) where not measured
                z = term if z is None else np.add(z, term, out=z)
            rss = z * z if rss is None else rss + z * z
        ok = np.isfinite(rss)
        self._rss += float(rss[ok].sum())
        self._dof += int((self._noise_dof[:, None] * ok).sum())

    def noise_estimate(self) -> tuple[float | None, int]:
        """Give the LDV noise estimated from the residuals of the blocks applied so far.

        ``sigma^2 = RSS / dof``, pooled over the points measured by more than 3 heads and over
        the lines; for complex readings the real and imaginary parts count as two readings.

        Returns
        -------
        sigma_mm_s : float or None
            The estimate (of each part, for complex readings); None when nothing was estimated
            (noise given, ``estimate_noise`` off, or no point with more than 3 heads).
        dof : int
            Its degrees of freedom: the sum over points and lines of ``n_heads - 3`` (twice that
            for complex readings).

        Examples
        --------
        >>> import numpy as np
        >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0.6, 0.8, 0]]])
        >>> fz = LineFuser(e, [[True, True, True, True]])
        >>> _ = fz.apply([[[1.0], [1.0], [1.0], [1.4 + 1.0]]])     # the 4th head reads 1 high
        >>> sigma, dof = fz.noise_estimate()          # residuals (-0.3, -0.4, 0, 0.5): RSS 0.5, 1 dof
        >>> round(sigma**2, 6), dof
        (0.5, 1)
        """
        if not self._dof:
            return None, 0
        return float(np.sqrt(self._rss / self._dof)), int(self._dof)

    def _apply(self, v_los: np.ndarray, *, out: np.ndarray | None = None, in_place: bool = False) -> np.ndarray:
        y = np.asarray(v_los)
        if y.ndim != 3 or y.shape[:2] != (self.n_points, self.n_heads):
            raise ShapeMismatchError(
                f"a block of readings must have shape ({self.n_points}, {self.n_heads}, b); got {y.shape}"
            )
        if in_place:
            if (
                out is not None
                or y is not v_los
                or y.dtype != np.complex128
                or not y.flags.c_contiguous
                or not y.flags.writeable
                or self.n_heads < 3
            ):
                raise ShapeMismatchError(
                    "in_place needs a writeable C-contiguous complex128 array of readings "
                    f"from at least 3 heads and no out; got {y.dtype} {y.shape}"
                )
            if y.shape[2] == 1:  # the one-line formula below, for the same bits; a line is small
                y[:, :3] = self._apply(y)
                return y[:, :3]
            vel = apply_in_place(self.estimator, self.measured, y)
            vel[~self.fused] = not_fused_value(vel)
            self.observe(vel)
            return vel
        if not self.measured.all():
            y = np.where(self.measured[:, :, None], y, 0)
        if y.shape[2] == 1:
            y_t = y[:, :, 0].T
            vel = np.stack([(self._a_t[i] * y_t).sum(axis=0) for i in range(3)], axis=1)[:, :, None]
        elif np.iscomplexobj(y) and y.dtype == np.complex128:
            # A real estimator on complex readings: one real product over (re, im) pairs, no complex upcast.
            y = np.ascontiguousarray(y)
            pairs = y.view(np.float64).reshape(y.shape[0], y.shape[1], 2 * y.shape[2])
            shape = (y.shape[0], 3, y.shape[2])
            if out is not None and (
                out.shape != shape
                or out.dtype != np.complex128
                or not out.flags.c_contiguous
                or not out.flags.writeable
            ):
                raise ShapeMismatchError(
                    f"out must be a writeable C-contiguous complex128 array of shape {shape}; "
                    f"got {out.dtype} {out.shape}"
                )
            dest = None if out is None else out.view(np.float64)
            vel = np.matmul(self.estimator, pairs, out=dest).view(np.complex128)
        else:
            vel = np.matmul(self.estimator, y)
        vel[~self.fused] = not_fused_value(vel)
        self.observe(vel)
        return vel

    def observe(self, velocity: np.ndarray) -> None:
        """Count a block of fused velocity into the covariance (done by :meth:`apply`).

        Only needed to rebuild a result from stored velocity (:meth:`from_parts`).

        Parameters
        ----------
        velocity : array_like, shape (n_points, 3, b)
            The block's fused velocity.
        """
        vel = np.asarray(velocity)
        self._complex = self._complex or np.iscomplexobj(vel)
        if self._ecov is not None:  # the pose term of the covariance needs the mean square motion
            parts = [vel.real, vel.imag] if np.iscomplexobj(vel) else [vel]
            moments = [moment(p) for p in parts]
            self._moments = moments if self._moments is None else [a + b for a, b in zip(self._moments, moments)]
        self._lines += vel.shape[2]

    def parts(self) -> dict:
        """Give the per-point arrays that fix this fusion (to store beside the velocity).

        Returns
        -------
        dict of str to ndarray
            ``measured``, ``condition``, ``fused``, ``n_heads``, ``estimator`` and, with an
            uncertainty, ``var_v`` and ``e_cov``; :meth:`from_parts` rebuilds the fuser from them.
        """
        out = {
            "measured": self.measured,
            "condition": self.condition,
            "fused": self.fused,
            "n_heads": self.n_measured,
            "estimator": np.ascontiguousarray(self.estimator),
        }
        if self._var_v is not None:
            out["var_v"] = self._var_v
        if self._ecov is not None:
            out["e_cov"] = np.ascontiguousarray(self._ecov)
        return out

    @classmethod
    def from_parts(
        cls,
        parts: dict,
        *,
        sign: float | np.ndarray,
        max_condition: float,
        min_heads: int = MIN_HEADS,
        noise_estimate: tuple | None = None,
    ) -> LineFuser:
        """Rebuild a fuser from :meth:`parts` (no directions needed): feed it velocity with :meth:`observe`.

        Parameters
        ----------
        parts : dict of str to ndarray
            As :meth:`parts` gave them.
        sign : float or array_like, shape (n_heads,)
            The heads' sign settings.
        max_condition : float
            The fusion's condition limit.
        min_heads : int
            The fusion's least number of heads.
        noise_estimate : (float, int), optional
            The fusion's :meth:`noise_estimate` (sigma, dof), when it estimated one.

        Returns
        -------
        LineFuser
            Ready for :meth:`observe` and :meth:`result`.
        """
        try:
            measured = np.asarray(parts["measured"], dtype=bool)
            est = np.asarray(parts["estimator"], dtype=float)
            cond = np.asarray(parts["condition"], dtype=float)
            fused = np.asarray(parts["fused"], dtype=bool)
        except KeyError as exc:
            raise InputError(f"stored fusion lacks its {exc.args[0]!r} array") from None
        n_points, n_heads = measured.shape
        if est.shape != (n_points, 3, n_heads) or cond.shape != (n_points,) or fused.shape != (n_points,):
            raise ShapeMismatchError(
                f"stored fusion arrays disagree in shape: measured {measured.shape}, "
                f"estimator {est.shape}, condition {cond.shape}, fused {fused.shape}"
            )
        fz = cls.__new__(cls)
        fz.n_points, fz.n_heads, fz.min_heads = n_points, n_heads, int(min_heads)
        fz.max_condition = float(max_condition)
        fz.sign = np.broadcast_to(np.asarray(sign, dtype=float), (n_heads,)).copy()
        fz.measured, fz.n_measured, fz.condition, fz.fused = measured, measured.sum(axis=1), cond, fused
        fz.estimator = est
        fz._a_t = np.moveaxis(est, 0, -1)
        fz._var_v = None if parts.get("var_v") is None else np.asarray(parts["var_v"], dtype=float)
        fz._ecov = None if parts.get("e_cov") is None else np.asarray(parts["e_cov"], dtype=float)
        if fz._ecov is not None and fz._var_v is None:
            fz._var_v = np.zeros((n_points, n_heads))
        fz._sig2, fz._et, fz._lines, fz._moments, fz._complex = None, None, 0, None, False
        fz._ldv_cov = None
        fz._estimate_noise, fz._noise_rows, fz._rss, fz._dof = False, None, 0.0, 0
        if noise_estimate is not None and noise_estimate[0] is not None and int(noise_estimate[1]) > 0:
            sigma, dof = float(noise_estimate[0]), int(noise_estimate[1])
            fz._rss, fz._dof = sigma**2 * dof, dof
        return fz

    def result(
        self, velocity: np.ndarray | None, *, point_ids: list | None = None, frequency_hz: np.ndarray | None = None
    ) -> FusionResult:
        """Give the :class:`FusionResult` of all blocks applied so far.

        Parameters
        ----------
        velocity : ndarray, shape (n_points, 3, n_lines), or None
            The blocks' velocity, concatenated (None: not kept).
        point_ids : list of str, optional
            The points' ids.
        frequency_hz : array_like, shape (n_lines,), optional
            The frequency of each line.

        Returns
        -------
        FusionResult
            With the covariance of all lines observed.
        """
        fused, count, cond = self.fused, self.n_measured, self.condition
        cov = cov_im = None
        sigma_hat, dof = self.noise_estimate()
        var_v = self._var_v
        if sigma_hat is not None:  # the estimate stands in for the noise not given, every head alike
            var_v = (0.0 if var_v is None else var_v) + np.where(self.measured, sigma_hat**2, 0.0)
        if var_v is not None:
            n = max(self._lines, 1)
            zero = np.zeros((self.n_points, 3, 3))
            moments = [zero, zero] if self._moments is None else [m / n for m in self._moments]
            if self._ecov is None and self._ldv_cov is not None:
                cov = from_components(self._ldv_cov, fused)
            else:
                cov = velocity_covariance(self.estimator, var_v, self._ecov, moments[0], fused)
            if self._complex:  # without the pose term both parts have the LDV noise only
                cov_im = (
                    cov.copy()
                    if self._ecov is None
                    else velocity_covariance(self.estimator, var_v, self._ecov, moments[-1], fused)
                )
        reasons = [""] * self.n_points
        for i in np.flatnonzero(~fused):
            if count[i] < self.min_heads:
                reasons[i] = f"seen by {int(count[i])} of {self.n_heads} heads (need {self.min_heads})"
            elif not np.isfinite(cond[i]):
                reasons[i] = "directions of the heads are coplanar (E is singular)"
            else:
                reasons[i] = f"condition number {cond[i]:.4g} > max_condition {self.max_condition:g}"
        return FusionResult(
            velocity=velocity,
            condition=cond,
            fused=fused,
            n_heads=count,
            reason=reasons,
            covariance=cov,
            covariance_imag=cov_im,
            sign=self.sign.copy(),
            max_condition=self.max_condition,
            point_ids=None if point_ids is None else [str(p) for p in point_ids],
            min_heads=self.min_heads,
            frequency_hz=None if frequency_hz is None else np.asarray(frequency_hz, dtype=float),
            ldv_noise="given" if self._sig2 is not None else ("estimated" if sigma_hat is not None else "none"),
            ldv_sigma_estimate_mm_s=sigma_hat,
            ldv_sigma_dof=dof,
            notes=() if sigma_hat is None else (noise_estimated_note(sigma_hat, dof),),
            _estimator=self.estimator,
            _var_v=var_v,
            _e_cov=self._ecov,
            _measured=self.measured,
        )
