"""A whole campaign on a plotter: structure, fused ODS of one frequency line, heads; frequency line selection.

Used by ``sldv render`` (off-screen), ``sldv view`` (the window) and
``sldv demo``'s picture, all through ``plotter.sldv``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sldv_core import Campaign, FusionResult, InputError

from . import plotter as _component  # noqa: F401  (registers plotter.sldv)
from .scene import add_notes

__all__ = ["frequency_lines", "select_lines", "show_campaign", "SceneOptions", "load_fused"]

STYLES = ("arrows", "surface")
HEADS = ("overview", "scene", "none")


@dataclass(frozen=True)
class SceneOptions:
    """How :func:`show_campaign` draws: the ODS style and scale, where the heads go, the title.

    :func:`show_campaign` takes what to show (the campaign, its fusion, the
    frequency line and the phase) as arguments; the drawing choices, the same
    for every line and phase of a picture series, are here. Values are checked
    when the object is made, and it is frozen: change one with
    :func:`dataclasses.replace`.

    Parameters
    ----------
    style : {"arrows", "surface"}
        Arrows at the points, or the structure warped by the ODS (see
        :meth:`SLDVPlotter.add_ods <sldv_pyvista.plotter.SLDVPlotter.add_ods>`).
    heads : {"overview", "scene", "none"}
        ``"overview"``: an inset with the whole rig (for pictures: the heads
        stand metres away); ``"scene"``: glyphs, ellipsoids and labels in the
        main view; ``"none"``: no heads.
    title : bool
        Write the frequency, phase and fused count above the picture.
    scale : float or None
        Millimetres of arrow per mm/s (> 0); None: from the amplitude.

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``SceneOptions.<field>``.

    Examples
    --------
    >>> SceneOptions(style="surface", heads="none").title
    True
    >>> SceneOptions(heads="inset")
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: SceneOptions.heads must be 'overview', 'scene' or 'none'; got 'inset'
    """

    style: str = "arrows"
    heads: str = "overview"
    title: bool = True
    scale: float | None = None

    def __post_init__(self) -> None:
        if self.style not in STYLES:
            raise InputError(f"SceneOptions.style must be 'arrows' or 'surface'; got {self.style!r}")
        if self.heads not in HEADS:
            raise InputError(f"SceneOptions.heads must be 'overview', 'scene' or 'none'; got {self.heads!r}")
        if not isinstance(self.title, (bool, np.bool_)):
            raise InputError(f"SceneOptions.title must be True or False; got {self.title!r}")
        object.__setattr__(self, "title", bool(self.title))
        if self.scale is not None:
            s = self.scale
            ok = not isinstance(s, (bool, np.bool_, str, bytes))
            try:
                ok = ok and math.isfinite(float(s)) and float(s) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise InputError(f"SceneOptions.scale must be a finite number > 0 (mm per mm/s) or None; got {s!r}")
            object.__setattr__(self, "scale", float(s))


def load_fused(path_or_campaign) -> tuple[Campaign, FusionResult, np.ndarray]:
    """``(campaign, fusion, frequency_hz)`` of a campaign file or object; ``InputError`` when it cannot be fused."""
    from sldv_vtk import campaign_fusion, opened_campaign

    if isinstance(path_or_campaign, Campaign):
        campaign = path_or_campaign
        fusion = campaign_fusion(campaign)
    else:
        # read from the file, not loaded: the stored fusion, checked against the file's measurements (a
        # loaded copy cannot tell that it is out of date); closed, the campaign still gives its geometry
        with opened_campaign(path_or_campaign) as campaign:
            fusion = campaign_fusion(campaign)
    if not np.asarray(fusion.fused).any():
        raise InputError("the campaign has no fused results: no point was seen by 3 heads with a good condition")
    return campaign, fusion, frequency_lines(campaign, fusion)


def frequency_lines(campaign: Campaign, fusion: FusionResult) -> np.ndarray:
    """The frequency (Hz) of each line of the fused result (from the result, or the campaign's spectra)."""
    freq = getattr(fusion, "frequency_hz", None)
    if freq is None:
        _, _, freq = campaign.stack()
    freq = np.atleast_1d(np.asarray(freq, dtype=float))
    n_lines = 1 if fusion.velocity.ndim == 2 else fusion.velocity.shape[2]
    if len(freq) != n_lines:
        raise InputError(f"{len(freq)} frequencies for {n_lines} fused lines")
    return freq


def select_lines(freq, wanted=None, *, notes: list | None = None) -> list[int]:
    """Line indices of the wanted frequencies (Hz): the nearest line to each.

    A wanted frequency with no line within half a line spacing still gets the nearest one; what
    was drawn instead is said in ``notes`` (a list the one-line notes are appended to), when given.

    Examples
    --------
    >>> select_lines([10.0, 20.0, 30.0], [19.0, 30.0]), select_lines([45.0])
    ([1, 2], [0])
    >>> said = []
    >>> select_lines([10.0, 20.0, 30.0], [1000.0], notes=said), said
    ([2], ['no frequency line at 1000 Hz (lines: 10, 20, 30 Hz): drawing the nearest, 30 Hz'])
    """
    freq = np.asarray(freq, dtype=float)
    if wanted is None or len(wanted) == 0:
        return list(range(len(freq)))
    tol = 0.5 * float(np.min(np.diff(np.sort(freq)))) if len(freq) > 1 else 0.01 * max(1.0, abs(float(freq[0])))
    shown = ", ".join(f"{x:g}" for x in freq[:8]) + (" ..." if len(freq) > 8 else "")
    out = []
    for f in wanted:
        f = float(f)
        if not math.isfinite(f):
            raise InputError(f"no frequency line at {f:g} Hz (lines: {shown} Hz)")
        k = int(np.argmin(np.abs(freq - f)))
        if abs(freq[k] - f) > tol and notes is not None:
            notes.append(f"no frequency line at {f:g} Hz (lines: {shown} Hz): drawing the nearest, {freq[k]:g} Hz")
        out.append(k)
    return out


def show_campaign(
    plotter,
    campaign: Campaign,
    fusion: FusionResult,
    *,
    line: int = 0,
    phase_deg: float = 0.0,
    frequency_hz: float | None = None,
    options: SceneOptions | None = None,
) -> dict:
    """Draw the campaign's structure and fused ODS of one line on ``plotter`` (through ``plotter.sldv``).

    Parameters
    ----------
    plotter : pyvista.Plotter
        Where to draw.
    campaign : Campaign
        Its structure, points and registered heads.
    fusion : FusionResult
        The campaign's fusion.
    line : int
        The frequency line drawn.
    phase_deg : float
        The phase of the displacement ``Re(v exp(i phase))`` drawn.
    frequency_hz : float, optional
        The line's frequency, for the title.
    options : SceneOptions, optional
        Style, heads, title and scale (default ``SceneOptions()``).

    Returns
    -------
    dict
        :meth:`SLDVPlotter.add_ods <sldv_pyvista.plotter.SLDVPlotter.add_ods>`'s info.

    Raises
    ------
    InputError
        ``options`` not a :class:`SceneOptions`, or what ``add_ods`` refuses.
    """
    opt = SceneOptions() if options is None else options
    if not isinstance(opt, SceneOptions):
        raise InputError(f"options must be a SceneOptions; got {type(opt).__name__}")
    heads, title = opt.heads, opt.title
    scene = plotter.sldv
    if campaign.mesh is not None:
        scene.add_structure(campaign.mesh)
    info = scene.add_ods(fusion, campaign.points, phase_deg=phase_deg, line=line, style=opt.style, scale=opt.scale)
    registered = {pid: p for pid, p in campaign.placements.items() if p.pose is not None}
    if registered and heads == "overview":
        scene.add_overview(registered, labels=list(registered))
    elif registered and heads == "scene":
        scene.add_heads(registered)
    if title:
        at = f" at {frequency_hz:g} Hz" if frequency_hz is not None else ""
        text = (
            f"ODS{at}: real part at phase {float(phase_deg):g} deg "
            f"({info['n_drawn']} of {info['n_points']} points fused)"
        )
        font = max(6, min(12, int(0.95 * plotter.window_size[0] / (1.2 * len(text)))))
        plotter.add_text(text, position="upper_edge", font_size=font, color="black", name="sldv title")
    add_notes(plotter, fusion.notes)
    scene.view_isometric(registered or None)
    return info
