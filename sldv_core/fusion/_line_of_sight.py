"""Lines of sight: the unit vector from a measured point toward the head, and its covariance.

docs/models.md section 4: ``e = -R u`` for the beam direction ``u`` in the head frame, so that the
LDV reads ``e . v``. Its covariance follows from the pose's rotation covariance, to first order.
"""

from __future__ import annotations

import numpy as np

from .. import validation as v
from ..exceptions import InputError, ShapeMismatchError
from ..pose import Pose, PoseResult, Scanner, pose_parts


def line_of_sight(scanner: Scanner, pose: Pose | PoseResult, inputs: np.ndarray) -> np.ndarray:
    """Give the unit vectors from the measured points toward the head, structure frame: ``e = -R u``.

    Parameters
    ----------
    scanner : Scanner
        The head's scanner model.
    pose : Pose or PoseResult
        Head to structure.
    inputs : array_like, shape (n, 2)
        Scanner inputs the points were measured with.

    Returns
    -------
    ndarray, shape (n, 3)
        One unit vector per point.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Scanner, Pose
    >>> sc = Scanner.from_preset("zeng-1996")
    >>> line_of_sight(sc, Pose(Rotation.identity(), [0, 0, -1000.0]), [[0.0, 0.0]]).tolist()
    [[-0.0, -0.0, -1.0]]
    """
    x = v.as_inputs(inputs)
    rot, _ = pose_parts(pose)
    _, u = scanner.rays(x)
    return -rot.apply(u) if len(x) else np.zeros((0, 3))


def _skew(e: np.ndarray) -> np.ndarray:
    k = np.zeros(e.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -e[..., 2], e[..., 1]
    k[..., 1, 0], k[..., 1, 2] = e[..., 2], -e[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -e[..., 1], e[..., 0]
    return k


def pose_direction_covariance(pose_covariance: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Covariance of line-of-sight directions due to the head's pose uncertainty.

    With ``R_true = exp([w]x) R`` (``w`` the rotation-vector error in the
    structure frame, the convention of :class:`~sldv_core.pose.Pose`), a
    direction moves by ``de = w x e = -[e]x w``, so ``Cov(e) = [e]x C_w [e]x^T``.
    For fixed inputs the beam direction does not depend on the translation.

    Parameters
    ----------
    pose_covariance : array_like, shape (6, 6)
        Of (w rad, translation mm), e.g. ``PoseResult.covariance``.
    e : array_like, shape (n, 3) or (3,)
        Unit directions (structure frame).

    Returns
    -------
    ndarray, shape (n, 3, 3)
        The covariance of each direction.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.diag([1e-6, 1e-6, 0.0, 1.0, 1.0, 1.0])  # rotation about z is exact
    >>> pose_direction_covariance(c, [0, 0, 1.0])[0].round(12).tolist()
    [[1e-06, 0.0, 0.0], [0.0, 1e-06, 0.0], [0.0, 0.0, 0.0]]
    """
    c = v.as_array(pose_covariance, "pose_covariance")
    if c.shape != (6, 6):
        raise ShapeMismatchError(f"pose_covariance must have shape (6, 6); got {c.shape}")
    cw = c[:3, :3]
    if not np.allclose(cw, cw.T, rtol=1e-8, atol=1e-15 + 1e-8 * np.abs(cw).max()):
        raise InputError("pose_covariance is not symmetric")
    ee = v.as_points(e, "e")
    k = _skew(ee)
    return k @ cw @ np.swapaxes(k, -1, -2)
