"""Maximum-likelihood pose (and scanner calibration) in input space.

The residual of target i is ``g(R^T (p_i - T)) - x_i``: the scanner's inverse
model applied to the target seen from the head, minus the measured inputs,
whitened by the input noise (and, optionally, the target-coordinate noise
propagated through the inverse model: the effective-variance form of the
errors-in-variables likelihood).

Poses are perturbed on the left, ``R <- exp([w]x) R``, with ``T`` in mm, so the
covariance is directly that of (rotation vector in the structure frame, rad;
translation, mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy import special

from .. import validation as v
from ..exceptions import InputError
from ._scanner import Scanner

if TYPE_CHECKING:  # annotations only: _pose imports this module
    from ._pose import Pose

CALIBRATION_PARAMETERS = ("separation", "gain_x", "gain_y", "offset_x", "offset_y")

# Below this (input units) residuals are rounding, not noise: keeps exact data from
# turning numerical dust into "significant" outliers or a zero covariance.
SIGMA_FLOOR = 1e-7


def calibration_names(value) -> tuple[str, ...]:
    """The calibration parameters named by ``value``: a name (``"gain_x"``) or a sequence of names.

    Raises :class:`InputError` for an unknown name or a name given twice.

    Examples
    --------
    >>> calibration_names("gain_x")
    ('gain_x',)
    >>> calibration_names(["gain_x", "separation"])
    ('gain_x', 'separation')
    """

    if value is None:
        return ()
    names = (value,) if isinstance(value, str) else tuple(value)
    seen = set()
    for c in names:
        v.choice(c, "calibration parameter", CALIBRATION_PARAMETERS)
        if c in seen:
            raise InputError(f"calibration parameter {c} is named twice")
        seen.add(c)
    return names


def residual_scale2(cost: float, dof: int, known: bool) -> float:
    """Squared residual scale: 1 when the input noise is given, else cost / dof (floored)."""
    if known:
        return 1.0
    return max(cost / dof, SIGMA_FLOOR**2) if dof > 0 else SIGMA_FLOOR**2


def get_param(sc: Scanner, name: str) -> float:
    """The current value of calibration parameter ``name`` (one of :data:`CALIBRATION_PARAMETERS`) of ``sc``."""
    if name == "separation":
        return sc.separation_mm
    axis = 0 if name.endswith("_x") else 1
    return sc.gain_deg_per_unit[axis] if name.startswith("gain") else sc.offset_deg[axis]


def with_params(sc: Scanner, names, values) -> Scanner:
    """A copy of ``sc`` with the calibration parameters ``names`` set to ``values`` (no validation: solver values)."""
    if not names:
        return sc
    sep = sc.separation_mm
    gain = list(sc.gain_deg_per_unit)
    off = list(sc.offset_deg)
    for n, val in zip(names, values):
        if n == "separation":
            sep = float(val)
        elif n.startswith("gain"):
            gain[0 if n.endswith("_x") else 1] = float(val)
        else:
            off[0 if n.endswith("_x") else 1] = float(val)
    # bypass validation in the inner loop: values come from the solver
    new = object.__new__(Scanner)
    for f, val in (
        ("preset", sc.preset),
        ("separation_mm", abs(sep)),
        ("offset_deg", tuple(off)),
        ("gain_deg_per_unit", tuple(gain)),
        ("input_limits", sc.input_limits),
        ("input_unit", sc.input_unit),
        ("name", sc.name),
    ):
        object.__setattr__(new, f, val)
    return new


@dataclass
class Block:
    """The targets of one head placement."""

    points: np.ndarray
    inputs: np.ndarray
    input_sigma: np.ndarray  # (2,)
    target_sigma: np.ndarray | None = None  # (n, 3) mm or None
    mask: np.ndarray = field(default=None)  # targets in the fit

    def __post_init__(self):
        if self.mask is None:
            self.mask = np.ones(len(self.points), dtype=bool)


@dataclass
class State:
    R: list
    T: list
    calib: np.ndarray


class Problem:
    """Stacked, whitened residuals and Jacobian of one or more placements."""

    def __init__(self, scanner: Scanner, blocks: list[Block], calibrate: tuple[str, ...] = ()):
        self.scanner = scanner
        self.blocks = blocks
        self.calibrate = tuple(calibrate)
        self.n_pose = 6 * len(blocks)
        self.n_params = self.n_pose + len(self.calibrate)

    def scanner_for(self, state: State) -> Scanner:
        return with_params(self.scanner, self.calibrate, state.calib)

    def block_terms(self, b: Block, sc: Scanner, R: np.ndarray, T: np.ndarray, *, all_targets: bool = False):
        """Whitened residuals (n, 2), whitened pose Jacobian (n, 2, 6), whitener (n, 2, 2) or None."""
        p = b.points if all_targets else b.points[b.mask]
        x = b.inputs if all_targets else b.inputs[b.mask]
        v = p - T
        q = v @ R
        pred, _ = sc.unchecked_inverse(q)
        r = pred - x
        G = sc.unchecked_inverse_jacobian(q) @ R.T  # d inputs / d p, (n, 2, 3)
        J = np.empty(G.shape[:-1] + (6,))
        # row a of G [v]x is G_a x v
        J[..., 0] = G[..., 1] * v[:, None, 2] - G[..., 2] * v[:, None, 1]
        J[..., 1] = G[..., 2] * v[:, None, 0] - G[..., 0] * v[:, None, 2]
        J[..., 2] = G[..., 0] * v[:, None, 1] - G[..., 1] * v[:, None, 0]
        J[..., 3:] = -G
        W = None
        if b.target_sigma is not None:
            ts = b.target_sigma if all_targets else b.target_sigma[b.mask]
            C = np.einsum("nai,ni,nbi->nab", G, ts**2, G)
            C[:, 0, 0] += b.input_sigma[0] ** 2
            C[:, 1, 1] += b.input_sigma[1] ** 2
            W = np.linalg.inv(np.linalg.cholesky(C))
            r = np.einsum("nab,nb->na", W, r)
            J = np.einsum("nab,nbk->nak", W, J)
        else:
            r = r / b.input_sigma
            J = J / b.input_sigma[:, None]
        return r, J, W, q, pred

    def evaluate(self, state: State, *, jacobian: bool = True):
        sc = self.scanner_for(state)
        rs, Js = [], []
        for k, b in enumerate(self.blocks):
            r, J, W, q, _ = self.block_terms(b, sc, state.R[k], state.T[k])
            rs.append(r.reshape(-1))
            if jacobian:
                full = np.zeros((r.size, self.n_params))
                full[:, 6 * k : 6 * k + 6] = J.reshape(-1, 6)
                for c, name in enumerate(self.calibrate):
                    full[:, self.n_pose + c] = self._calib_column(sc, name, state.calib[c], q, b, W)
                Js.append(full)
        r = np.concatenate(rs)
        return (r, np.vstack(Js)) if jacobian else (r, None)

    def _calib_column(self, sc, name, value, q, b, W):
        h = 1e-4 if name == "separation" else (1e-6 * max(abs(value), 1e-3) if name.startswith("gain") else 1e-6)
        plus = with_params(sc, (name,), (value + h,)).unchecked_inverse(q)[0]
        minus = with_params(sc, (name,), (value - h,)).unchecked_inverse(q)[0]
        col = (plus - minus) / (2 * h)
        col = np.einsum("nab,nb->na", W, col) if W is not None else col / b.input_sigma
        return col.reshape(-1)

    def retract(self, state: State, step: np.ndarray) -> State:
        Rs, Ts = [], []
        for k in range(len(self.blocks)):
            dw, dt = step[6 * k : 6 * k + 3], step[6 * k + 3 : 6 * k + 6]
            Rs.append(_rodrigues(dw) @ state.R[k])
            Ts.append(state.T[k] + dt)
        return State(Rs, Ts, state.calib + step[self.n_pose :])


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """exp([w]x): the same as Rotation.from_rotvec(w).as_matrix(), without its per-call overhead."""
    theta = float(np.sqrt(w @ w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    return np.eye(3) + (np.sin(theta) / theta) * K + ((1.0 - np.cos(theta)) / theta**2) * (K @ K)


@dataclass
class Solution:
    state: State
    residuals: np.ndarray
    jacobian: np.ndarray
    iterations: int
    converged: bool
    cost: float


#: Stopping criteria of :func:`solve`: the gradient, scaled per parameter, below GRADIENT_TOL; or a step
#: below STEP_TOL (relative); or a step that gains less than COST_GAIN_TOL of the cost. Results compared
#: across builds (another BLAS stops the same fit at a slightly different point) derive their tolerance
#: from these.
GRADIENT_TOL = 1e-10
STEP_TOL = 1e-12
COST_GAIN_TOL = 1e-14


def solve(problem: Problem, state: State, *, max_iterations: int = 200) -> Solution:
    """Levenberg-Marquardt with Marquardt scaling; few parameters, so dense linear algebra."""
    r, J = problem.evaluate(state)
    cost = float(r @ r)
    lam = 1e-8
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):
        H = J.T @ J
        g = J.T @ r
        diag = np.diag(H)
        # stationary to working precision: the gradient, scaled per parameter, vanishes
        if cost < 1e-30 or np.all(np.abs(g) <= GRADIENT_TOL * np.sqrt(diag * cost)):
            converged = True
            break
        d = np.maximum(diag, 1e-30 * max(diag.max(), 1e-300))
        while True:
            try:
                step = -np.linalg.solve(H + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            new = problem.retract(state, step)
            r2, J2 = problem.evaluate(new)
            cost2 = float(r2 @ r2) if np.all(np.isfinite(r2)) else np.inf
            if cost2 <= cost:
                break
            lam *= 10.0
            if lam > 1e16:
                break
        if lam > 1e16:
            converged = True  # no descent direction left: at a minimum to working precision
            break
        small = _step_is_small(problem, step, state)
        gain = cost - cost2
        state, r, J, cost = new, r2, J2, cost2
        if small or (gain <= COST_GAIN_TOL * cost and lam <= 1e-10):
            converged = True
            break
        lam = max(lam / 10.0, 1e-15)
    return Solution(state, r, J, it, converged, cost)


def _step_is_small(problem: Problem, step: np.ndarray, state: State) -> bool:
    for k in range(len(problem.blocks)):
        dw, dt = step[6 * k : 6 * k + 3], step[6 * k + 3 : 6 * k + 6]
        scale = 1.0 + np.linalg.norm(state.T[k])
        if np.linalg.norm(dw) > STEP_TOL or np.linalg.norm(dt) > STEP_TOL * scale:
            return False
    c = step[problem.n_pose :]
    ref = np.abs(state.calib) + 1.0
    return bool(np.all(np.abs(c) <= STEP_TOL * ref))


def covariance(J: np.ndarray, scale2: float) -> tuple[np.ndarray | None, float]:
    """Parameter covariance scale2 (J^T J)^-1 and the condition number of the column-scaled J."""
    norms = np.linalg.norm(J, axis=0)
    if np.any(norms == 0):
        return None, np.inf
    Js = J / norms
    sv = np.linalg.svd(Js, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if not np.isfinite(cond) or cond > 1e14:
        return None, cond
    try:
        inner = np.linalg.inv(Js.T @ Js)
    except np.linalg.LinAlgError:
        return None, np.inf
    cov = scale2 * inner / np.outer(norms, norms)
    if np.any(np.diag(cov) <= 0):  # the inversion lost all precision
        return None, cond
    return 0.5 * (cov + cov.T), cond


def outlier_statistics(problem: Problem, sol: Solution, known: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per target: Mahalanobis distance of its prediction error (in sigma) and its p-value.

    Members of the fit get the deleted residual (as if left out, to first order,
    through the hat matrix); the others their plain prediction error.
    """
    b = problem.blocks[0]
    mask = b.mask
    J = sol.jacobian
    dof = 2 * int(mask.sum()) - problem.n_params
    s2 = residual_scale2(sol.cost, dof, known)
    C0 = np.linalg.pinv(J.T @ J)
    b.mask = np.ones_like(mask)
    try:
        r_all, J_all = problem.evaluate(sol.state)
    finally:
        b.mask = mask
    r_all = r_all.reshape(-1, 2)
    J_all = J_all.reshape(len(mask), 2, -1)
    H = np.einsum("nap,pq,nbq->nab", J_all, C0, J_all)
    sign = np.where(mask, -1.0, 1.0)[:, None, None]
    V = np.eye(2)[None] + sign * H
    # a target of leverage 1 alone fixes some parameter: its deleted residual is undefined
    testable = np.linalg.det(V) > 1e-9
    V = np.where(testable[:, None, None], V, np.eye(2)[None])
    q = np.einsum("na,na->n", r_all, np.linalg.solve(V, r_all[..., None])[..., 0])
    q = np.where(testable, np.maximum(q, 0.0), 0.0)
    if known:
        return np.where(testable, np.sqrt(q), np.nan), np.where(testable, special.chdtrc(2, q), 1.0)
    # members: the scale without them; others: the scale of the fit
    dof_i = np.where(mask, dof - 2, dof)
    s2_i = np.where(mask, (sol.cost - q) / np.maximum(dof_i, 1), s2)
    s2_i = np.maximum(s2_i, SIGMA_FLOOR**2)
    dist = np.sqrt(q / s2_i)
    pval = np.where(dof_i >= 1, special.fdtrc(2, np.maximum(dof_i, 1), q / 2 / s2_i), 1.0)
    ok = (dof_i >= 1) & testable
    return np.where(ok, dist, np.nan), np.where(ok, pval, 1.0)


def pose_crb(scanner: Scanner, pose: Pose, points: np.ndarray, inputs: np.ndarray, sigma: float) -> np.ndarray | None:
    """Compute the Cramer-Rao covariance of the ``ml`` pose: the best a registration on these targets can do.

    Parameters
    ----------
    scanner : Scanner
        The head's scanner model.
    pose : Pose
        The head's pose (head to structure).
    points : ndarray, shape (n, 3)
        Targets, structure frame, mm.
    inputs : ndarray, shape (n, 2)
        The scanner inputs that aim at them from ``pose``.
    sigma : float
        Input noise (standard deviation, the scanner's input unit) of each axis.

    Returns
    -------
    ndarray, shape (6, 6), or None
        Covariance of (rotation vector in the structure frame, rad; translation, mm), or None when the
        targets do not fix the pose.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core.pose import Pose, Scanner
    >>> sc = Scanner.from_preset("chen-zhu-2016")
    >>> pose = Pose(Rotation.identity(), [0, 0, -1500.0])
    >>> pts = np.array([[x, y, 0.0] for x in (-200, 0, 200) for y in (-150, 150)])
    >>> inputs, _ = sc.inverse(pose.structure_to_head(pts))
    >>> pose_crb(sc, pose, pts, inputs, 2e-3).shape
    (6, 6)
    """
    block = Block(points=points, inputs=inputs, input_sigma=np.array([sigma, sigma]))
    prob = Problem(scanner, [block])
    _, J, _, _, _ = prob.block_terms(block, scanner, pose.rotation.as_matrix(), pose.translation)
    cov, _ = covariance(J.reshape(-1, 6), 1.0)
    return cov
