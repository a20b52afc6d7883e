"""sldv_vtk: sldv_core results as VTK data, shared by the PyVista and ParaView plugins.

Imports only ``vtkmodules``, numpy (scipy where the core needs it) and public
``sldv_core`` names, so it runs in ParaView's own Python as well as beside
PyVista. Both plugins build their scenes from these functions, so an array
name or a head glyph means the same in either.
"""

from __future__ import annotations

from .campaign import (
    BLOCK_NAMES,
    campaign_fusion,
    campaign_multiblock,
    fusion_missing,
    head_size_mm,
    heads_per_point,
    opened_campaign,
)
from .geometry import (
    GRAZING_DEG,
    HEAD_PART_BODY,
    HEAD_PART_X,
    HEAD_PART_Y,
    HEAD_PART_Z,
    LOS_GRAZING,
    LOS_HIDDEN,
    LOS_VISIBLE,
    head_polydata,
    lines_of_sight_polydata,
    mesh_to_polydata,
    points_polydata,
    polydata_to_mesh,
    position_ellipsoid_polydata,
)
from .results import ARRAY_NAMES, REASON_CODES, fusion_point_arrays, ods_displacement, reason_code, velocity_line

__all__ = [
    "mesh_to_polydata",
    "polydata_to_mesh",
    "points_polydata",
    "lines_of_sight_polydata",
    "head_polydata",
    "position_ellipsoid_polydata",
    "fusion_point_arrays",
    "ods_displacement",
    "velocity_line",
    "reason_code",
    "campaign_multiblock",
    "campaign_fusion",
    "opened_campaign",
    "head_size_mm",
    "heads_per_point",
    "fusion_missing",
    "ARRAY_NAMES",
    "REASON_CODES",
    "BLOCK_NAMES",
    "GRAZING_DEG",
    "HEAD_PART_BODY",
    "HEAD_PART_X",
    "HEAD_PART_Y",
    "HEAD_PART_Z",
    "LOS_VISIBLE",
    "LOS_HIDDEN",
    "LOS_GRAZING",
]
