"""Joint fit of poses and scanner parameters, dropping the parameters the data cannot determine.

Shared by :func:`sldv_core.estimate_pose` (one placement) and
:func:`sldv_core.calibrate_scanner` (several placements of one head).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..exceptions import CalibrationWarning
from ._ml import Problem, State, covariance, get_param, residual_scale2, solve

# A calibration parameter counts as determined when its standard deviation is
# below max(relative * |value|, absolute): mm for the separation, deg per unit
# for the gains, deg for the offsets.
_TOLERANCE = {"separation": (0.1, 1.0), "gain": (0.01, 1e-3), "offset": (0.0, 0.05)}


def tolerance(name: str, value: float) -> float:
    rel, ab = _TOLERANCE[name.split("_")[0]]
    return max(rel * abs(value), ab)


def least_determined(J: np.ndarray, n_pose: int, n_calib: int) -> int:
    """Index (among the calibration parameters) of the one the data determine least, from J alone.

    For a singular or nearly singular fit, where no standard deviation is finite: the parameter
    with the largest share of the weakest direction of the column-scaled Jacobian (its last right
    singular vector). A column of zeros (a parameter the data never see) comes first. Deciding by
    this direction, not by the order of the parameters, keeps the parameters the data do determine
    on every BLAS build.
    """
    cal = J[:, n_pose : n_pose + n_calib]
    norms = np.linalg.norm(J, axis=0)
    if np.any(norms[n_pose : n_pose + n_calib] == 0):
        return int(np.argmin(np.linalg.norm(cal, axis=0)))
    safe = np.where(norms > 0, norms, 1.0)
    _, _, vt = np.linalg.svd(J / safe, full_matrices=False)
    return int(np.argmax(np.abs(vt[-1, n_pose : n_pose + n_calib])))


def fit_calibration(
    scanner,
    blocks,
    params,
    state: State,
    *,
    known: bool,
    max_iterations: int = 200,
    subject: str = "the registration data",
    stacklevel: int = 2,
):
    """Fit with ``params`` free; drop, one at a time, those whose std exceeds its tolerance.

    Returns (problem, solution, report, messages): the final problem and its solution
    (calibrated parameters in ``solution.state.calib``), ``{name: {"value", "std",
    "determined"}}`` and the warnings issued.
    """
    free = list(params)
    report: dict = {}
    msgs: list[str] = []
    n_res = 2 * sum(int(b.mask.sum()) for b in blocks)
    values = {c: get_param(scanner, c) for c in free}
    while free:
        problem = Problem(scanner, blocks, tuple(free))
        sol = solve(
            problem, State(state.R, state.T, np.array([values[c] for c in free])), max_iterations=max_iterations
        )
        cov, _ = covariance(sol.jacobian, residual_scale2(sol.cost, n_res - problem.n_params, known))
        std = np.full(len(free), np.inf) if cov is None else np.sqrt(np.diag(cov)[problem.n_pose :])
        bad = [k for k, c in enumerate(free) if not std[k] <= tolerance(c, sol.state.calib[k])]
        if not bad and sol.converged:
            for k, c in enumerate(free):
                report[c] = {"value": float(sol.state.calib[k]), "std": float(std[k]), "determined": True}
            return problem, sol, report, msgs
        # not converged with every std within tolerance: the least well determined one goes (when the
        # fit is singular every std is inf, and the Jacobian's weakest direction names it instead)
        if cov is None:
            worst = least_determined(sol.jacobian, problem.n_pose, len(free))
        else:
            worst = max(bad or range(len(free)), key=lambda k: std[k] / tolerance(free[k], sol.state.calib[k]))
        c = free.pop(worst)
        nominal = get_param(scanner, c)
        msg = (
            f"{subject} cannot determine the scanner's {c} (standard deviation {std[worst]:.3g}, "
            f"needs <= {tolerance(c, nominal):.3g}); kept its nominal value {nominal:.6g}"
        )
        msgs.append(msg)
        warnings.warn(msg, CalibrationWarning, stacklevel=stacklevel + 1)
        report[c] = {"value": nominal, "std": float(std[worst]), "determined": False}
        # warm start the remaining parameters and the poses from this fit
        values.update({name: float(val) for name, val in zip(problem.calibrate, sol.state.calib)})
        values[c] = nominal
        state = sol.state
    problem = Problem(scanner, blocks)
    return problem, solve(problem, State(state.R, state.T, np.zeros(0)), max_iterations=max_iterations), report, msgs


def determined_subset(scanner, block, params, state, known: bool, max_iterations: int = 200) -> tuple:
    """Those of ``params`` the targets in ``block`` determine (silently; () if the pose alone must do)."""
    if len(params) <= 1:
        return ()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        _, sol, report, _ = fit_calibration(scanner, [block], params, state, known=known, max_iterations=max_iterations)
    keep = tuple(c for c in params if report[c]["determined"])
    return keep if sol.converged and len(keep) < len(params) else ()
