"""The scanner and its pose: the head model, registration targets, pose estimation and calibration.

The modules inside are private; these are the public names (``sldv_core.pose.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._beams import DEFAULT_MAX_MISS_MM, UNIT_TOLERANCE, BeamMeeting, meet_beams
from ._calibration import CalibrationResult, calibrate_scanner
from ._estimate import METHODS, estimate_pose
from ._ml import pose_crb
from ._options import PoseOptions
from ._pose import PLAUSIBLE_MISS_RAD, Pose, PoseResult, pose_parts
from ._report import placement_row, pose_error, pose_table
from ._scanner import PRESETS, Scanner
from ._targets import TargetSet, read_targets

__all__ = [
    "Scanner",
    "PRESETS",
    "TargetSet",
    "read_targets",
    "estimate_pose",
    "PoseOptions",
    "Pose",
    "PoseResult",
    "METHODS",
    "pose_parts",
    "PLAUSIBLE_MISS_RAD",
    "calibrate_scanner",
    "CalibrationResult",
    "pose_error",
    "pose_table",
    "placement_row",
    "pose_crb",
    "meet_beams",
    "BeamMeeting",
    "DEFAULT_MAX_MISS_MM",
    "UNIT_TOLERANCE",
]
