"""sldv_pyvista: the PyVista plugin of sldv (an optional part: ``pip install 'sldv[pyvista]'``).

Through pyvista's own plugin entry points: the accessor ``mesh.sldv``
(:mod:`sldv_pyvista.accessor`), the plotter component ``plotter.sldv``
(:mod:`sldv_pyvista.plotter`, with interactive registration) and ``pv.read`` /
``pv.get_reader`` of ``.sldv`` campaigns and ``.unv``/``.uff`` geometry
(:class:`CampaignReader`, :class:`UniversalFileReader`: :mod:`sldv_pyvista.readers`).
In Jupyter, :func:`ods_widget` shows a campaign through pyvista's static or html backend with
the phase and the frequency line as sliders (:mod:`sldv_pyvista.notebook`; ipywidgets is imported
only when one is made).
sldv_core finds :func:`render_ods` through ``sldv.renderers`` and the
``sldv view``/``register``/``render`` commands through ``sldv.commands``; it
never imports this package itself.
"""

from __future__ import annotations

from .accessor import SLDVAccessor
from .notebook import ODSWidget, ods_widget
from .plotter import SLDVPlotter
from .readers import CampaignReader, UniversalFileReader
from .render import SCALAR_NAME, camera_direction, ods_arrows, pose_glyphs, render_ods, to_pyvista

__all__ = [
    "render_ods",
    "to_pyvista",
    "ods_arrows",
    "pose_glyphs",
    "camera_direction",
    "SCALAR_NAME",
    "SLDVAccessor",
    "SLDVPlotter",
    "CampaignReader",
    "UniversalFileReader",
    "ods_widget",
    "ODSWidget",
]
