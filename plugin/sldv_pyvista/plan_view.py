"""A placement plan drawn on the plotter.

The heads where they will stand, their lines of sight, and the points coloured by predicted 1-sigma.
"""

from __future__ import annotations

import math

import numpy as np
import pyvista as pv

from sldv_core import (
    InputError,
)

from .scene import (
    NOT_FUSED_COLOR,
    TEXT_COLOR,
)

__all__ = ["draw_plan"]


def draw_plan(
    component, plan, *, lines: bool = True, point_size: float = 14.0, scalar_bar: bool = True, name: str = "sldv plan"
) -> dict:
    """A ``PlacementPlan``: heads where they will stand, their lines of sight, points by predicted 1-sigma.

    Points are coloured by the predicted 1-sigma of the fused velocity
    (viridis, scalar bar in mm/s); points the plan does not cover are
    black. Each head's lines go to the points it sees. Returns
    ``{"heads", "covered", "not_covered", "sigma_range"}``.
    """
    if not hasattr(plan, "heads") or not hasattr(plan, "sigma_mm_s"):
        raise InputError(f"add_plan takes a PlacementPlan (sldv_core.plan_placements); got {type(plan).__name__}")
    pts = np.asarray(plan.points, float)
    covered = np.asarray(plan.covered, bool)
    heads = {h.label: h.pose for h in plan.heads}
    component.add_heads(heads, prefix=f"{name} head")
    if lines:
        for k, h in enumerate(plan.heads):
            seen = np.asarray(plan.seen[:, k], bool)
            if seen.any():
                component.add_lines_of_sight(
                    h.pose,
                    pts[seen],
                    visible=np.ones(int(seen.sum()), bool),
                    name=f"{name} lines {h.label}",
                    line_width=1.0,
                )
    sigma = np.asarray(plan.sigma_mm_s, float)
    rng = (float(np.nanmin(sigma)), float(np.nanmax(sigma))) if covered.any() else (math.nan, math.nan)
    component.plotter.remove_actor([f"{name} points", f"{name} not covered"], render=False)
    if covered.any():
        cloud = pv.PolyData(pts[covered])
        cloud.point_data["predicted 1-sigma mm/s"] = sigma[covered]
        lo, hi = rng
        clim = (lo, hi) if hi > lo else (lo * 0.99, lo * 1.01 + 1e-12)
        bar = {
            "title": "1-sigma mm/s",
            "color": TEXT_COLOR,
            "vertical": True,
            "position_x": 0.86,
            "position_y": 0.18,
            "height": 0.62,
            "width": 0.06,
            "fmt": "%.4g",
            "n_labels": 4,
        }
        component.plotter.add_mesh(
            cloud,
            scalars="predicted 1-sigma mm/s",
            cmap="viridis",
            clim=clim,
            point_size=point_size,
            render_points_as_spheres=True,
            show_scalar_bar=scalar_bar,
            scalar_bar_args=bar,
            name=f"{name} points",
            pickable=False,
        )
    if (~covered).any():
        component.plotter.add_points(
            pts[~covered],
            color=NOT_FUSED_COLOR,
            point_size=point_size,
            render_points_as_spheres=True,
            name=f"{name} not covered",
            pickable=False,
        )
    return {
        "heads": list(heads),
        "covered": int(covered.sum()),
        "not_covered": int((~covered).sum()),
        "sigma_range": rng,
    }
