"""Self-calibration of one scanner from several head placements.

Each placement brings its own pose (6 parameters); the scanner's separation,
gains and offsets are shared. Poses are initialised one by one with the ml
method, then everything is refined jointly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..exceptions import ConvergenceError, InputError
from ._estimate import estimate_pose
from ._ml import CALIBRATION_PARAMETERS, Block, State, calibration_names, with_params
from ._options import PoseOptions
from ._pose import PoseResult
from ._scanner import Scanner
from ._selfcal import fit_calibration
from ._targets import TargetSet

__all__ = ["calibrate_scanner", "CalibrationResult"]


@dataclass
class CalibrationResult:
    """Jointly estimated scanner parameters and the placements' poses.

    Parameters
    ----------
    scanner : Scanner
        The calibrated scanner (undetermined parameters keep their nominal values).
    parameters : dict
        ``{name: {"value", "std", "determined"}}`` for each requested parameter.
    poses : list of PoseResult
        Per placement, refitted with the calibrated scanner.
    rms_residual_input : float
        Rms input residual over all placements' targets in the fit, scanner input unit.
    warnings : list of str, optional
        What the fit noticed (the parameters these data cannot determine).
    """

    scanner: Scanner
    parameters: dict
    poses: list
    rms_residual_input: float
    warnings: list = field(default_factory=list)


def calibrate_scanner(
    scanner: Scanner,
    placements: Iterable[TargetSet | tuple[ArrayLike, ArrayLike]],
    *,
    parameters: Sequence[str] = ("separation", "gain_x", "gain_y"),
    input_sigma: float | tuple[float, float] | None = None,
    detect_outliers: bool = True,
) -> CalibrationResult:
    """Estimate scanner parameters shared by several placements of one head.

    Parameters
    ----------
    scanner : Scanner
        Nominal scanner model (the starting point).
    placements : sequence of (points, inputs) pairs or TargetSet
        Registration data of each placement: structure coordinates (n, 3) mm
        and the inputs (n, 2) that hit them.
    parameters : sequence of str
        From ``separation, gain_x, gain_y, offset_x, offset_y``.
    input_sigma : float or (float, float), optional
        Input noise standard deviation per axis, scanner input unit; estimated from the residuals
        if omitted.
    detect_outliers : bool
        Set aside the targets of each placement that disagree with the others (see
        :func:`~sldv_core.pose.estimate_pose`).

    Returns
    -------
    CalibrationResult
        The calibrated scanner, each parameter's value and standard deviation, and the
        placements' poses refitted with it.

    Warns
    -----
    CalibrationWarning
        For each parameter the data cannot determine; it keeps its nominal value.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> true = Scanner.from_preset("chen-zhu-2016", gain_deg_per_unit=(1.01, 0.99))
    >>> rng = np.random.default_rng(1)
    >>> data = []
    >>> for k in range(3):
    ...     x = rng.uniform(-8, 8, (12, 2))
    ...     head = true.points(x, rng.uniform(1500, 3000, 12))
    ...     R = Rotation.from_euler("z", 40 * k, degrees=True)
    ...     data.append((R.apply(head) + [0, 0, 100.0 * k], x))
    >>> nominal = Scanner.from_preset("chen-zhu-2016")
    >>> res = calibrate_scanner(nominal, data, parameters=("gain_x", "gain_y"))
    >>> np.round(res.scanner.gain_deg_per_unit, 6).tolist()
    [1.01, 0.99]
    """
    if not isinstance(scanner, Scanner):
        raise InputError(f"scanner must be a Scanner; got {type(scanner).__name__}")
    params = calibration_names(parameters)
    if not params:
        raise InputError("parameters is empty: name at least one of " + ", ".join(CALIBRATION_PARAMETERS))
    data = []
    for k, item in enumerate(placements):
        pts, ins, names = (item.points, item.inputs, item.names) if hasattr(item, "points") else (*item, None)
        data.append((v.as_points(pts, f"placements[{k}] points"), v.as_inputs(ins, f"placements[{k}] inputs"), names))
    if not data:
        raise InputError("calibrate_scanner needs at least one placement")
    sig = v.input_sigma(input_sigma)
    known = input_sigma is not None
    fit = PoseOptions(input_sigma=input_sigma, detect_outliers=detect_outliers)
    firsts: list[PoseResult] = [estimate_pose(scanner, P, X, names=names, options=fit) for P, X, names in data]
    blocks = [Block(P, X, sig, None, ~r.outlier) for (P, X, _), r in zip(data, firsts)]
    n_res = 2 * sum(int(b.mask.sum()) for b in blocks)
    if n_res - 6 * len(blocks) - len(params) < 1:
        raise InputError(
            f"{len(params)} calibration parameter(s) and {len(blocks)} pose(s) need more targets "
            f"than the {n_res // 2} available"
        )
    state = State([r.R for r in firsts], [r.translation for r in firsts], np.zeros(0))
    problem, sol, report, msgs = fit_calibration(
        scanner, blocks, params, state, known=known, subject=f"the {len(blocks)} placement(s)", stacklevel=2
    )
    if not sol.converged:
        raise ConvergenceError(f"joint calibration did not converge in {sol.iterations} iterations")
    free = problem.calibrate
    calibrated = scanner.replace(**_scanner_fields(with_params(scanner, tuple(free), sol.state.calib if free else [])))
    poses = [estimate_pose(calibrated, P, X, names=names, options=fit) for P, X, names in data]
    res = np.concatenate([p.residual_input[~p.outlier].ravel() for p in poses])
    return CalibrationResult(calibrated, {c: report[c] for c in params}, poses, float(np.sqrt(np.mean(res**2))), msgs)


def _scanner_fields(sc: Scanner) -> dict:
    return dict(separation_mm=sc.separation_mm, gain_deg_per_unit=sc.gain_deg_per_unit, offset_deg=sc.offset_deg)
