"""sldv_core: scanning laser Doppler vibrometer geometry, pose, aiming and 3D fusion.

Pure numpy/scipy; nothing here imports a GUI or VTK at load time.
"""

from __future__ import annotations

from ._atomic import atomic_file
from .aiming import AimResult, ScanList, aim, make_scan_list, read_scan_list, scan_order, visible_from
from .calibration import CalibrationResult, calibrate_scanner
from .campaign import Campaign, FusionWriter, Measurement, Placement, StackBlock, StoredFusion
from .campaign_fusion import fuse_campaign
from .exceptions import (
    CalibrationWarning,
    CampaignLockedError,
    CampaignWriteError,
    ControllerConnectionError,
    ControllerError,
    ControllerTimeout,
    ConvergenceError,
    DegenerateGeometryError,
    DuplicateMeasurementError,
    DuplicateTargetsError,
    FileFormatError,
    ImplausiblePoseError,
    InputError,
    InputOutOfRangeError,
    MeasurementError,
    MissingDependencyError,
    MissingRangesError,
    ModbusExceptionError,
    NonFiniteError,
    ReadOnlyCampaignError,
    RegisterMapError,
    SLDVError,
    SLDVWarning,
    ShapeMismatchError,
    TooFewTargetsError,
)
from .fusion import SIGN_CONVENTION, FusionResult, LineFuser, fuse, line_of_sight, pose_direction_covariance
from .geometry import Geometry, read_geometry
from .modes import CorrelationResult, ModeSet, correlate, mac, read_modes, read_ods
from .mesh import TriangleMesh
from .planning import HeadPlan, PlacementPlan, PlanOptions, plan_placements
from .pose import METHODS, Pose, PoseResult, estimate_pose
from .scanner import PRESETS, Scanner
from .sim import SimulatedRig
from .targets import TargetSet, read_targets
from .uff import export_uff

__version__ = "0.1.0"

__all__ = [
    # files written whole: a temporary file beside, then a rename (mode of the file replaced, else the umask)
    "atomic_file",
    # scanner and pose
    "Scanner",
    "PRESETS",
    "estimate_pose",
    "Pose",
    "PoseResult",
    "TriangleMesh",
    "METHODS",
    "TargetSet",
    "read_targets",
    "calibrate_scanner",
    "CalibrationResult",
    # aiming and fusion
    "aim",
    "AimResult",
    "visible_from",
    "scan_order",
    "ScanList",
    "make_scan_list",
    "read_scan_list",
    "fuse",
    "FusionResult",
    "LineFuser",
    "fuse_campaign",
    "line_of_sight",
    "pose_direction_covariance",
    "SIGN_CONVENTION",
    # placement planning
    "plan_placements",
    "PlacementPlan",
    "HeadPlan",
    "PlanOptions",
    # campaigns and the simulated rig
    "Campaign",
    "Placement",
    "Measurement",
    "StackBlock",
    "StoredFusion",
    "FusionWriter",
    "export_uff",
    "SimulatedRig",
    # the user's structure
    "Geometry",
    "read_geometry",
    "ModeSet",
    "read_modes",
    "read_ods",
    "mac",
    "correlate",
    "CorrelationResult",
    # errors and warnings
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
    "ImplausiblePoseError",
    "RegisterMapError",
    "DuplicateMeasurementError",
    "CampaignWriteError",
    "ReadOnlyCampaignError",
    "CampaignLockedError",
    "MissingDependencyError",
    "ControllerError",
    "ControllerConnectionError",
    "ControllerTimeout",
    "ModbusExceptionError",
    "MeasurementError",
    "SLDVWarning",
    "CalibrationWarning",
]
