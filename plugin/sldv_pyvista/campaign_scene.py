"""A whole campaign on a plotter: structure, fused ODS of one frequency line, heads; frequency line selection.

Used by ``sldv render`` (off-screen), ``sldv view`` (the window) and
``sldv demo``'s picture, all through ``plotter.sldv``.
"""

from __future__ import annotations

import numpy as np

from sldv_core import Campaign, FusionResult, InputError

from . import plotter as _component  # noqa: F401  (registers plotter.sldv)
from .scene import add_notes

__all__ = ["frequency_lines", "select_lines", "show_campaign", "load_fused"]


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


def select_lines(freq, wanted=None) -> list[int]:
    """Line indices of the wanted frequencies (Hz), each the nearest line within half a line spacing.

    Examples
    --------
    >>> select_lines([10.0, 20.0, 30.0], [19.0, 30.0]), select_lines([45.0])
    ([1, 2], [0])
    """
    freq = np.asarray(freq, dtype=float)
    if wanted is None or len(wanted) == 0:
        return list(range(len(freq)))
    tol = 0.5 * float(np.min(np.diff(np.sort(freq)))) if len(freq) > 1 else 0.01 * max(1.0, abs(float(freq[0])))
    out = []
    for f in wanted:
        k = int(np.argmin(np.abs(freq - float(f))))
        if not abs(freq[k] - float(f)) <= tol:  # so that NaN is no line either
            shown = ", ".join(f"{x:g}" for x in freq[:8]) + (" ..." if len(freq) > 8 else "")
            raise InputError(f"no frequency line at {float(f):g} Hz (lines: {shown} Hz)")
        out.append(k)
    return out


def show_campaign(
    plotter,
    campaign: Campaign,
    fusion: FusionResult,
    *,
    line: int = 0,
    phase_deg: float = 0.0,
    style: str = "arrows",
    frequency_hz: float | None = None,
    heads: str = "overview",
    title: bool = True,
    scale: float | None = None,
) -> dict:
    """Draw the campaign's structure and fused ODS of one line on ``plotter`` (through ``plotter.sldv``).

    ``heads``: ``"overview"`` (an inset with the whole rig, for pictures: the
    heads stand metres away), ``"scene"`` (glyphs, ellipsoids and labels in
    the main view) or ``"none"``. Returns :meth:`SLDVPlotter.add_ods`'s info.
    """
    scene = plotter.sldv
    if campaign.mesh is not None:
        scene.add_structure(campaign.mesh)
    info = scene.add_ods(fusion, campaign.points, phase_deg=phase_deg, line=line, style=style, scale=scale)
    registered = {pid: p for pid, p in campaign.placements.items() if p.pose is not None}
    if registered and heads == "overview":
        scene.add_overview(registered, labels=list(registered))
    elif registered and heads == "scene":
        scene.add_heads(registered)
    elif heads not in ("overview", "scene", "none"):
        raise InputError(f"heads must be 'overview', 'scene' or 'none'; got {heads!r}")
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
