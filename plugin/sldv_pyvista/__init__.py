"""sldv_pyvista: PyVista pictures for sldv (an optional plugin: ``pip install 'sldv[pyvista]'``).

sldv_core finds :func:`render_ods` through the entry point
``sldv.renderers: pyvista = sldv_pyvista.render:render_ods`` and never imports
this package itself.
"""

from __future__ import annotations

from .render import SCALAR_NAME, camera_direction, ods_arrows, pose_glyphs, render_ods, to_pyvista

__all__ = ["render_ods", "to_pyvista", "ods_arrows", "pose_glyphs", "camera_direction", "SCALAR_NAME"]
