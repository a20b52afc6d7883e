"""Placement planning: where to stand the heads for a well-conditioned fusion.

The modules inside are private; these are the public names (``sldv_core.planning.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._plan import HeadPlan, PlacementPlan, PlanOptions, describe_position, plan_placements

__all__ = [
    "plan_placements",
    "PlacementPlan",
    "HeadPlan",
    "PlanOptions",
    "describe_position",
]
