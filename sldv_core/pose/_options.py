"""The settings of the ``ml`` pose fit: frozen, checked when made."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import InputError, ShapeMismatchError
from ._ml import calibration_names

__all__ = ["PoseOptions"]


@dataclass(frozen=True)
class PoseOptions:
    """Settings of the ``ml`` fit of :func:`~sldv_core.pose.estimate_pose`: noise model, outliers, calibration.

    :func:`~sldv_core.pose.estimate_pose` takes the targets and what belongs to
    each target (``names``, ``initial_ranges``, ``target_sigma_mm``: they can
    only be checked against the targets) as arguments, and the choice of
    method; how the ``ml`` fit treats them is here, the same for any targets,
    so one object serves a whole campaign. Values are checked when the object
    is made, and it is frozen: change one with :func:`dataclasses.replace`.
    The reference methods use none of these (``calibrate`` is refused with them).

    Parameters
    ----------
    input_sigma : float or (float, float) or None
        Input noise standard deviation per axis, in the scanner's input unit
        (> 0). None (the default): equal on both axes and estimated from the
        residuals.
    detect_outliers : bool
        Find targets that disagree with the others and refit without them.
    outlier_alpha : float
        Significance level of the outlier test (Bonferroni-corrected over
        targets), in ``(0, 1)``.
    calibrate : str or sequence of str
        Scanner parameters to estimate with the pose, from ``separation,
        gain_x, gain_y, offset_x, offset_y``; kept as a tuple.
    max_iterations : int
        Iteration limit of the fit (>= 1).

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``PoseOptions.<field>``
        (:class:`~sldv_core.exceptions.ShapeMismatchError` for an ``input_sigma`` of
        neither one nor two numbers).

    Examples
    --------
    >>> import dataclasses
    >>> opt = PoseOptions(input_sigma=5e-4, calibrate="gain_x")
    >>> opt.calibrate, dataclasses.replace(opt, detect_outliers=False).input_sigma
    (('gain_x',), 0.0005)
    >>> PoseOptions(outlier_alpha=1.5)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: PoseOptions.outlier_alpha must be a number in (0, 1); got 1.5
    """

    input_sigma: float | tuple[float, float] | None = None
    detect_outliers: bool = True
    outlier_alpha: float = 1e-3
    calibrate: tuple[str, ...] | Sequence[str] | str = ()
    max_iterations: int = 200

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_sigma", _input_sigma(self.input_sigma))
        d = self.detect_outliers
        if not isinstance(d, (bool, np.bool_)):
            raise InputError(f"PoseOptions.detect_outliers must be True or False; got {d!r}")
        object.__setattr__(self, "detect_outliers", bool(d))
        a = self.outlier_alpha
        if isinstance(a, (bool, np.bool_, str, bytes)) or not _is_number(a) or not 0 < float(a) < 1:
            raise InputError(f"PoseOptions.outlier_alpha must be a number in (0, 1); got {a!r}")
        object.__setattr__(self, "outlier_alpha", float(a))
        c = self.calibrate
        if c is None or not isinstance(c, (str, Sequence)):
            raise InputError(f"PoseOptions.calibrate must be a parameter name or a sequence of them; got {c!r}")
        try:
            names = calibration_names(c)
        except InputError as e:
            raise InputError(f"PoseOptions.calibrate: {e}") from None
        object.__setattr__(self, "calibrate", names)
        m = self.max_iterations
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, (int, np.integer)) or m < 1:
            raise InputError(f"PoseOptions.max_iterations must be an integer >= 1; got {m!r}")
        object.__setattr__(self, "max_iterations", int(m))


def _is_number(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _input_sigma(value) -> float | tuple[float, float] | None:
    """None, one float or two: the forms :func:`sldv_core.validation.input_sigma` turns into the same (2,) array."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise InputError(f"PoseOptions.input_sigma must be a positive number or two; got {value!r}")
    try:
        s = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"PoseOptions.input_sigma must be a positive number or two; got {value!r}") from None
    if s.shape not in ((), (1,), (2,)):
        raise ShapeMismatchError(
            f"PoseOptions.input_sigma must be one number or one per axis (X, Y); got shape {s.shape}"
        )
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError(f"PoseOptions.input_sigma must be positive and finite; got {value!r}")
    s = s.reshape(-1)
    return float(s[0]) if len(s) == 1 else (float(s[0]), float(s[1]))
