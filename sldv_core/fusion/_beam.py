"""Does a measurement's beam pass through the point it is labelled with?

A measurement stores the scanner inputs the beam was at; through its placement's pose the scanner
model (docs/models.md sections 1 and 3) turns them into a beam in the structure frame. That beam
must pass through the labelled point: a scan list of another head stored under this placement
gives beams that miss by tens or hundreds of mm, and a fusion of them looks well conditioned but
is wrong. The miss is the distance from the point to the beam (the ray, beyond its origin).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..exceptions import InputError, ShapeMismatchError
from ..pose import Pose, PoseResult, Scanner, pose_parts

__all__ = ["beam_check", "BEAM_FLOOR_MM", "BEAM_SIGMAS"]

#: The least tolerance of the miss, mm: what the uncertainty model leaves out (the point's coordinates,
#: the scanner model's own error, the controller's aim tolerance of ~0.5 mm at 1.6 m) stays below it.
BEAM_FLOOR_MM = 2.0

#: The tolerance is this many standard deviations of the miss expected from the pose covariance and
#: the input noise (a 2-D miss: beyond 5 sigma rms happens with probability about exp(-12.5) or less).
BEAM_SIGMAS = 5.0


def beam_check(
    scanner: Scanner,
    pose: Pose | PoseResult,
    inputs: ArrayLike,
    points: ArrayLike,
    *,
    input_sigma: float | None = None,
    tolerance_mm: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Measure how far each point lies from the beam its scanner inputs give, and the tolerance of that miss.

    The beam of inputs ``x`` is ``T + R (s + L u)``, ``L >= 0`` (``s``, ``u`` from
    :meth:`Scanner.rays`); the miss is the distance from the point to it. Its tolerance, unless
    given, is :data:`BEAM_SIGMAS` standard deviations of the miss that the pose covariance and
    the input noise explain (first order: a pose error ``(w, dT)`` moves the beam at the point by
    ``dT + w x (p - T)``, an input error by the inverse model's Jacobian), and at least
    :data:`BEAM_FLOOR_MM`.

    Parameters
    ----------
    scanner : Scanner
        The head's scanner model.
    pose : Pose or PoseResult
        Head to structure, with its covariance when known.
    inputs : array_like, shape (n, 2)
        The scanner inputs of each measurement.
    points : array_like, shape (n, 3)
        The structure point each measurement is labelled with, mm.
    input_sigma : float, optional
        Standard deviation of the inputs (scanner input unit), e.g. the pose fit's.
    tolerance_mm : float, optional
        A fixed tolerance instead of the derived one.

    Returns
    -------
    miss_mm : ndarray, shape (n,)
        Distance from each point to its beam, mm.
    tolerance_mm : ndarray, shape (n,)
        The tolerance of each miss, mm: a miss above it says the inputs do not aim at the point.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> sc = Scanner.from_preset("zeng-1996")
    >>> pose = Pose(Rotation.identity(), [0, 0, -1000.0])
    >>> x, _ = sc.inverse(pose.structure_to_head([[0, 0, 0], [100.0, 0, 0]]))
    >>> miss, tol = beam_check(sc, pose, x[[0, 1]], [[0, 0, 0], [0, 0, 0.0]])
    >>> miss.round(6).tolist(), tol.tolist()       # the second beam aims at (100, 0, 0)
    ([0.0, 99.546119], [2.0, 2.0])
    """
    x = v.as_inputs(inputs)
    p = v.as_points(points, "points")
    if len(p) != len(x):
        raise ShapeMismatchError(f"points has {len(p)} rows for {len(x)} inputs")
    rot, t = pose_parts(pose)
    if len(x) == 0:
        return np.zeros(0), np.zeros(0)
    s, u = scanner.rays(x)
    origin, d = t + rot.apply(s), rot.apply(u)
    w = p - origin
    along = np.einsum("ij,ij->i", w, d)
    perp = w - np.maximum(along, 0.0)[:, None] * d  # behind the origin: the distance to the origin
    miss = np.linalg.norm(perp, axis=1)
    if tolerance_mm is not None:
        tol = v.positive(tolerance_mm, "tolerance_mm")
        return miss, np.full(len(x), float(tol))
    var = np.zeros(len(x))
    proj = np.eye(3) - d[:, :, None] * d[:, None, :]  # only the part across the beam is a miss
    cov = getattr(pose, "covariance", None)
    if cov is not None:
        c = np.asarray(cov, dtype=float)
        if c.shape != (6, 6) or not np.all(np.isfinite(c)):
            raise InputError(f"pose covariance must be a finite 6 x 6 matrix; got shape {c.shape}")
        q = p - t
        # d(point on beam) = dT + w x q = [-[q]x | I] (w, dT)
        jac = np.zeros((len(x), 3, 6))
        jac[:, 0, 1], jac[:, 0, 2] = q[:, 2], -q[:, 1]
        jac[:, 1, 0], jac[:, 1, 2] = -q[:, 2], q[:, 0]
        jac[:, 2, 0], jac[:, 2, 1] = q[:, 1], -q[:, 0]
        jac[:, :, 3:] = np.eye(3)
        pj = np.matmul(proj, jac)
        var += np.einsum("nij,jk,nik->n", pj, c, pj)
    if input_sigma is not None and input_sigma > 0:
        # Inputs off by dx move the aimed point across the beam by pinv(J) dx (J: inputs per mm).
        head = rot.inv().apply(p - t)
        jac_in = scanner.inverse_jacobian(head)  # (n, 2, 3), head frame
        pinv = np.linalg.pinv(jac_in)  # (n, 3, 2)
        var += float(input_sigma) ** 2 * np.einsum("nij,nij->n", pinv, pinv)
    tol = np.maximum(BEAM_SIGMAS * np.sqrt(var), BEAM_FLOOR_MM)
    return miss, tol
