"""The campaign's ODS in a Jupyter notebook: pyvista's own backends, with the phase and the frequency line as widgets.

:func:`ods_widget` draws a campaign's scene (structure, fused ODS, heads) on an off-screen plotter
and shows it through one of pyvista's Jupyter backends, under two ipywidgets sliders:

- ``"static"``: pyvista's static backend, a PNG. Each slider change draws the scene again and
  puts the new PNG into the image widget.
- ``"html"``: pyvista's ``html`` backend (trame-pyvista's ``EmbeddableWidget``: the scene exported
  for vtk.js, turned in the browser with no kernel behind it). Each slider change exports the scene
  again. vtk.js draws no GPU-instanced glyphs, so the arrows are sent as one mesh, as
  ``sldv render --html`` does. It draws no 2D text either, so the title and the notes are written
  in a line of text above the scene, for both backends.

ipywidgets (and anywidget for ``"html"``) are imported when a widget is made, so that
``sldv_pyvista`` imports without them; they are in the ``test`` extra. What works in which
backend, and what does not, is in ``docs/pyvista-plugin.md``.
"""

from __future__ import annotations

import contextlib
import html
import io
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyvista as pv

from sldv_core import Campaign, InputError
from sldv_core.optional import import_optional

from .campaign_scene import SceneOptions, load_fused, show_campaign
from .scene import prefer_egl_without_display

if TYPE_CHECKING:
    from os import PathLike

__all__ = ["ods_widget", "ODSWidget", "BACKENDS"]

#: The pyvista Jupyter backends the widget shows the scene through.
BACKENDS = ("static", "html")


def _widgets():
    return import_optional("ipywidgets", purpose="the notebook widgets of sldv_pyvista", extra="notebook")


@contextlib.contextmanager
def _no_wasm_download():
    """Keep trame's VTK-wasm module off the network while the scene is exported (see ``sldv render --html``).

    The exported scene is drawn by vtk.js and needs no wasm, but trame_vtklocal starts downloading its
    wasm files when its module loads; an empty local folder, its documented override, makes it copy
    nothing instead.
    """
    if os.environ.get("VTK_WASM_DIR_OVERRIDE"):
        yield
        return
    with tempfile.TemporaryDirectory(prefix="sldv-no-wasm-") as empty:
        os.environ["VTK_WASM_DIR_OVERRIDE"] = empty
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # its note about the override, in the cell
                yield
        finally:
            os.environ.pop("VTK_WASM_DIR_OVERRIDE", None)


class ODSWidget:
    """A campaign's ODS shown through a pyvista Jupyter backend, with a phase slider and a frequency line slider.

    Made by :func:`ods_widget`; shown by ending a notebook cell with it (or ``display(widget)``).
    The sliders are plain ipywidgets: setting their ``value`` from code redraws the scene as
    dragging them does.

    Parameters
    ----------
    campaign : sldv_core.Campaign
        The campaign (its structure, points and heads).
    fusion : sldv_core.FusionResult
        Its fusion.
    frequency_hz : array_like
        The frequency of each fused line, Hz.
    backend : {"static", "html"}
        The pyvista Jupyter backend.
    line : int
        The frequency line shown first.
    phase_deg : float
        The phase shown first, degrees.
    options : SceneOptions
        How the scene is drawn (its ``title`` is written above the scene, not into it).
    window_size : (int, int)
        The picture's size, pixels.
    """

    def __init__(
        self,
        campaign: Campaign,
        fusion: Any,
        frequency_hz: Any,
        *,
        backend: str,
        line: int,
        phase_deg: float,
        options: SceneOptions,
        window_size: tuple[int, int],
    ) -> None:
        ipw = _widgets()
        if backend == "html":
            import_optional("anywidget", purpose="the html backend of the notebook widget", extra="notebook")
        self.campaign, self.fusion, self.backend = campaign, fusion, backend
        self.frequency_hz = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        self._options = options
        prefer_egl_without_display()
        #: the off-screen plotter the scene is drawn on (``notebook=True``: pyvista shows it in Jupyter)
        self.plotter = pv.Plotter(notebook=True, off_screen=True, window_size=window_size)
        self.plotter.set_background("white")
        self.info = show_campaign(
            self.plotter,
            campaign,
            fusion,
            line=line,
            phase_deg=phase_deg,
            frequency_hz=float(self.frequency_hz[line]),
            options=replace(options, title=False),
        )
        self.plotter.remove_actor("sldv notes", render=False)  # written in the text line instead
        self._line = line
        #: the phase slider, degrees
        self.phase = ipw.FloatSlider(
            value=float(phase_deg) % 360.0,
            min=0.0,
            max=360.0,
            step=5.0,
            description="phase (deg)",
            continuous_update=False,
            readout_format=".0f",
        )
        labels = [(f"{f:g} Hz", k) for k, f in enumerate(self.frequency_hz)]
        #: the frequency line slider (its value is the line's index; its labels the frequencies)
        self.line = ipw.SelectionSlider(
            options=labels,
            value=line,
            description="line",
            continuous_update=False,
            disabled=len(labels) < 2,
        )
        #: the text line: frequency, phase, fused points and what the result rests on
        self.title = ipw.HTML()
        self._image = ipw.Image(format="png") if backend == "static" else None
        #: pyvista's output for the current scene: a ``PIL.Image`` (static), or trame-pyvista's
        #: ``EmbeddableWidget`` (html)
        self.view: Any = None
        self.box = ipw.VBox([self.title, ipw.HBox([self.phase, self.line])])
        self.redraw()
        self.phase.observe(lambda change: self.redraw(), names="value")
        self.line.observe(lambda change: self._set_line(change["new"]), names="value")

    def _set_line(self, k: int) -> None:
        self._line = int(k)
        self.info = self.plotter.sldv.add_ods(
            self.fusion,
            self.campaign.points,
            phase_deg=self.phase.value,
            line=self._line,
            style=self._options.style,
            scale=self._options.scale,
        )
        self.redraw()

    def redraw(self) -> None:
        """Draw the scene at the sliders' phase and line, and show it again through the backend.

        Static: a new PNG in the image widget. HTML: the scene exported again, in a new scene widget
        that replaces the old one (which is closed).
        """
        phase = float(self.phase.value)
        self.plotter.sldv.set_phase(phase)
        self.title.value = self._title_html(phase)
        if self.backend == "static":
            self.plotter.last_image = None  # else pyvista's static backend shows the last picture again
            self.view = self.plotter.show(jupyter_backend="static", return_viewer=True)
            self._image.value = self.png
            shown = self._image
        else:
            from .ods_view import arrows_as_mesh

            # vtk.js draws no GPU-instanced glyphs: the arrows at this phase as one mesh, then the
            # instanced ones back, so the next phase step has its glyphs again.
            state = self.plotter.sldv.ods
            if state["style"] == "arrows":
                self.plotter.sldv.add_ods(
                    self.fusion,
                    self.campaign.points,
                    phase_deg=phase,
                    line=self._line,
                    style="arrows",
                    scale=state["scale"],
                )
                arrows_as_mesh(self.plotter)
            old = self.view
            with _no_wasm_download():
                self.view = self.plotter.show(jupyter_backend="html", return_viewer=True)
            if old is not None:
                old.close()
            shown = self.view
        self.box.children = (self.title, shown, self.box.children[-1])

    def _title_html(self, phase: float) -> str:
        f = self.frequency_hz[self._line]
        text = (
            f"ODS at {f:g} Hz (line {self._line + 1} of {len(self.frequency_hz)}): real part at phase "
            f"{phase:g} deg ({self.info['n_drawn']} of {self.info['n_points']} points fused)"
        )
        notes = "".join(f"<br><span style='color:#b00'>note: {html.escape(n)}</span>" for n in self.fusion.notes)
        return f"<b>{html.escape(text)}</b>{notes}"

    @property
    def png(self) -> bytes:
        """The static backend's current picture as PNG bytes (static backend only).

        Returns
        -------
        bytes
            The PNG the image widget shows.
        """
        if self.backend != "static":
            raise InputError("png is the static backend's picture; this widget uses the html backend")
        buf = io.BytesIO()
        self.view.save(buf, format="PNG")
        return buf.getvalue()

    def close(self) -> None:
        """Close the widgets and the plotter."""
        for w in (self.phase, self.line, self.title, self._image, self.view if self.backend == "html" else None):
            if w is not None:
                w.close()
        self.box.close()
        self.plotter.close()

    def _repr_mimebundle_(self, **kwargs: Any) -> Any:
        return self.box._repr_mimebundle_(**kwargs)


def ods_widget(
    source: str | PathLike[str] | Campaign,
    *,
    backend: str = "static",
    line: int = 0,
    phase_deg: float = 0.0,
    options: SceneOptions | None = None,
    window_size: tuple[int, int] = (800, 500),
) -> ODSWidget:
    """Show a campaign's fused ODS in a notebook, with the phase and the frequency line as sliders.

    Parameters
    ----------
    source : str, Path or sldv_core.Campaign
        A campaign file (read without loading it, as ``sldv render`` does) or a campaign.
    backend : {"static", "html"}
        pyvista's Jupyter backend: ``"static"`` a PNG drawn again on each change; ``"html"`` the scene
        exported for vtk.js (turned with the mouse in the page), exported again on each change.
    line : int
        The frequency line shown first (index).
    phase_deg : float
        The phase shown first, degrees.
    options : SceneOptions, optional
        Arrows or warped surface, where the heads go, the arrow scale (default ``SceneOptions()``).
    window_size : (int, int)
        The picture's width and height, pixels.

    Returns
    -------
    ODSWidget
        Shown by ending a cell with it; its ``phase`` and ``line`` sliders redraw the scene.

    Raises
    ------
    InputError
        An unknown backend, a line that does not exist, a campaign with no fused point.
    MissingDependencyError
        ipywidgets (or, for ``"html"``, anywidget) is not installed.

    Examples
    --------
    >>> import tempfile
    >>> from sldv_core.demo import run_demo
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = run_demo(tmp, n_points=12, picture=False)
    ...     w = ods_widget(Path(tmp) / "campaign.sldv", window_size=(320, 200))
    >>> before = w.png
    >>> w.phase.value = 90.0  # what dragging the slider does: a new picture
    >>> w.png != before, w.view.size
    (True, (320, 200))
    >>> w.close()
    """
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}")
    opt = SceneOptions() if options is None else options
    if not isinstance(opt, SceneOptions):
        raise InputError(f"options must be a SceneOptions; got {type(opt).__name__}")
    if isinstance(source, (str, os.PathLike)) and not Path(source).is_file():
        raise InputError(f"{source}: no such campaign file")
    campaign, fusion, freq = load_fused(source)
    k = int(line)
    if not 0 <= k < len(freq):
        raise InputError(f"line {k} does not exist: the campaign has {len(freq)} lines")
    if not np.isfinite(float(phase_deg)):
        raise InputError(f"phase_deg must be a finite angle in degrees; got {phase_deg!r}")
    try:
        width, height = (int(x) for x in window_size)
    except (TypeError, ValueError):
        raise InputError(f"window_size must be (width, height) in pixels; got {window_size!r}") from None
    if width < 16 or height < 16:
        raise InputError(f"window_size must be at least 16 x 16 pixels; got {window_size!r}")
    return ODSWidget(
        campaign,
        fusion,
        freq,
        backend=backend,
        line=k,
        phase_deg=float(phase_deg),
        options=opt,
        window_size=(width, height),
    )
