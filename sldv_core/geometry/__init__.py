"""The user's structure: meshes, geometry and FE modes from files, MAC, UFF export, and ray casting.

The modules inside are private; these are the public names (``sldv_core.geometry.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._frames import NodeFrames, node_frames
from ._geometry import GEOMETRY_SUFFIXES, PLAUSIBLE_SIZE_MM, UNIT_TO_MM, Geometry, read_geometry, size_notes
from ._mesh import TriangleMesh
from ._mesh_files import MESH_SUFFIXES
from ._modes import CorrelationResult, ModeSet, correlate, mac, read_modes, read_ods
from ._notes import GeometryNote
from ._raycast import first_hits
from ._uff_read import NODE_FRAMES, UFF_SUFFIXES, read_uff_sets
from ._uff_write import export_uff, node_numbers
from ._visibility import check_mesh, closest_face, default_tolerance_mm, mesh_locator, ray_engine, visible_from

__all__ = [
    "TriangleMesh",
    "Geometry",
    "GeometryNote",
    "read_geometry",
    "UNIT_TO_MM",
    "GEOMETRY_SUFFIXES",
    "PLAUSIBLE_SIZE_MM",
    "size_notes",
    "MESH_SUFFIXES",
    "UFF_SUFFIXES",
    "NODE_FRAMES",
    "ModeSet",
    "read_modes",
    "read_ods",
    "mac",
    "correlate",
    "CorrelationResult",
    "export_uff",
    "node_numbers",
    "first_hits",
    "visible_from",
    "closest_face",
    "default_tolerance_mm",
    "check_mesh",
    "ray_engine",
    "mesh_locator",
    "read_uff_sets",
    "NodeFrames",
    "node_frames",
]
