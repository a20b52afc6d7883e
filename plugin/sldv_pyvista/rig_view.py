"""The rig on a plotter: head glyphs with their position ellipsoids, lines of sight, registration targets.

Drawn for :class:`sldv_pyvista.plotter.SLDVPlotter` (``plotter.sldv.add_heads`` and the
others), which passes itself as ``component``: these functions keep no state of their own.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv

from sldv_core import InputError, Placement, PoseResult, TargetSet, aim
from sldv_vtk import (
    LOS_GRAZING,
    LOS_HIDDEN,
    LOS_VISIBLE,
    head_polydata,
    lines_of_sight_polydata,
    position_ellipsoid_polydata,
)

from .scene import (
    AXIS_COLORS,
    ELLIPSOID_COLOR,
    GRAZING_COLOR,
    HIDDEN_COLOR,
    LINE_COLOR,
    TARGET_COLOR,
    TEXT_COLOR,
    WARNING_COLOR,
    head_entries,
    pose_of,
)

if TYPE_CHECKING:
    from .plotter import SLDVPlotter

__all__ = ["draw_heads", "draw_lines_of_sight", "draw_targets", "nice_factor"]


def nice_factor(x: float) -> float:
    """The 1-2-5 number at or below ``x`` (at least 1): a readable exaggeration factor."""
    if not np.isfinite(x) or x <= 1:
        return 1.0
    e = 10 ** math.floor(math.log10(x))
    return float(max(m * e for m in (1, 2, 5) if m * e <= x))


def draw_heads(
    component: SLDVPlotter,
    placements: Any,
    *,
    size_mm: float | None,
    labels: bool,
    confidence: float,
    exaggeration: float | None,
    legend: bool,
    prefix: str,
) -> dict:
    """:meth:`SLDVPlotter.add_heads <sldv_pyvista.plotter.SLDVPlotter.add_heads>`."""
    entries = head_entries(placements)
    size = float(size_mm) if size_mm is not None else max(10.0, 0.08 * component.size_mm)
    if exaggeration is None:
        largest = 0.0
        for _, item in entries:
            cov = getattr(pose_of(item), "covariance", None)
            if cov is not None:
                w = np.linalg.eigvalsh(np.asarray(cov, float)[3:, 3:])
                largest = max(largest, 2.8 * math.sqrt(max(float(w[-1]), 0.0)))
        exaggeration = nice_factor(0.33 * size / largest) if largest > 0 else 1.0
    has_cov = False
    for label, item in entries:
        pose = pose_of(item)
        glyph = pv.wrap(head_polydata(pose, size_mm=size))
        component.plotter.add_mesh(
            glyph,
            scalars="part",
            cmap=["#404040", *AXIS_COLORS],
            clim=(0, 3),
            show_scalar_bar=False,
            line_width=4,
            name=f"{prefix} {label}",
            pickable=False,
        )
        ell = position_ellipsoid_polydata(pose, confidence=confidence, exaggeration=exaggeration)
        if ell is not None:
            has_cov = True
            component.plotter.add_mesh(
                pv.wrap(ell),
                color=ELLIPSOID_COLOR,
                opacity=0.45,
                pickable=False,
                name=f"{prefix} {label} ellipsoid",
            )
        if labels:
            component.plotter.add_point_labels(
                np.asarray(pose.translation, float)[None, :] + [0, 0, 0.6 * size],
                [label],
                font_size=14,
                text_color=TEXT_COLOR,
                shape=None,
                show_points=False,
                always_visible=True,
                name=f"{prefix} {label} label",
            )
    if legend and has_cov:
        component.plotter.add_text(
            f"{100 * confidence:g} % position ellipsoids x {exaggeration:g}",
            position="lower_right",
            font_size=9,
            color=TEXT_COLOR,
            name=f"{prefix} legend",
        )
    return {"labels": [label for label, _ in entries], "size_mm": size, "exaggeration": exaggeration}


def draw_lines_of_sight(
    component: SLDVPlotter,
    placement: Any,
    points: Any,
    *,
    visible: Any,
    incidence_deg: Any,
    normals: Any,
    name: str | None,
    line_width: float,
) -> dict:
    """:meth:`SLDVPlotter.add_lines_of_sight <sldv_pyvista.plotter.SLDVPlotter.add_lines_of_sight>`."""
    pose = pose_of(placement)
    if pose is None or not hasattr(pose, "translation"):
        raise InputError(
            f"placement must be a Placement with a pose, a Pose or a PoseResult; got {type(placement).__name__}"
        )
    pts = np.asarray(points, dtype=float)
    if visible is None and isinstance(placement, Placement):
        mesh = component.core_mesh()
        if mesh is not None:
            res = aim(placement.scanner, pose, pts, normals=normals, mesh=mesh)
            visible = res.visible
            incidence_deg = res.incidence_deg if normals is not None else incidence_deg
    los = pv.wrap(lines_of_sight_polydata(pose.translation, pts, visible=visible, incidence_deg=incidence_deg))
    label = name or f"sldv lines {getattr(placement, 'placement_id', id(placement))}"
    counts = {}
    for state, color, key in (
        (LOS_VISIBLE, LINE_COLOR, "visible"),
        (LOS_HIDDEN, HIDDEN_COLOR, "hidden"),
        (LOS_GRAZING, GRAZING_COLOR, "grazing"),
    ):
        sel = np.flatnonzero(los.cell_data["state"] == state)
        counts[key] = int(sel.size)
        if sel.size:
            part = los.extract_cells(sel)
            component.plotter.add_mesh(
                part, color=color, line_width=line_width, pickable=False, scalars=None, name=f"{label} {key}"
            )
        else:
            component.plotter.remove_actor(f"{label} {key}", render=False)
    return counts


def draw_targets(
    component: SLDVPlotter, pose_result: PoseResult, *, targets: TargetSet | None, name: str, font_size: int
) -> dict:
    """:meth:`SLDVPlotter.add_targets <sldv_pyvista.plotter.SLDVPlotter.add_targets>`."""
    if not isinstance(pose_result, PoseResult):
        raise InputError(f"add_targets takes a PoseResult; got {type(pose_result).__name__}")
    pts = (
        np.asarray(targets.points, float)
        if targets is not None
        else pose_result.head_to_structure(pose_result.head_points)
    )
    out = np.asarray(pose_result.outlier, dtype=bool)
    labels = [
        f"{n}: {r:.2f} mm" + (" OUTLIER" if o else "")
        for n, r, o in zip(pose_result.names, pose_result.residual_mm, out)
    ]
    for flag, color, key in ((False, TARGET_COLOR, "ok"), (True, WARNING_COLOR, "outlier")):
        sel = np.flatnonzero(out == flag)
        if sel.size:
            component.plotter.add_point_labels(
                pts[sel],
                [labels[i] for i in sel],
                font_size=font_size,
                text_color=color,
                point_color=color,
                point_size=12,
                render_points_as_spheres=True,
                shape=None,
                always_visible=True,
                name=f"{name} {key}",
            )
        else:  # nothing in this group now: its markers go with its labels (add_point_labels made both)
            for part in ("points", "labels"):
                component.plotter.remove_actor(f"{name} {key}-{part}", reset_camera=False, render=False)
    return {"n_targets": len(pts), "outliers": [pose_result.names[i] for i in np.flatnonzero(out)]}
