"""The simulated rig: synthetic structures, vibration, heads, registration and an LDV, from a seed.

The modules inside are private; these are the public names (``sldv_core.sim.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._from_geometry import NodalShape, view_axis
from ._options import RigOptions
from ._rig import SimulatedRig, rig_from_geometry
from ._scene import (
    CantileverShape,
    RigidBodyShape,
    TargetPoints,
    box_mesh,
    look_at_pose,
    plate_mesh,
    stepped_block_corners,
    stepped_block_mesh,
)

__all__ = [
    "plate_mesh",
    "stepped_block_mesh",
    "stepped_block_corners",
    "box_mesh",
    "CantileverShape",
    "RigidBodyShape",
    "TargetPoints",
    "look_at_pose",
    "NodalShape",
    "view_axis",
    "SimulatedRig",
    "rig_from_geometry",
    "RigOptions",
]
