"""Render a campaign's fused ODS off-screen: one PNG per frequency line, optionally an animation and HTML.

No display is needed (VTK uses EGL). Files are named ``ods_<F>Hz.png``
(``.gif``/``.mp4`` with --animate, ``.html`` with --html: one self-contained
interactive page with vtk.js, works offline) in the --out folder, each
written atomically; their paths are printed one per line.

examples:
  sldv render run.sldv --out pictures/
  sldv render run.sldv --out pictures/ --frequency 45 --phase 90 --animate gif --window-size 800x600
  sldv render run.sldv --out share/ --html
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import sys
import tempfile
from pathlib import Path

from sldv_core import InputError, atomic_file
from sldv_core.cli import KNOWN_PLUGIN_COMMANDS, between, number, positive

NAME = "render"
HELP = KNOWN_PLUGIN_COMMANDS[NAME].help  # the one text of it, also shown without the plugin
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ())


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="CAMPAIGN", help="campaign file (.sldv) with registered placements and spectra")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the pictures (made if missing)")
    p.add_argument(
        "--frequency",
        type=positive("Hz"),
        nargs="+",
        metavar="F",
        help="frequency lines to draw (%(type)s): the nearest line to each, noted when none is within half a "
        "line spacing (default: every line)",
    )
    p.add_argument(
        "--phase",
        type=number(unit="degrees"),
        default=0.0,
        metavar="DEG",
        help="phase of the snapshot (%(type)s; default: 0)",
    )
    p.add_argument("--animate", choices=("gif", "mp4"), help="also write one ODS cycle as an animation")
    p.add_argument(
        "--frames",
        type=between(2, 3600, kind=int),
        default=36,
        metavar="N",
        help="frames per animation cycle (%(type)s; default 36)",
    )
    p.add_argument("--window-size", default="1280x800", metavar="WxH", help="picture size, pixels (default 1280x800)")
    p.add_argument(
        "--style",
        choices=("arrows", "surface"),
        default="arrows",
        help="arrows at the points (default) or the warped surface coloured by |v|",
    )
    p.add_argument("--html", action="store_true", help="also write a self-contained interactive HTML scene")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def window_size(text: str) -> tuple[int, int]:
    """``"WxH"`` as ``(W, H)``, at least 16 x 16."""
    try:
        w, h = (int(x) for x in str(text).lower().split("x"))
    except ValueError:
        raise InputError(f"--window-size must be WIDTHxHEIGHT in pixels, e.g. 1280x800; got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise InputError(f"--window-size must be between 16x16 and 8192x8192; got {text!r}")
    return w, h


@contextlib.contextmanager
def _offline_trame():
    """Keep trame's VTK-wasm module (installed with trame-pyvista) off the network.

    The exported page embeds vtk.js and needs no wasm, but trame_vtklocal starts downloading its wasm files
    when its module loads, and offline that ends in an asyncio traceback at exit. Pointing it at an empty
    local folder (its documented override) makes it copy nothing instead; its note about it is dropped.
    """
    with tempfile.TemporaryDirectory(prefix="sldv-no-wasm-") as empty:
        old = os.environ.get("VTK_WASM_DIR_OVERRIDE")
        os.environ["VTK_WASM_DIR_OVERRIDE"] = empty
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                yield
        finally:
            if old is None:
                os.environ.pop("VTK_WASM_DIR_OVERRIDE", None)
            else:
                os.environ["VTK_WASM_DIR_OVERRIDE"] = old


def export_html(plotter, path: Path) -> Path:
    """``plotter.trame.export_html`` written atomically (needs the trame packages of the ``pyvista`` extra)."""
    from .ods_view import arrows_as_mesh

    arrows_as_mesh(plotter)  # vtk.js draws no vtkGlyph3DMapper instances
    with atomic_file(path, suffix=".html") as tmp, _offline_trame():
        plotter.trame.export_html(str(tmp))
    return path


def render_campaign(
    campaign_path,
    out,
    *,
    frequencies=None,
    phase_deg: float = 0.0,
    animate: str | None = None,
    frames: int = 36,
    size=(1280, 800),
    style: str = "arrows",
    html: bool = False,
    progress=False,
) -> list[Path]:
    """What ``sldv render`` does, as a function; returns the files written."""
    import pyvista as pv

    from sldv_core.validation import output_folder

    from .campaign_scene import SceneOptions, load_fused, select_lines, show_campaign
    from .scene import prefer_egl_without_display

    if Path(out).exists() and not Path(out).is_dir():
        raise InputError(f"--out must be a folder; {out} is a file")
    campaign, fusion, freq = load_fused(campaign_path)
    for note in fusion.notes:  # also drawn in each picture
        print(f"sldv render: note: {note}", file=sys.stderr)
    said: list[str] = []
    lines = select_lines(freq, frequencies, notes=said)
    for note in said:
        print(f"sldv render: note: {note}", file=sys.stderr)
    out = output_folder(out, "pictures folder")  # made, and checked writable, before any rendering
    prefer_egl_without_display()
    written = []
    for k in lines:
        stem = f"ods_{freq[k]:g}Hz"
        plotter = pv.Plotter(off_screen=True, window_size=size)
        try:
            plotter.set_background("white")
            drawing = SceneOptions(style=style)
            show_campaign(plotter, campaign, fusion, line=k, phase_deg=phase_deg, frequency_hz=freq[k], options=drawing)
            written.append(plotter.sldv.screenshot(out / f"{stem}.png"))
            if animate:
                written.append(plotter.sldv.animate_ods(out / f"{stem}.{animate}", frames=frames, progress=progress))
            if html:
                plotter.remove_actor("sldv title")  # vtk.js draws no 2D text
                written.append(export_html(plotter, out / f"{stem}.html"))
        finally:
            plotter.close()
    return written


def run(args) -> int:
    size = window_size(args.window_size)
    if not math.isfinite(args.phase):
        raise InputError(f"--phase must be a finite angle in degrees; got {args.phase:g}")
    if args.frames < 2:
        raise InputError(f"--frames must be at least 2; got {args.frames}")
    for path in render_campaign(
        args.campaign,
        args.out,
        frequencies=args.frequency,
        phase_deg=args.phase,
        animate=args.animate,
        frames=args.frames,
        size=size,
        style=args.style,
        html=args.html,
        progress=not args.quiet and sys.stderr.isatty(),
    ):
        print(path)
    return 0
