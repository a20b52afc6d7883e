"""Placement planning: where to stand the heads for a well-conditioned fusion.

The modules inside are private; these are the public names (``sldv_core.planning.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._plan import PlanOptions, plan_placements
from ._result import HeadPlan, PlacementPlan, describe_position

__all__ = [
    "plan_placements",
    "PlacementPlan",
    "HeadPlan",
    "PlanOptions",
    "describe_position",
]
