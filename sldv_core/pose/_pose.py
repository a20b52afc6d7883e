"""Pose of a scanning head from registration targets.

:func:`estimate_pose` is the entry point; it returns a :class:`PoseResult`
holding the pose (``rotation`` maps head to structure, ``translation`` is the
head-frame origin in structure coordinates, mm) and its diagnostics.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import CalibrationWarning, ConvergenceError, InputError, MissingRangesError, ShapeMismatchError
from ._initial import best_candidate, trimmed_size
from ._ml import (
    Block,
    Problem,
    State,
    calibration_names,
    covariance,
    get_param,
    outlier_statistics,
    residual_scale2,
    solve,
)
from ._reference import reference_pose
from ._scanner import Scanner
from ._selfcal import determined_subset, fit_calibration

__all__ = ["estimate_pose", "Pose", "PoseResult", "METHODS", "pose_parts", "PLAUSIBLE_MISS_RAD"]

METHODS = ("ml", "zeng-1996", "chen-zhu-2016")

#: A pose whose beams miss their targets by more than this rms angle (rad) is implausible. The fits of
#: the papers' data miss by 0.1-0.4 mrad (ml; reference methods up to 4.8 mrad on Zeng's data with its
#: inconsistent row kept), the simulated rigs by at most 0.13 mrad; real coordinates with random inputs
#: by 165-280 mrad.
PLAUSIBLE_MISS_RAD = 0.02


def pose_parts(pose) -> tuple:
    """The rotation and translation of anything posed (a :class:`Pose` or :class:`PoseResult`), checked.

    Parameters
    ----------
    pose : Pose or PoseResult
        Anything with ``.rotation`` (a scipy ``Rotation``) and ``.translation`` (3 finite numbers, mm).

    Returns
    -------
    rotation : scipy.spatial.transform.Rotation
    translation : ndarray, shape (3,)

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
    covariance : ndarray, shape (6, 6), optional
        Of (rotation vector w in the structure frame, rad; translation, mm),
        with ``R_true = exp([w]x) R``.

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
        return self.rotation.as_matrix()

    @property
    def T(self) -> np.ndarray:
        return self.translation

    def head_to_structure(self, points_head) -> np.ndarray:
        """Map head-frame points (mm) to the structure frame."""
        return self.translation + self.rotation.apply(v.as_points(points_head, "points_head"))

    def structure_to_head(self, points) -> np.ndarray:
        """Map structure-frame points (mm) to the head frame."""
        return self.rotation.inv().apply(v.as_points(points) - self.translation)


@dataclass
class PoseResult:
    """A head pose with its diagnostics.

    Attributes
    ----------
    method : str
    rotation : scipy.spatial.transform.Rotation
        Head to structure: ``p_structure = translation + rotation.apply(p_head)``.
    translation : ndarray, shape (3,)
        Head-frame origin in structure coordinates, mm.
    names : list of str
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
    covariance : ndarray, shape (6, 6), or None
        Of (rotation vector perturbation in the structure frame, rad; translation, mm):
        ``R_true = exp([w]x) R``. None for the reference methods.
    sigma_input : float or None
        Input noise standard deviation used for the covariance: the given one,
        or the one estimated from the residuals.
    condition_number : float
        Of the column-scaled Jacobian: large values mean a poorly determined pose.
    scanner : Scanner
        The scanner model used (the self-calibrated one if calibration was requested).
    calibration : dict
        For each self-calibrated parameter: ``{"value", "std", "determined"}``.
    warnings : list of str
        What the fit noticed (undetermined calibration parameters, a gain error that explains outliers).
    plausible : bool
        False when the fit cannot be a registration of these targets: the beams miss the targets
        kept in the fit by more than :data:`PLAUSIBLE_MISS_RAD` rms (angle of ``residual_mm`` seen
        from the head), or more targets are set aside than kept.
    implausible_reason : str
        Why, in one line ("" when plausible).
    """

    method: str
    rotation: Rotation
    translation: np.ndarray
    names: list
    residual_input: np.ndarray
    residual_mm: np.ndarray
    point_error_mm: np.ndarray
    head_points: np.ndarray
    ranges_mm: np.ndarray
    outlier: np.ndarray
    outlier_sigma: np.ndarray
    covariance: np.ndarray | None
    sigma_input: float | None
    condition_number: float
    scanner: Scanner
    iterations: int = 0
    dof: int = 0
    calibration: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    plausible: bool = True
    implausible_reason: str = ""

    def __post_init__(self):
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
    def R(self) -> np.ndarray:
        """Rotation matrix, head to structure."""
        return self.rotation.as_matrix()

    @property
    def T(self) -> np.ndarray:
        return self.translation

    @property
    def excluded(self) -> list:
        return [n for n, o in zip(self.names, self.outlier) if o]

    @property
    def rms_residual_input(self) -> float:
        r = self.residual_input[~self.outlier]
        return float(np.sqrt(np.mean(r**2))) if r.size else float("nan")

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviations (rotation vector rad x3, translation mm x3)."""
        return None if self.covariance is None else np.sqrt(np.diag(self.covariance))

    @property
    def pose(self) -> Pose:
        """The estimate as a :class:`Pose`, with its covariance."""
        return Pose(self.rotation, self.translation, self.covariance)

    def head_to_structure(self, points_head) -> np.ndarray:
        """Map head-frame points (mm) to the structure frame."""
        return self.pose.head_to_structure(points_head)

    def structure_to_head(self, points) -> np.ndarray:
        """Map structure-frame points (mm) to the head frame."""
        return self.pose.structure_to_head(points)

    def to_dict(self) -> dict:
        """The JSON contract of ``sldv pose --format json``: everything :meth:`summary` shows.

        Numbers that are not finite (an untested ``outlier_sigma``, an infinite
        condition number) are ``None``, so that the output is strict JSON.
        """
        cov = None if self.covariance is None else self.covariance.tolist()
        std = self.std
        return {
            "method": self.method,
            "scanner": {"preset": self.scanner.preset, "separation_mm": float(self.scanner.separation_mm),
                        "input_unit": self.scanner.input_unit},
            "R": self.R.tolist(),
            "T": self.translation.tolist(),
            "std": None if std is None else {"rotation_rad": std[:3].tolist(), "translation_mm": std[3:].tolist()},
            "rms_residual_input": _finite_or_none(self.rms_residual_input),
            "rms_miss_rad": _finite_or_none(self.rms_miss_rad),
            "condition_number": _finite_or_none(self.condition_number),
            "sigma_input": _finite_or_none(self.sigma_input),
            "covariance": cov,
            "calibration": {name: {"value": float(c["value"]), "std": _finite_or_none(c["std"]),
                                   "determined": bool(c["determined"])} for name, c in self.calibration.items()},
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
        """A readable table of the pose and the per-target residuals."""
        unit = self.scanner.input_unit
        R, T = self.R, self.translation
        std = self.std
        lines = [f"method: {self.method}    scanner: {self.scanner.preset}, separation "
                 f"{self.scanner.separation_mm:.4g} mm"]
        lines.append("T (mm):  " + "  ".join(f"{t:12.4f}" for t in T)
                     + ("" if std is None else "   +- " + "  ".join(f"{s:.3g}" for s in std[3:])))
        for k in range(3):
            lines.append(("R:       " if k == 0 else "         ") + "  ".join(f"{x:12.6f}" for x in R[k]))
        if std is not None:
            lines.append(f"rotation std (deg): {', '.join(f'{np.degrees(s):.3g}' for s in std[:3])}")
        lines.append(f"rms residual: {self.rms_residual_input:.4g} {unit}    condition number: "
                     f"{self.condition_number:.3g}")
        for name, c in self.calibration.items():
            flag = "" if c["determined"] else "   (not determined by these data)"
            lines.append(f"calibrated {name}: {c['value']:.6g} +- {c['std']:.3g}{flag}")
        lines.append("")
        lines.append(f"{'target':>10} {'res x':>11} {'res y':>11} {'res mm':>9} {'pt err mm':>10} {'sigma':>7}  flag")
        for k, n in enumerate(self.names):
            rx, ry = self.residual_input[k]
            sig = "" if np.isnan(self.outlier_sigma[k]) else f"{self.outlier_sigma[k]:7.2f}"
            lines.append(f"{n:>10} {rx:11.3e} {ry:11.3e} {self.residual_mm[k]:9.4f} "
                         f"{self.point_error_mm[k]:10.4f} {sig:>7}  {'OUTLIER' if self.outlier[k] else ''}")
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
        return (f"{n - kept} of the {n} targets disagree with the fit of the others: the coordinates and inputs "
                "may not belong to the same targets")
    miss = res.rms_miss_rad
    if not miss <= PLAUSIBLE_MISS_RAD:
        return (f"the beams miss their targets by {1e3 * miss:.3g} mrad rms (a registration misses by under "
                f"{1e3 * PLAUSIBLE_MISS_RAD:g} mrad): the inputs may not belong to these coordinates or to this scanner")
    return ""


def estimate_pose(
    scanner: Scanner,
    points,
    inputs,
    *,
    method: str = "ml",
    initial_ranges=None,
    names=None,
    input_sigma=None,
    target_sigma_mm=None,
    detect_outliers: bool = True,
    outlier_alpha: float = 1e-3,
    calibrate=(),
    max_iterations: int = 200,
) -> PoseResult:
    """Estimate the pose of a head from >= 4 registration targets.

    Parameters
    ----------
    scanner : Scanner
    points : array_like, shape (n, 3)
        Target coordinates in the structure frame, mm.
    inputs : array_like, shape (n, 2)
        Scanner inputs that aim at each target.
    method : {"ml", "zeng-1996", "chen-zhu-2016"}
        ``ml`` (default) needs no range guesses; the reference methods do.
    initial_ranges : float or array_like, shape (n,), optional
        Range guesses in mm, for the reference methods.
    names : sequence of str, optional
        Target names used in results and error messages.
    input_sigma : float or (float, float), optional
        Input noise standard deviation per axis. If omitted, equal on both
        axes and estimated from the residuals.
    target_sigma_mm : float or array_like (n,) or (n, 3), optional
        Uncertainty of the target coordinates, mm (needs ``input_sigma``).
    detect_outliers : bool
        Find targets that disagree with the others and refit without them (ml).
    outlier_alpha : float
        Significance level of the outlier test (Bonferroni-corrected over targets).
    calibrate : sequence of str
        Scanner parameters to estimate with the pose (ml), from
        ``separation, gain_x, gain_y, offset_x, offset_y``.

    Returns
    -------
    PoseResult

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> sc = Scanner.from_preset("zeng-1996")
    >>> true_R = Rotation.from_euler("zyx", [30, -10, 5], degrees=True)
    >>> true_T = np.array([100.0, -2000.0, 300.0])
    >>> inputs = np.array([[-8, -6], [7, -5], [6, 8], [-5, 7], [0, 1], [2, -3.0]])
    >>> head = sc.points(inputs, [2500, 2600, 2400, 2550, 2700, 2450])
    >>> points = true_T + true_R.apply(head)
    >>> res = estimate_pose(sc, points, inputs)
    >>> bool(np.allclose(res.translation, true_T, atol=1e-6)), res.excluded
    (True, [])
    """
    if not isinstance(scanner, Scanner):
        raise InputError(f"scanner must be a Scanner; got {type(scanner).__name__}")
    v.choice(method, "pose method", METHODS)
    P = v.as_points(points, "points")
    X = v.as_inputs(inputs, "inputs")
    n = v.same_length(points=P, inputs=X)
    names = v.check_names(names, n)
    v.check_targets(P, X, names)
    scanner.check_limits(X, names)
    if method != "ml":
        if calibration_names(calibrate):
            raise InputError(f"self-calibration is available with method='ml' only, not {method!r}")
        return _reference(method, scanner, P, X, names, initial_ranges)
    sig = v.input_sigma(input_sigma)
    tsig = _target_sigma(target_sigma_mm, n, sig)
    calibrate = calibration_names(calibrate)
    if 2 * n - 6 - len(calibrate) < 1:
        raise InputError(f"calibrating {len(calibrate)} parameter(s) with the pose needs at least "
                         f"{(len(calibrate) + 7 + 1) // 2} targets; got {n}")
    return _ml(scanner, P, X, names, sig, tsig, input_sigma is not None, detect_outliers,
               float(outlier_alpha), calibrate, int(max_iterations))


def _target_sigma(value, n: int, sig) -> np.ndarray | None:
    if value is None:
        return None
    s = v.as_array(value, "target_sigma_mm")
    if s.shape not in ((), (n,), (n, 3)):
        raise ShapeMismatchError(f"target_sigma_mm must be a number, (n,) or (n, 3) with n = {n} targets; "
                                 f"got shape {s.shape}")
    s = np.broadcast_to(s[:, None] if s.ndim == 1 else s, (n, 3)).astype(float)
    if np.any(s < 0):
        raise InputError("target_sigma_mm must be non-negative")
    return s


def _ray_distance(head_points: np.ndarray, s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point on each ray to each head-frame point, and the distance."""
    t = np.einsum("ij,ij->i", head_points - s, u)
    foot = s + t[:, None] * u
    return foot, np.linalg.norm(head_points - foot, axis=1)


def _finish(method, scanner, P, X, names, R, T, used_head, ranges, *, outlier=None, outlier_sigma=None,
            cov=None, sigma=None, cond=np.nan, iterations=0, dof=0, calibration=None, warns=None):
    n = len(P)
    q = (P - T) @ R
    pred, _ = scanner.unchecked_inverse(q)
    s, u = scanner.unchecked_rays(X)
    foot, dist = _ray_distance(q, s, u)
    if used_head is None:
        used_head = foot
    if ranges is None:
        ranges = np.einsum("ij,ij->i", q - s, u)
    point_err = np.linalg.norm(P - (T + used_head @ R.T), axis=1)
    return PoseResult(
        method=method, rotation=Rotation.from_matrix(R), translation=np.array(T, dtype=float), names=names,
        residual_input=pred - X, residual_mm=dist, point_error_mm=point_err, head_points=used_head,
        ranges_mm=np.asarray(ranges, dtype=float),
        outlier=np.zeros(n, bool) if outlier is None else outlier,
        outlier_sigma=np.full(n, np.nan) if outlier_sigma is None else outlier_sigma,
        covariance=cov, sigma_input=sigma, condition_number=cond, scanner=scanner, iterations=iterations,
        dof=dof, calibration=calibration or {}, warnings=warns or [],
    )


def _reference(method, scanner, P, X, names, initial_ranges):
    if initial_ranges is None:
        raise MissingRangesError(
            f"method {method!r} needs initial_ranges (mm; a tape-measured guess per target or one number "
            "for all); method='ml' needs none"
        )
    L0 = v.per_target(initial_ranges, "initial_ranges", len(P))
    if np.any(L0 <= 0):
        raise InputError("initial_ranges must be positive (mm)")
    R, T, L, q = reference_pose(method, scanner, P, X, L0)
    return _finish(method, scanner, P, X, names, R, T, q, L)


def _fit(problem: Problem, state: State, max_iterations: int):
    sol = solve(problem, state, max_iterations=max_iterations)
    if not sol.converged or not np.isfinite(sol.cost):
        raise ConvergenceError(f"the maximum-likelihood fit did not converge in {sol.iterations} iterations "
                               f"(cost {sol.cost:.3g}); the targets may be inconsistent with any pose")
    return sol


def _scale2(sol, dof: int, known: bool) -> float:
    return residual_scale2(sol.cost, dof, known)


def _ml(scanner, P, X, names, sig, tsig, known, detect, alpha, calibrate, max_iterations):
    n = len(P)
    init = best_candidate(scanner, P, X, 1.0 / sig)
    if init is None:
        raise ConvergenceError("no pose is consistent with any three of the targets: check that coordinates "
                               "and inputs belong to the same targets and the same scanner")
    R0, T0, r2 = init
    mask = np.zeros(n, bool)
    order = np.sort(r2)
    if detect and n >= 5 and order[-1] > 100.0 * max(order[n // 2], 1e-300):
        # some target stands far out: start from the best-agreeing ones, add back the consistent
        mask[np.argsort(r2)[: trimmed_size(n)]] = True
    else:
        mask[:] = True
    block = Block(P, X, sig, tsig, mask)
    # calibration parameters are free during the outlier search, so that a scanner
    # error is not mistaken for bad targets
    search = calibrate
    problem = Problem(scanner, [block], search)
    state = State([R0], [T0], np.array([get_param(scanner, c) for c in search]))
    seen = set()
    threshold = alpha / n
    dist = np.full(n, np.nan)
    while True:
        try:
            sol = _fit(problem, state, max_iterations)
        except ConvergenceError:
            if not search:
                raise
            # some calibration parameter is not determined by these targets, so the fit wanders along
            # a flat direction: search the outliers with the parameters they can determine (the pose
            # alone if that fails too); _calibrate then warns about the others and keeps them nominal
            search = determined_subset(scanner, block, search, State([R0], [T0], np.zeros(0)), known, max_iterations)
            problem = Problem(scanner, [block], search)
            state = State(state.R, state.T, np.array([get_param(scanner, c) for c in search]))
            seen.clear()
            continue
        state = sol.state
        if not (detect and n >= 5):
            break
        key = mask.tobytes()
        if key in seen:
            break
        seen.add(key)
        dist, pval = outlier_statistics(problem, sol, known)
        members = np.nonzero(mask)[0]
        worst = members[np.argmin(pval[members])]
        if mask.sum() > 4 and pval[worst] < threshold:
            mask[worst] = False
            continue
        back = (~mask) & (pval >= threshold)
        if back.any():
            mask[back] = True
            continue
        break
    warns = []
    calibration = {}
    if calibrate:
        problem, sol, calibration, warns = _calibrate(scanner, block, sol, calibrate, known, max_iterations)
        calibration = {c: calibration[c] for c in calibrate}  # in the order asked for
    elif detect and not block.mask.all() and 2 * n - 8 >= 4:
        hint = _gain_hint(scanner, P, X, names, sig, tsig, known, alpha, max_iterations, ~block.mask)
        if hint:
            warns.append(hint)
    m = int(block.mask.sum())
    dof = 2 * m - problem.n_params
    s2 = _scale2(sol, dof, known)
    cov, cond = covariance(sol.jacobian, s2)
    sc = problem.scanner_for(sol.state)
    if problem.calibrate and cov is not None:
        for k, name in enumerate(problem.calibrate):
            calibration[name]["std"] = float(np.sqrt(cov[6 + k, 6 + k]))
        cov = cov[:6, :6]
    return _finish("ml", sc, P, X, names, sol.state.R[0], sol.state.T[0], None, None,
                   outlier=~block.mask.copy(), outlier_sigma=dist, cov=cov, sigma=float(np.sqrt(s2) * sig[0]),
                   cond=cond, iterations=sol.iterations, dof=dof, calibration=calibration, warns=warns)


def _gain_hint(scanner, P, X, names, sig, tsig, known, alpha, max_iterations, excluded) -> str | None:
    """If freeing the gains makes the excluded targets agree, say so: a scale error, not bad targets."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        try:
            alt = _ml(scanner, P, X, names, sig, tsig, known, True, alpha, ("gain_x", "gain_y"), max_iterations)
        except ConvergenceError:
            return None
    if alt.outlier.sum() >= excluded.sum():
        return None
    shifted = [(c, d) for c, d in alt.calibration.items()
               if d["determined"] and abs(d["value"] - get_param(scanner, c)) > 3 * d["std"]]
    if not shifted:
        return None
    bad = ", ".join(n for n, e in zip(names, excluded) if e and not alt.outlier[names.index(n)])
    what = " and ".join(f"{c} {d['value']:.5g} +- {d['std']:.2g} (nominal {get_param(scanner, c):.5g})"
                        for c, d in shifted)
    return (f"targets {bad} agree with the others if the scanner's {what}: this may be a calibration error "
            f"rather than bad targets; try calibrate={[c for c, _ in shifted]!r}")


def _calibrate(scanner, block, sol, calibrate, known, max_iterations):
    """Refit with scanner parameters free; drop those the data cannot determine."""
    problem, sol, report, msgs = fit_calibration(scanner, [block], calibrate, sol.state, known=known,
                                                 max_iterations=max_iterations, stacklevel=5)
    return problem, sol, report, msgs
