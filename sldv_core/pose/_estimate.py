"""Pose estimation: a head's pose from registration targets, by the ``ml`` method or the published ones.

docs/models.md section 2: ``ml`` (the default) is the maximum-likelihood pose in input space, with
outlier detection and optional self-calibration; ``zeng-1996`` and ``chen-zhu-2016`` are the
published reference methods.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import CalibrationWarning, ConvergenceError, InputError, MissingRangesError, ShapeMismatchError
from ._initial import best_candidate, trimmed_size
from ._ml import (
    Block,
    Problem,
    State,
    covariance,
    get_param,
    outlier_statistics,
    residual_scale2,
    solve,
)
from ._options import PoseOptions
from ._pose import Pose, PoseResult
from ._reference import reference_pose
from ._scanner import Scanner
from ._selfcal import determined_subset, fit_calibration

__all__ = ["estimate_pose", "METHODS"]

METHODS = ("ml", "zeng-1996", "chen-zhu-2016")


def estimate_pose(
    scanner: Scanner,
    points: ArrayLike,
    inputs: ArrayLike,
    *,
    method: str = "ml",
    initial_ranges: float | ArrayLike | None = None,
    names: Sequence[str] | None = None,
    target_sigma_mm: float | ArrayLike | None = None,
    options: PoseOptions | None = None,
) -> PoseResult:
    """Estimate the pose of a head from >= 4 registration targets.

    The arguments are the targets and what belongs to each of them (``names``,
    ``initial_ranges``, ``target_sigma_mm``: one value per target, checked
    against the targets), and the method, which picks the estimator and
    whether range guesses are needed. How the ``ml`` fit treats the targets
    (its noise model, outlier test, self-calibration and iteration limit) is in
    ``options``: settings that do not depend on which targets are given, so one
    :class:`PoseOptions` serves every placement of a campaign; the reference
    methods use none of them.

    Parameters
    ----------
    scanner : Scanner
        The head's scanner model (the starting point when calibrating).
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
    target_sigma_mm : float or array_like (n,) or (n, 3), optional
        Uncertainty of the target coordinates, mm (ml; with ``options.input_sigma``).
    options : PoseOptions, optional
        Input noise, outlier detection, self-calibration and iteration limit of
        the ml fit (default ``PoseOptions()``).

    Returns
    -------
    PoseResult
        The pose (head to structure) with its covariance (ml) and per-target diagnostics.

    Raises
    ------
    InputError
        Fewer than 4 targets (or too few for the calibration asked), malformed or inconsistent
        inputs, inputs outside the scanner's limits (:class:`InputOutOfRangeError`).
    MissingRangesError
        A reference method without ``initial_ranges``.
    ConvergenceError
        No pose fits the targets.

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
    >>> cal = estimate_pose(sc, points, inputs, options=PoseOptions(input_sigma=1e-3, calibrate="gain_x"))
    >>> list(cal.calibration), round(cal.calibration["gain_x"]["value"], 6)
    (['gain_x'], 1.0)
    """
    opt = PoseOptions() if options is None else options
    if not isinstance(opt, PoseOptions):
        raise InputError(f"options must be a PoseOptions; got {type(opt).__name__}")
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
        if opt.calibrate:
            raise InputError(f"self-calibration is available with method='ml' only, not {method!r}")
        return _reference(method, scanner, P, X, names, initial_ranges)
    tsig = _target_sigma(target_sigma_mm, n)
    if 2 * n - 6 - len(opt.calibrate) < 1:
        raise InputError(
            f"calibrating {len(opt.calibrate)} parameter(s) with the pose needs at least "
            f"{(len(opt.calibrate) + 7 + 1) // 2} targets; got {n}"
        )
    return _ml(scanner, _Targets(P, X, names, tsig), opt)


@dataclass(frozen=True)
class _Targets:
    """The checked targets of one ml fit: coordinates, inputs, names and coordinate uncertainty (or None)."""

    points: np.ndarray
    inputs: np.ndarray
    names: list
    sigma_mm: np.ndarray | None


def _target_sigma(value, n: int) -> np.ndarray | None:
    if value is None:
        return None
    s = v.as_array(value, "target_sigma_mm")
    if s.shape not in ((), (n,), (n, 3)):
        raise ShapeMismatchError(
            f"target_sigma_mm must be a number, (n,) or (n, 3) with n = {n} targets; got shape {s.shape}"
        )
    s = np.broadcast_to(s[:, None] if s.ndim == 1 else s, (n, 3)).astype(float)
    if np.any(s < 0):
        raise InputError("target_sigma_mm must be non-negative")
    return s


def _ray_distance(head_points: np.ndarray, s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point on each ray to each head-frame point, and the distance."""
    t = np.einsum("ij,ij->i", head_points - s, u)
    foot = s + t[:, None] * u
    return foot, np.linalg.norm(head_points - foot, axis=1)


@dataclass(frozen=True)
class _FitStats:
    """What a fit adds to its pose beyond the residuals :func:`_finish` computes (the ``ml`` fit's)."""

    outlier: np.ndarray | None = None
    outlier_sigma: np.ndarray | None = None
    cov: np.ndarray | None = None
    sigma: float | None = None
    cond: float = np.nan
    iterations: int = 0
    dof: int = 0
    calibration: dict | None = None
    warns: list | None = None


def _finish(method, scanner, P, X, names, R, T, *, used_head=None, ranges=None, stats: _FitStats = _FitStats()):
    """The PoseResult of pose (R, T) for targets P and inputs X: residuals, ranges and ``stats``."""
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
    st = stats
    return PoseResult(
        method=method,
        pose=Pose(Rotation.from_matrix(R), np.array(T, dtype=float), st.cov),
        names=names,
        residual_input=pred - X,
        residual_mm=dist,
        point_error_mm=point_err,
        head_points=used_head,
        ranges_mm=np.asarray(ranges, dtype=float),
        outlier=np.zeros(n, bool) if st.outlier is None else st.outlier,
        outlier_sigma=np.full(n, np.nan) if st.outlier_sigma is None else st.outlier_sigma,
        input_sigma=st.sigma,
        condition_number=st.cond,
        scanner=scanner,
        iterations=st.iterations,
        dof=st.dof,
        calibration=st.calibration or {},
        warnings=st.warns or [],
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
    return _finish(method, scanner, P, X, names, R, T, used_head=q, ranges=L)


def _fit(problem: Problem, state: State, max_iterations: int):
    sol = solve(problem, state, max_iterations=max_iterations)
    if not sol.converged or not np.isfinite(sol.cost):
        raise ConvergenceError(
            f"the maximum-likelihood fit did not converge in {sol.iterations} iterations "
            f"(cost {sol.cost:.3g}); the targets may be inconsistent with any pose"
        )
    return sol


def _scale2(sol, dof: int, known: bool) -> float:
    return residual_scale2(sol.cost, dof, known)


def _ml(scanner, targets: _Targets, opt: PoseOptions):
    P, X, names, tsig = targets.points, targets.inputs, targets.names, targets.sigma_mm
    sig = v.input_sigma(opt.input_sigma)
    known = opt.input_sigma is not None
    detect, calibrate, max_iterations = opt.detect_outliers, opt.calibrate, opt.max_iterations
    n = len(P)
    init = best_candidate(scanner, P, X, 1.0 / sig)
    if init is None:
        raise ConvergenceError(
            "no pose is consistent with any three of the targets: check that coordinates "
            "and inputs belong to the same targets and the same scanner"
        )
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
    threshold = opt.outlier_alpha / n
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
        hint = _gain_hint(scanner, targets, opt, ~block.mask)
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
    stats = _FitStats(
        outlier=~block.mask.copy(),
        outlier_sigma=dist,
        cov=cov,
        sigma=float(np.sqrt(s2) * sig[0]),
        cond=cond,
        iterations=sol.iterations,
        dof=dof,
        calibration=calibration,
        warns=warns,
    )
    return _finish("ml", sc, P, X, names, sol.state.R[0], sol.state.T[0], stats=stats)


def _gain_hint(scanner, targets: _Targets, opt: PoseOptions, excluded) -> str | None:
    """If freeing the gains makes the excluded targets agree, say so: a scale error, not bad targets."""
    names = targets.names
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        try:
            alt = _ml(scanner, targets, dataclasses.replace(opt, detect_outliers=True, calibrate=("gain_x", "gain_y")))
        except ConvergenceError:
            return None
    if alt.outlier.sum() >= excluded.sum():
        return None
    shifted = [
        (c, d)
        for c, d in alt.calibration.items()
        if d["determined"] and abs(d["value"] - get_param(scanner, c)) > 3 * d["std"]
    ]
    if not shifted:
        return None
    bad = ", ".join(n for n, e in zip(names, excluded) if e and not alt.outlier[names.index(n)])
    what = " and ".join(
        f"{c} {d['value']:.5g} +- {d['std']:.2g} (nominal {get_param(scanner, c):.5g})" for c, d in shifted
    )
    return (
        f"targets {bad} agree with the others if the scanner's {what}: this may be a calibration error "
        f"rather than bad targets; try PoseOptions(calibrate={[c for c, _ in shifted]!r})"
    )


def _calibrate(scanner, block, sol, calibrate, known, max_iterations):
    """Refit with scanner parameters free; drop those the data cannot determine."""
    problem, sol, report, msgs = fit_calibration(
        scanner, [block], calibrate, sol.state, known=known, max_iterations=max_iterations, stacklevel=5
    )
    return problem, sol, report, msgs
