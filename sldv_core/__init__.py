"""sldv_core: scanning laser Doppler vibrometer geometry, pose, aiming and 3D fusion.

Pure numpy/scipy; nothing here imports a GUI or VTK at load time. The subpackages, by layer (each
imports only those below it):

============================  =====================================================================
:mod:`sldv_core.campaign`     the campaign file: placements, measurements, stacks, stored fusions
:mod:`sldv_core.fusion`       lines of sight fused into 3D velocity, with uncertainty
:mod:`sldv_core.planning`     where to stand the heads
:mod:`sldv_core.sim`          the simulated rig (synthetic truth)
:mod:`sldv_core.aiming`       scanner inputs, visibility, scan order and scan lists
:mod:`sldv_core.pose`         the scanner model, targets, pose estimation and calibration
:mod:`sldv_core.geometry`     meshes, geometry and FE modes from files, MAC, UFF, ray casting
base                          :mod:`~sldv_core.exceptions`, :mod:`~sldv_core.validation`,
                              :mod:`~sldv_core.atomic`, :mod:`~sldv_core.optional`,
                              :mod:`~sldv_core.plugins`
============================  =====================================================================

:mod:`sldv_core.modbus` (the controller link), :mod:`sldv_core.workflow` (the steps the command line
runs) and :mod:`sldv_core.cli` sit on top. The public names of the subpackages are re-exported here,
so ``import sldv_core as sldv; sldv.estimate_pose(...)`` works.
"""

from __future__ import annotations

from . import exceptions
from .aiming import AimResult, ScanList, aim, make_scan_list, read_scan_list, scan_order
from .atomic import atomic_file
from .campaign import (
    Campaign,
    Measurement,
    Placement,
    StackBlock,
    fuse_campaign,
    load_fusion,
    stale_fusion,
)
from .exceptions import *  # noqa: F403 (the whole exception tree; its __all__ is reused below)
from .fusion import SIGN_CONVENTION, FusionResult, LineFuser, fuse, line_of_sight, pose_direction_covariance
from .geometry import (
    CorrelationResult,
    Geometry,
    ModeSet,
    TriangleMesh,
    correlate,
    export_uff,
    mac,
    read_geometry,
    read_modes,
    read_ods,
    visible_from,
)
from .planning import HeadPlan, PlacementPlan, PlanOptions, plan_placements
from .pose import (
    METHODS,
    PRESETS,
    CalibrationResult,
    Pose,
    PoseOptions,
    PoseResult,
    Scanner,
    TargetSet,
    calibrate_scanner,
    estimate_pose,
    read_targets,
)
from .sim import SimulatedRig
from .version import __version__

__all__ = [
    "__version__",
    # files written whole: a temporary file beside, then a rename (mode of the file replaced, else the umask)
    "atomic_file",
    # scanner and pose
    "Scanner",
    "PRESETS",
    "estimate_pose",
    "PoseOptions",
    "Pose",
    "PoseResult",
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
    "fuse_campaign",
    "load_fusion",
    "stale_fusion",
    "SimulatedRig",
    # the user's structure
    "TriangleMesh",
    "Geometry",
    "read_geometry",
    "ModeSet",
    "read_modes",
    "read_ods",
    "mac",
    "correlate",
    "CorrelationResult",
    "export_uff",
    # errors and warnings
    *exceptions.__all__,
]
