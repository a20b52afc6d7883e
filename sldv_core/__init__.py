"""sldv_core: scanning laser Doppler vibrometer geometry, pose, aiming and 3D fusion.

Pure numpy/scipy; nothing here imports a GUI or VTK at load time.
"""

from __future__ import annotations

from .exceptions import (
    CalibrationWarning,
    ConvergenceError,
    DegenerateGeometryError,
    DuplicateTargetsError,
    FileFormatError,
    InputError,
    InputOutOfRangeError,
    MissingRangesError,
    NonFiniteError,
    SLDVError,
    SLDVWarning,
    ShapeMismatchError,
    TooFewTargetsError,
)
from .mesh import TriangleMesh
from .pose import METHODS, Pose, PoseResult, estimate_pose
from .scanner import PRESETS, Scanner
from .targets import TargetSet, read_targets

__version__ = "0.1.0"

__all__ = [
    "Scanner",
    "PRESETS",
    "estimate_pose",
    "Pose",
    "PoseResult",
    "TriangleMesh",
    "METHODS",
    "TargetSet",
    "read_targets",
    "SLDVError",
    "InputError",
    "TooFewTargetsError",
    "NonFiniteError",
    "ShapeMismatchError",
    "DuplicateTargetsError",
    "DegenerateGeometryError",
    "InputOutOfRangeError",
    "MissingRangesError",
    "ConvergenceError",
    "FileFormatError",
    "SLDVWarning",
    "CalibrationWarning",
]
