"""An inset view of the whole rig to scale: the structure, the head cones and their lines of sight."""

from __future__ import annotations

import numpy as np
import pyvista as pv

from sldv_core import (
    InputError,
)

from .scene import (
    HEAD_COLOR,
    LINE_COLOR,
    MESH_COLOR,
    TEXT_COLOR,
    camera_direction,
    head_entries,
    pose_glyphs,
    pose_of,
)

__all__ = ["draw_overview"]


def draw_overview(component, heads, *, labels=None, viewport=(0.0, 0.0, 0.27, 0.36)) -> pv.Renderer:
    """An inset (lower left by default): the whole rig (structure, head cones, lines of sight) to scale.

    The heads stand metres away from a structure of a few hundred mm, so
    the main view stays framed on the structure and the inset shows where
    they are. The inset renderer is kept on the component (pyvista empties
    a Renderer whose Python object is collected).
    """
    poses = [pose_of(item) for _, item in head_entries(heads)]
    if not poses:
        raise InputError("add_overview needs at least one head with a pose")
    centre = component.centre_mm
    far = max(float(np.linalg.norm(np.asarray(h.translation, float) - centre)) for h in poses)
    cones, lines = pose_glyphs(poses, centre, size_mm=0.05 * max(component.size_mm, far))
    inset = pv.Renderer(component.plotter, border=True, border_color=(0.6, 0.6, 0.6), border_width=1.0)
    inset.SetViewport(*viewport)
    inset.set_background("white")
    component.plotter.ren_win.AddRenderer(inset)
    inset.SetUseFXAA(component.plotter.renderer.GetUseFXAA())  # the main view's anti-aliasing
    parts = [(cones, HEAD_COLOR, {}), (lines, LINE_COLOR, {"line_width": 1})]
    if component.structure is not None:
        parts.insert(0, (component.structure, MESH_COLOR, {}))
    for data, color, style in parts:
        mapper = pv.DataSetMapper(data)
        mapper.scalar_visibility = False  # pv.Line carries a "Distance" array: plain colours, not a colormap
        actor = pv.Actor(mapper=mapper)
        actor.prop.color = color
        for key, value in style.items():
            setattr(actor.prop, key, value)
        inset.add_actor(actor, render=False)
    if labels is not None:
        for head, text in zip(poses, labels):
            label = pv.Label(str(text), position=np.asarray(head.translation, float), size=14)
            label.prop.color = TEXT_COLOR
            label.prop.justification_vertical = "bottom"
            inset.add_actor(label, render=False, name=f"label {text}")
    direction = camera_direction(centre, poses)
    inset.camera_position = [tuple(centre + direction * 10.0 * far), tuple(centre), (0.0, 0.0, 1.0)]
    inset.reset_camera(render=False)
    inset.camera.zoom(1.15)
    component._overview = inset
    return inset
