"""Anti-aliasing of sldv's pictures: FXAA by default, 4x MSAA or none on request.

Measured on Mesa llvmpipe (docs/pyvista-plugin.md, "Anti-aliasing"): multisampling shades every
sample on the CPU, so 4x MSAA makes a 1920 x 1080 frame of 5 000 arrows about 3 times slower than
FXAA, which is one full-screen pass after the frame. FXAA's edges come close to MSAA's; none is jagged.
On a GPU all three are cheap, and ``plotter.sldv.anti_aliasing = "msaa"`` gives the sharper one.
"""

from __future__ import annotations

from typing import Any

from sldv_core import InputError

__all__ = ["ANTI_ALIASING", "DEFAULT_ANTI_ALIASING", "MSAA_SAMPLES", "set_anti_aliasing", "anti_aliasing_of"]

#: The choices: fast approximate (a post-pass), multisampling, none.
ANTI_ALIASING = ("fxaa", "msaa", "none")
#: What ``plotter.sldv`` sets on a plotter when it is first used.
DEFAULT_ANTI_ALIASING = "fxaa"
#: Samples per pixel of ``"msaa"``.
MSAA_SAMPLES = 4


def set_anti_aliasing(plotter: Any, kind: str) -> None:
    """Set the anti-aliasing of every renderer of ``plotter``'s window (also after its first frame).

    pyvista's own ``enable_anti_aliasing("fxaa")`` swaps in SSAA (a 4 times larger picture) when VTK
    uses EGL or OSMesa; VTK's FXAA pass draws correctly off-screen here (the pictures side by side in
    docs/pyvista-plugin.md), so it is switched on directly.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter.
    kind : {"fxaa", "msaa", "none"}
        FXAA, 4x MSAA (:data:`MSAA_SAMPLES`) or none.

    Raises
    ------
    InputError
        Another kind.
    """
    if kind not in ANTI_ALIASING:
        raise InputError(f"anti_aliasing must be one of {', '.join(ANTI_ALIASING)}; got {kind!r}")
    window = plotter.render_window
    if window is not None:
        window.SetMultiSamples(MSAA_SAMPLES if kind == "msaa" else 0)
    for renderer in plotter.renderers:
        renderer.disable_anti_aliasing()  # pyvista's SSAA pass off, if its theme had put it on
    renderers = list(plotter.renderers)
    if window is not None:  # also the insets added to the window directly (sldv_pyvista.overview)
        collection = window.GetRenderers()
        renderers += [collection.GetItemAsObject(k) for k in range(collection.GetNumberOfItems())]
    for renderer in renderers:
        renderer.SetUseFXAA(kind == "fxaa")


def anti_aliasing_of(plotter: Any) -> str:
    """The anti-aliasing ``plotter`` draws with now.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter.

    Returns
    -------
    str
        ``"fxaa"``, ``"msaa"`` or ``"none"`` (``"msaa"`` for any sample count above 1).
    """
    if plotter.renderer.GetUseFXAA():
        return "fxaa"
    window = plotter.render_window
    return "msaa" if window is not None and window.GetMultiSamples() > 1 else "none"
