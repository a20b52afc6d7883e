"""The pose of a scanning head, and the result of estimating it with its diagnostics.

:func:`~sldv_core.pose.estimate_pose` returns a :class:`PoseResult` holding the pose (``rotation``
maps head to structure, ``translation`` is the head-frame origin in structure coordinates, mm) and
its diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import InputError
from ._scanner import Scanner

__all__ = ["Pose", "PoseResult", "pose_parts", "PLAUSIBLE_MISS_RAD"]


#: A pose whose beams miss their targets by more than this rms angle (rad) is implausible. The fits of
#: the papers' data miss by 0.1-0.4 mrad (ml; reference methods up to 4.8 mrad on Zeng's data with its
#: inconsistent row kept), the simulated rigs by at most 0.13 mrad; real coordinates with random inputs
#: by 165-280 mrad.
PLAUSIBLE_MISS_RAD = 0.02


def pose_parts(pose: Pose | PoseResult) -> tuple[Rotation, np.ndarray]:
    """Take the rotation and translation of anything posed (a :class:`Pose` or :class:`PoseResult`), checked.

    Parameters
    ----------
    pose : Pose or PoseResult
        Anything with ``.rotation`` (a scipy ``Rotation``) and ``.translation`` (3 finite numbers, mm).

    Returns
    -------
    rotation : scipy.spatial.transform.Rotation
        Head to structure.
    translation : ndarray, shape (3,)
        Head-frame origin in structure coordinates, mm.

    Raises
    ------
    InputError
        When ``pose`` has no rotation/translation, or they are malformed.

    Examples
    --------
    >>> rot, t = pose_parts(Pose(Rotation.identity(), [0, 0, -1000]))
    >>> t.tolist()
    [0.0, 0.0, -1000.0]
    >>> pose_parts("P1")
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: pose must have .rotation and .translation (a Pose or PoseResult); got str
    """
    try:
        rot, t = pose.rotation, np.asarray(pose.translation, dtype=float)
    except AttributeError:
        raise InputError(
            f"pose must have .rotation and .translation (a Pose or PoseResult); got {type(pose).__name__}"
        ) from None
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise InputError(f"pose translation must be 3 finite numbers (mm); got {t.tolist()}")
    if not hasattr(rot, "apply"):
        raise InputError("pose rotation must be a scipy.spatial.transform.Rotation")
    return rot, t


@dataclass(frozen=True)
class Pose:
    """A rigid head pose: ``p_structure = translation + rotation.apply(p_head)``.

    Parameters
    ----------
    rotation : scipy.spatial.transform.Rotation
        Head to structure.
    translation : array_like, shape (3,)
        Head-frame origin in structure coordinates, mm.
    covariance : array_like, shape (6, 6), optional
        Of (rotation vector w in the structure frame, rad; translation, mm),
        with ``R_true = exp([w]x) R``.

    Notes
    -----
    Points are (n, 3) arrays in mm, one row per point, as in
    :class:`scipy.spatial.transform.Rotation`; a single point of shape (3,) is one row.

    Examples
    --------
    >>> import numpy as np
    >>> p = Pose(Rotation.from_euler("z", 90, degrees=True), [1000.0, 0, 0])
    >>> p.head_to_structure([[1.0, 0, 0]]).round(9).tolist()
    [[1000.0, 1.0, 0.0]]
    """

    rotation: Rotation
    translation: np.ndarray
    covariance: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.rotation, Rotation):
            raise InputError(f"rotation must be a scipy Rotation; got {type(self.rotation).__name__}")
        t = v.as_array(self.translation, "translation")
        if t.shape != (3,):
            raise InputError(f"translation must have shape (3,); got {t.shape}")
        object.__setattr__(self, "translation", t)
        if self.covariance is not None:
            c = v.as_array(self.covariance, "covariance")
            if c.shape != (6, 6):
                raise InputError(f"covariance must have shape (6, 6); got {c.shape}")
            object.__setattr__(self, "covariance", c)

    @property
    def R(self) -> np.ndarray:
        """Rotation matrix, head to structure, shape (3, 3)."""
        return self.rotation.as_matrix()

    @property
    def T(self) -> np.ndarray:
        """Translation: the head-frame origin in structure coordinates, mm, shape (3,)."""
        return self.translation

    def head_to_structure(self, points_head: ArrayLike) -> np.ndarray:
        """Map head-frame points to the structure frame.

        Parameters
        ----------
        points_head : array_like, shape (n, 3)
            Points in the head frame, mm.

        Returns
        -------
        ndarray, shape (n, 3)
            The same points in the structure frame, mm.
        """
        return self.translation + self.rotation.apply(v.as_points(points_head, "points_head"))

    def structure_to_head(self, points: ArrayLike) -> np.ndarray:
        """Map structure-frame points to the head frame.

        Parameters
        ----------
        points : array_like, shape (n, 3)
            Points in the structure frame, mm.

        Returns
        -------
        ndarray, shape (n, 3)
            The same points in the head frame, mm.

        Examples
        --------
        >>> p = Pose(Rotation.identity(), [0, 0, -1000.0])
        >>> p.structure_to_head([0, 0, 0]).tolist()
        [[0.0, 0.0, 1000.0]]
        """
        return self.rotation.inv().apply(v.as_points(points) - self.translation)


@dataclass
class PoseResult:
    """A head pose with its diagnostics, as :func:`~sldv_core.pose.estimate_pose` gives it.

    Parameters
    ----------
    method : str
        The estimation method used (one of :data:`~sldv_core.pose.METHODS`).
    pose : Pose
        The estimate, with its covariance (None for the reference methods). ``rotation``,
        ``translation``, ``covariance``, ``R`` and ``T`` read it.
    names : list of str
        Target names, in the order of the per-target arrays.
    residual_input : ndarray, shape (n, 2)
        Predicted minus measured inputs for every target (scanner input unit).
    residual_mm : ndarray, shape (n,)
        Distance from each target to its posed beam, mm.
    point_error_mm : ndarray, shape (n,)
        ``|p - (T + R p')|`` with ``p'`` the head-frame point the method used.
    head_points : ndarray, shape (n, 3)
        Those ``p'`` (mm, head frame).
    ranges_mm : ndarray, shape (n,)
        Range of each target along its beam.
    outlier : ndarray of bool, shape (n,)
        Targets excluded from the final fit.
    outlier_sigma : ndarray, shape (n,)
        Disagreement of each target with the fit of the others, in standard
        deviations (Mahalanobis distance of its prediction error); NaN when not tested.
    input_sigma : float or None
        Input noise standard deviation used for the covariance: the given one,
        or the one estimated from the residuals.
    condition_number : float
        Of the column-scaled Jacobian: large values mean a poorly determined pose.
    scanner : Scanner
        The scanner model used (the self-calibrated one if calibration was requested).
    iterations : int, optional
        Iterations of the ml fit (0 for the reference methods).
    dof : int, optional
        Degrees of freedom of the ml fit: twice the targets kept, less the parameters fitted.
    calibration : dict, optional
        For each self-calibrated parameter: ``{"value", "std", "determined"}``.
    warnings : list of str, optional
        What the fit noticed (undetermined calibration parameters, a gain error that explains outliers).
    plausible : bool, optional
        False when the fit cannot be a registration of these targets: the beams miss the targets
        kept in the fit by more than :data:`PLAUSIBLE_MISS_RAD` rms (angle of ``residual_mm`` seen
        from the head), or more targets are set aside than kept.
    implausible_reason : str, optional
        Why, in one line ("" when plausible). Both are worked out on construction when not given.
    """

    method: str
    pose: Pose
    names: list
    residual_input: np.ndarray
    residual_mm: np.ndarray
    point_error_mm: np.ndarray
    head_points: np.ndarray
    ranges_mm: np.ndarray
    outlier: np.ndarray
    outlier_sigma: np.ndarray
    input_sigma: float | None
    condition_number: float
    scanner: Scanner
    iterations: int = 0
    dof: int = 0
    calibration: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    plausible: bool = True
    implausible_reason: str = ""

    def __post_init__(self):
        if not isinstance(self.pose, Pose):
            raise InputError(f"pose must be a Pose; got {type(self.pose).__name__}")
        if self.plausible and not self.implausible_reason:
            reason = _implausible(self)
            if reason:
                self.plausible, self.implausible_reason = False, reason

    @property
    def rms_miss_rad(self) -> float:
        """Rms angle by which the posed beams miss the targets kept in the fit, rad (``residual_mm / range``)."""
        m = ~self.outlier
        if not m.any():
            return float("nan")
        ang = self.residual_mm[m] / np.maximum(np.abs(self.ranges_mm[m]), 1.0)
        return float(np.sqrt(np.mean(ang**2)))

    @property
    def rotation(self) -> Rotation:
        """Head to structure: ``p_structure = translation + rotation.apply(p_head)`` (the pose's)."""
        return self.pose.rotation

    @property
    def translation(self) -> np.ndarray:
        """Head-frame origin in structure coordinates, mm, shape (3,) (the pose's)."""
        return self.pose.translation

    @property
    def covariance(self) -> np.ndarray | None:
        """Of (rotation vector perturbation in the structure frame, rad; translation, mm), shape (6, 6).

        ``R_true = exp([w]x) R``; None for the reference methods (the pose's).
        """
        return self.pose.covariance

    @property
    def R(self) -> np.ndarray:
        """Rotation matrix, head to structure (the pose's)."""
        return self.pose.R

    @property
    def T(self) -> np.ndarray:
        """Translation, mm (the pose's)."""
        return self.pose.T

    @property
    def excluded(self) -> list:
        """Names of the targets excluded from the final fit (outliers)."""
        return [n for n, o in zip(self.names, self.outlier) if o]

    @property
    def rms_residual_input(self) -> float:
        """Rms of the input residuals of the targets kept in the fit, scanner input unit (NaN if none)."""
        r = self.residual_input[~self.outlier]
        return float(np.sqrt(np.mean(r**2))) if r.size else float("nan")

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviations (rotation vector rad x3, translation mm x3)."""
        return None if self.covariance is None else np.sqrt(np.diag(self.covariance))

    def head_to_structure(self, points_head: ArrayLike) -> np.ndarray:
        """Map head-frame points to the structure frame, by the estimated pose.

        Parameters
        ----------
        points_head : array_like, shape (n, 3)
            Points in the head frame, mm.

        Returns
        -------
        ndarray, shape (n, 3)
            The same points in the structure frame, mm.
        """
        return self.pose.head_to_structure(points_head)

    def structure_to_head(self, points: ArrayLike) -> np.ndarray:
        """Map structure-frame points to the head frame, by the estimated pose.

        Parameters
        ----------
        points : array_like, shape (n, 3)
            Points in the structure frame, mm.

        Returns
        -------
        ndarray, shape (n, 3)
            The same points in the head frame, mm.
        """
        return self.pose.structure_to_head(points)

    def to_dict(self) -> dict:
        """Give the result as ``sldv pose --format json`` prints it: everything :meth:`summary` shows.

        Returns
        -------
        dict
            The method, scanner, ``R``, ``T``, their ``std`` and ``covariance``, fit statistics,
            calibration, warnings, plausibility, and per target its residuals and outlier test.
            Numbers that are not finite (an untested ``outlier_sigma``, an infinite condition
            number) are ``None``, so that the output is strict JSON.
        """
        cov = None if self.covariance is None else self.covariance.tolist()
        std = self.std
        return {
            "method": self.method,
            "scanner": {
                "preset": self.scanner.preset,
                "separation_mm": float(self.scanner.separation_mm),
                "input_unit": self.scanner.input_unit,
            },
            "R": self.R.tolist(),
            "T": self.translation.tolist(),
            "std": None if std is None else {"rotation_rad": std[:3].tolist(), "translation_mm": std[3:].tolist()},
            "rms_residual_input": _finite_or_none(self.rms_residual_input),
            "rms_miss_rad": _finite_or_none(self.rms_miss_rad),
            "condition_number": _finite_or_none(self.condition_number),
            "input_sigma": _finite_or_none(self.input_sigma),
            "covariance": cov,
            "calibration": {
                name: {
                    "value": float(c["value"]),
                    "std": _finite_or_none(c["std"]),
                    "determined": bool(c["determined"]),
                }
                for name, c in self.calibration.items()
            },
            "excluded": self.excluded,
            "warnings": list(self.warnings),
            "plausible": bool(self.plausible),
            "implausible_reason": self.implausible_reason,
            "targets": [
                {
                    "name": n,
                    "residual_input": self.residual_input[k].tolist(),
                    "residual_mm": float(self.residual_mm[k]),
                    "point_error_mm": float(self.point_error_mm[k]),
                    "outlier_sigma": _finite_or_none(self.outlier_sigma[k]),
                    "outlier": bool(self.outlier[k]),
                }
                for k, n in enumerate(self.names)
            ],
        }

    def summary(self) -> str:
        """Say the result as a readable table (``sldv pose`` without ``--format json``).

        Returns
        -------
        str
            The pose with its standard deviations, the fit statistics, then one line per target
            (input and distance residuals, outlier sigma and flag), the warnings last.
        """
        unit = self.scanner.input_unit
        R, T = self.R, self.translation
        std = self.std
        lines = [
            f"method: {self.method}    scanner: {self.scanner.preset}, separation {self.scanner.separation_mm:.4g} mm"
        ]
        lines.append(
            "T (mm):  "
            + "  ".join(f"{t:12.4f}" for t in T)
            + ("" if std is None else "   +- " + "  ".join(f"{s:.3g}" for s in std[3:]))
        )
        for k in range(3):
            lines.append(("R:       " if k == 0 else "         ") + "  ".join(f"{x:12.6f}" for x in R[k]))
        if std is not None:
            lines.append(f"rotation std (deg): {', '.join(f'{np.degrees(s):.3g}' for s in std[:3])}")
        lines.append(
            f"rms residual: {self.rms_residual_input:.4g} {unit}    condition number: {self.condition_number:.3g}"
        )
        for name, c in self.calibration.items():
            flag = "" if c["determined"] else "   (not determined by these data)"
            lines.append(f"calibrated {name}: {c['value']:.6g} +- {c['std']:.3g}{flag}")
        lines.append("")
        lines.append(f"{'target':>10} {'res x':>11} {'res y':>11} {'res mm':>9} {'pt err mm':>10} {'sigma':>7}  flag")
        for k, n in enumerate(self.names):
            rx, ry = self.residual_input[k]
            sig = "" if np.isnan(self.outlier_sigma[k]) else f"{self.outlier_sigma[k]:7.2f}"
            lines.append(
                f"{n:>10} {rx:11.3e} {ry:11.3e} {self.residual_mm[k]:9.4f} "
                f"{self.point_error_mm[k]:10.4f} {sig:>7}  {'OUTLIER' if self.outlier[k] else ''}"
            )
        if self.excluded:
            lines.append(f"excluded from the fit: {', '.join(self.excluded)}")
        for w in self.warnings:
            lines.append(f"warning: {w}")
        if not self.plausible:
            lines.append(f"warning: implausible pose: {self.implausible_reason}")
        return "\n".join(lines)


def _finite_or_none(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _implausible(res: PoseResult) -> str:
    """Why a fit cannot be a registration of these targets ("" if it can); see PoseResult.plausible."""
    n, kept = len(res.names), int((~res.outlier).sum())
    if kept < n - kept:
        return (
            f"{n - kept} of the {n} targets disagree with the fit of the others: the coordinates and inputs "
            "may not belong to the same targets"
        )
    miss = res.rms_miss_rad
    if not miss <= PLAUSIBLE_MISS_RAD:
        return (
            f"the beams miss their targets by {1e3 * miss:.3g} mrad rms (a registration misses by under "
            f"{1e3 * PLAUSIBLE_MISS_RAD:g} mrad): the inputs may not belong to these coordinates or to this scanner"
        )
    return ""
