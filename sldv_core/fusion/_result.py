"""The result of a fusion: fused 3D velocities with their conditioning and uncertainty.

:class:`FusionResult` is what :func:`~sldv_core.fusion.fuse`, :class:`~sldv_core.fusion.LineFuser`
and a campaign's fusion give; the covariance helpers here build its uncertainty (docs/models.md
section 4), for the fuser and for one line of a result.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import validation as v
from ..exceptions import InputError, ShapeMismatchError
from ._summary import fusion_summary

__all__ = [
    "FusionResult",
    "SIGN_CONVENTION",
    "MIN_HEADS",
    "velocity_covariance",
    "not_fused_value",
    "from_components",
    "moment",
    "noise_estimated_note",
]

SIGN_CONVENTION = (
    "v_los[k] = sign[k] * (e_k . v), e_k the unit vector from the point toward head k "
    "(structure frame); sign +1: motion toward the head reads positive"
)

MIN_HEADS = 3


def noise_estimated_note(sigma_mm_s: float, dof: int) -> str:
    """Give the note of a fusion whose LDV noise was estimated from its residuals (none was given).

    Parameters
    ----------
    sigma_mm_s : float
        The estimated LDV noise, mm/s.
    dof : int
        The degrees of freedom of the estimate.

    Returns
    -------
    str
        The note, as every reader of the result shows it.

    Examples
    --------
    >>> noise_estimated_note(0.2, 2400).split(";")[0].split(", ")[-1]
    'sigma 0.2 mm/s (2400 degrees of freedom)'
    """
    return (
        f"LDV noise not given: estimated from the least squares residuals of the points measured by more than "
        f"3 heads, sigma {sigma_mm_s:.3g} mm/s ({dof} degrees of freedom); the uncertainty uses it"
    )


@dataclass
class FusionResult:
    """Fused 3D velocities with their conditioning and uncertainty.

    Made by :func:`~sldv_core.fusion.fuse`, :class:`~sldv_core.fusion.LineFuser` and a campaign's fusion
    (:func:`~sldv_core.campaign.fuse_campaign`); its fields are its attributes.

    Parameters
    ----------
    velocity : ndarray, shape (n_points, 3) or (n_points, 3, n_lines), or None
        Structure-frame velocity (mm/s, or the unit of ``v_los``), real or
        complex like ``v_los``; NaN where the point was not fused. None when
        ``Campaign.store_fusion(fuse_campaign_blocks(...))`` streamed it into
        the campaign file (read it with ``load_fusion``).
    condition : ndarray, shape (n_points,)
        Condition number of ``E`` (rows: the directions of the heads that
        measured the point); ``inf`` when singular or fewer than 3 heads.
    fused : ndarray of bool, shape (n_points,)
        Whether each point was fused.
    n_heads : ndarray of int, shape (n_points,)
        Heads that measured each point (finite ``v_los`` on every line).
    reason : list of str
        Why a point was not fused ("" when it was).
    covariance : ndarray, shape (n_points, 3, 3), or None
        First-order covariance of the fused velocity from the LDV noise and
        the direction (pose) uncertainty. Real data: of each sample; complex
        data: of the real part. With several lines/samples the direction term
        uses the mean square motion over them (see :meth:`line_covariance`
        for one line). NaN where not fused; None without ``ldv_sigma_mm_s``/``e_cov``.
    covariance_imag : ndarray, shape (n_points, 3, 3), or None
        Complex data: the same for the imaginary part. The pose term makes
        the real and imaginary errors correlated; that cross-covariance is
        not reported.
    sign : ndarray, shape (n_heads,)
        Sign setting of each head, see :data:`SIGN_CONVENTION`.
    max_condition : float
        Points whose ``E`` had a larger condition number were not fused.
    convention : str
        The sign convention, in words (:data:`SIGN_CONVENTION`).
    point_ids : list of str or None
        The campaign's point ids, row by row (results of a campaign's fusion).
    frequency_hz : ndarray, shape (n_lines,), or None
        The frequency of each line (from a campaign).
    min_heads : int
        Points measured by fewer heads were not fused.
    notes : tuple of str
        What the result rests on that a reader must be told, one line each: that it was fused in
        memory and is not what the file holds, that the stored fusion is out of date, that no LDV
        noise was given. Every reader of results shows them (:func:`sldv_core.campaign.campaign_result`).
    placement_ids : list of str or None
        The campaign's placements fused, head by head (results of a campaign's fusion).
    info : dict
        What a campaign's fusion records about itself (settings, the stamp of its inputs): what
        :meth:`~sldv_core.campaign.Campaign.store_fusion` stores with it and ``load_fusion`` gives back.
    ldv_noise : {"given", "estimated", "none"}
        Where the LDV noise of the covariance came from: given (``ldv_sigma_mm_s``), estimated
        from the residuals of the points measured by more than 3 heads (the noise was not given),
        or nowhere: then the uncertainty is the pose term only (or None without a pose covariance).
    ldv_sigma_estimate_mm_s : float or None
        The estimated LDV noise standard deviation (of each of the real and imaginary parts), mm/s,
        when ``ldv_noise`` is ``"estimated"``.
    ldv_sigma_dof : int
        Degrees of freedom of that estimate: the sum over those points and lines of
        ``n_heads - 3``, twice that for complex readings (0 when not estimated).

    Other Parameters
    ----------------
    _estimator, _var_v, _e_cov, _measured : ndarray or None
        The fuser's estimator, reading variances, direction covariances and measured mask, set by
        the fuser: the covariance of one line (:meth:`line_covariance`) and :meth:`parts` need them.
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
    point_ids: list | None = None
    frequency_hz: np.ndarray | None = None
    min_heads: int = MIN_HEADS
    notes: tuple = ()
    placement_ids: list | None = None
    info: dict = field(default_factory=dict)
    ldv_noise: str = "none"
    ldv_sigma_estimate_mm_s: float | None = None
    ldv_sigma_dof: int = 0
    _estimator: np.ndarray | None = field(default=None, repr=False)
    _var_v: np.ndarray | None = field(default=None, repr=False)
    _e_cov: np.ndarray | None = field(default=None, repr=False)
    _measured: np.ndarray | None = field(default=None, repr=False)

    def parts(self) -> dict:
        """Give the per-point arrays that fix this fusion, as :meth:`~sldv_core.fusion.LineFuser.parts` gives them.

        They are what a stored fusion keeps beside its velocity (:meth:`~sldv_core.fusion.LineFuser.from_parts`
        rebuilds the fuser from them).

        Returns
        -------
        dict of str to ndarray
            ``measured``, ``condition``, ``fused``, ``n_heads``, ``estimator`` and, with an
            uncertainty, ``var_v`` and ``e_cov``.

        Raises
        ------
        InputError
            The result was not made by a fuser (it lacks its estimator).
        """
        if self._estimator is None or self._measured is None:
            raise InputError("this fusion result carries no estimator (it was not made by fuse or LineFuser)")
        out = {
            "measured": self._measured,
            "condition": self.condition,
            "fused": self.fused,
            "n_heads": self.n_heads,
            "estimator": np.ascontiguousarray(self._estimator),
        }
        var_v = self._var_v
        if var_v is not None and self.ldv_sigma_estimate_mm_s is not None:
            # stored as the fuser's: without the estimate, which the stored info carries apart
            var_v = (
                None if self._e_cov is None else var_v - np.where(self._measured, self.ldv_sigma_estimate_mm_s**2, 0)
            )
        if var_v is not None:
            out["var_v"] = var_v
        if self._e_cov is not None:
            out["e_cov"] = np.ascontiguousarray(self._e_cov)
        return out

    def summary(self, truth: np.ndarray | None = None) -> str:
        """Describe the result in readable lines: points fused, conditioning, uncertainty.

        Uses the first line of a multi-line result (see :func:`sldv_core.fusion.fusion_summary`).

        Parameters
        ----------
        truth : array_like, shape (n_points, 3), optional
            The true velocity: the error against it is described too.

        Returns
        -------
        str
            The lines, joined.

        Examples
        --------
        >>> import numpy as np
        >>> from sldv_core.fusion import fuse
        >>> e = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])
        >>> print(fuse(e, [[1.0, 2.0, 3.0]]).summary().splitlines()[0])
        fused: 1 of 1 points (need 3 heads, condition number <= 100)
        """

        return fusion_summary(self, truth, point_ids=self.point_ids)[0]

    @property
    def is_complex(self) -> bool:
        """Whether the velocity is complex (amplitudes per frequency line)."""
        return bool(np.iscomplexobj(self.velocity))

    def line_covariance(self, line: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Give the covariances of one line or sample, its pose term from that line's motion alone.

        Parameters
        ----------
        line : int
            The line (or sample) index.

        Returns
        -------
        real : ndarray, shape (n_points, 3, 3)
            Of the real part (of the value, for real data).
        imag : ndarray, shape (n_points, 3, 3), or None
            Of the imaginary part; None for real data.
        """
        if self.covariance is None:
            raise InputError("no covariance: fuse() was called without ldv_sigma_mm_s or e_cov")
        k = v.line_index(line, 1 if self.velocity.ndim == 2 else self.velocity.shape[2])
        vel = self.velocity if self.velocity.ndim == 2 else self.velocity[:, :, k]
        parts = [vel.real, vel.imag] if self.is_complex else [vel]
        out = [
            velocity_covariance(self._estimator, self._var_v, self._e_cov, moment(p[:, :, None]), self.fused)
            for p in parts
        ]
        return out[0], (out[1] if self.is_complex else None)

    def in_plane_out_of_plane(self, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
        >>> from sldv_core.fusion import fuse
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

    def out_of_plane_sigma(self, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Give the standard deviation of ``n . v`` from :attr:`covariance`.

        Parameters
        ----------
        normals : array_like, shape (n_points, 3)
            Surface normal at each point (normalised here).

        Returns
        -------
        real : ndarray, shape (n_points,)
            Of the real part.
        imag : ndarray, shape (n_points,), or None
            Of the imaginary part; None for real data.
        """
        if self.covariance is None:
            raise InputError("no covariance: fuse() was called without ldv_sigma_mm_s or e_cov")
        n = v.as_points(normals, "normals")
        n = n / np.linalg.norm(n, axis=1, keepdims=True)

        def sd(c):
            return None if c is None else np.sqrt(np.einsum("pi,pij,pj->p", n, c, n))

        return sd(self.covariance), sd(self.covariance_imag)


def velocity_covariance(a: np.ndarray, var_v: np.ndarray, e_cov, moment: np.ndarray, fused: np.ndarray) -> np.ndarray:
    """``A diag(var_v + tr(C_k M)) A^T``, ``M`` the motion's mean outer product (p, 3, 3)."""
    var = var_v.copy()
    if e_cov is not None:
        m = np.where(fused[:, None, None], moment, 0.0)
        var = var + np.einsum("phij,pij->ph", e_cov, m)
    cov = np.matmul(a * var[:, None, :], np.swapaxes(a, 1, 2))  # A diag(var) A^T; matmul beats einsum here
    cov[~fused] = np.nan
    return cov


def not_fused_value(velocity: np.ndarray):
    """NaN for a point that was not fused: in the real and the imaginary part of complex velocities."""
    return complex(np.nan, np.nan) if np.iscomplexobj(velocity) else np.nan


def from_components(m: tuple, fused: np.ndarray) -> np.ndarray:
    """(p, 3, 3) symmetric matrices from their 6 components; NaN where not fused."""
    out = np.empty((len(fused), 3, 3))
    for k, (i, j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        out[:, i, j] = m[k]
        out[:, j, i] = m[k]
    out[~fused] = np.nan
    return out


def moment(motion: np.ndarray) -> np.ndarray:
    """Sum over the last axis of ``v v^T`` (p, 3, n) -> (p, 3, 3); non-finite lines count as zero."""
    out = np.einsum("pil,pjl->pij", motion, motion)
    bad = ~np.isfinite(out).all(axis=(1, 2))
    if bad.any():  # rows with NaN lines (or not fused at all): count only their finite lines
        m = motion[bad]
        m = np.where(np.isfinite(m), m, 0.0)
        out[bad] = np.einsum("pil,pjl->pij", m, m)
    return out
