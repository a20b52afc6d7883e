"""Fusion of lines of sight into 3D velocity, with uncertainty, and its summary against truth.

The modules inside are private; these are the public names (``sldv_core.fusion.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._beam import BEAM_FLOOR_MM, BEAM_SIGMAS, beam_check
from ._fuse import LineFuser, fuse
from ._line_of_sight import line_of_sight, pose_direction_covariance
from ._result import MIN_HEADS, SIGN_CONVENTION, FusionResult, noise_estimated_note
from ._summary import ellipsoid_inside, fusion_summary

__all__ = [
    "noise_estimated_note",
    "line_of_sight",
    "pose_direction_covariance",
    "fuse",
    "FusionResult",
    "LineFuser",
    "SIGN_CONVENTION",
    "MIN_HEADS",
    "ellipsoid_inside",
    "fusion_summary",
    "beam_check",
    "BEAM_FLOOR_MM",
    "BEAM_SIGMAS",
]
