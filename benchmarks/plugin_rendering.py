"""Off-screen rendering speed of the PyVista plugin: the next ODS frame against bare VTK, a 36-frame GIF, pv.read.

- next frame: the simulated plate and clamp re-meshed to 50 620 triangles with 5 000 ODS arrows
  (``_scenes.ods_frame_scene``), 1920 x 1080 off-screen (EGL). A frame is a new phase
  (``plotter.sldv.set_phase``), ``render()`` and the pixels read back, and every frame is checked to
  differ from the one before (pyvista's ``screenshot()`` alone does not redraw). Measured with the
  plotter's default anti-aliasing (FXAA) and with 4x MSAA, interleaved frame by frame with the bound:
  bare VTK on the same scene, camera and size, the arrows as ``vtkGlyph3DMapper`` instances with only
  their vectors changed, 4x MSAA, VTK's default light. Target: no slower than the bound.
- first frame: plotter to first picture read back, after checking that the window has drawn.
- GIF: one 36-frame cycle of the demo campaign's ODS at 800 x 600 through ``plotter.sldv.animate_ods``
  (target < 30 s); the file is read back and must hold 36 distinct frames.
- ``pv.read`` of the demo campaign (``sldv demo --points 150``, made first): fusion and the multiblock.

Nothing here asserts a time; a check that fails (no redraw, a wrong file) stops the run.

Run: .venv/bin/python benchmarks/plugin_rendering.py [--frames 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # _scenes, also when run from elsewhere

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
from _scenes import ods_frame_scene  # noqa: E402
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkRenderingCore import (  # noqa: E402
    vtkActor,
    vtkGlyph3DMapper,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkWindowToImageFilter,
)

SIZE = (1920, 1080)


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"plugin_rendering: the benchmark did not do its work: {what}")


class SldvFrames:
    """The plugin's path: ``plotter.sldv`` with the ODS as instanced glyphs; its first frame is drawn here."""

    def __init__(self, mesh, points, velocity, *, anti_aliasing: str) -> None:
        t0 = time.perf_counter()
        p = pv.Plotter(off_screen=True, window_size=SIZE)
        p.set_background("white")
        p.sldv.anti_aliasing = anti_aliasing
        p.sldv.add_structure(mesh)
        self.info = p.sldv.add_ods(velocity, points)
        p.sldv.view_isometric()
        p.show(auto_close=False)
        self.image = p.screenshot(return_img=True)
        self.first_s = time.perf_counter() - t0
        _check(not p.render_window.GetNeverRendered(), "the sldv window never drew a frame")
        _check(self.image.shape[:2] == SIZE[::-1], f"the first picture is {self.image.shape[:2]}, not {SIZE[::-1]}")
        coloured = (self.image.max(axis=-1).astype(int) - self.image.min(axis=-1)) > 50
        _check(coloured.sum() > 10000, "the first picture has no arrows")
        self.plotter, self.label = p, f"sldv, {anti_aliasing}"

    def next(self, phase_deg: float) -> float:
        t0 = time.perf_counter()
        self.plotter.sldv.set_phase(phase_deg)
        self.plotter.render()
        image = self.plotter.screenshot(return_img=True)
        seconds = time.perf_counter() - t0
        _check(not np.array_equal(image, self.image), f"{self.label}: the frame at {phase_deg:g} deg did not change")
        self.image = image
        return seconds

    def close(self) -> None:
        self.plotter.close()


class BareVTKFrames:
    """The bound: plain VTK, the same structure and arrows (glyph mapper, vectors changed in place), 4x MSAA."""

    def __init__(self, mesh, points, velocity, *, scale: float, clim, camera) -> None:
        from sldv_pyvista.ods_view import arrow_source
        from sldv_pyvista.scene import to_pyvista

        self.velocity = velocity
        self.window = vtkRenderWindow()
        self.window.SetOffScreenRendering(True)
        self.window.SetMultiSamples(4)
        self.window.SetSize(*SIZE)
        renderer = vtkRenderer()
        renderer.SetBackground(1.0, 1.0, 1.0)
        self.window.AddRenderer(renderer)
        structure = vtkPolyDataMapper()
        structure.SetInputData(to_pyvista(mesh))
        structure.ScalarVisibilityOff()
        actor = vtkActor()
        actor.SetMapper(structure)
        actor.GetProperty().SetColor(0.83, 0.83, 0.83)
        renderer.AddActor(actor)
        self.cloud = pv.PolyData(points)
        self.cloud.point_data["v"] = self._snapshot(0.0)
        glyphs = vtkGlyph3DMapper()
        glyphs.SetInputData(self.cloud)
        glyphs.SetSourceData(arrow_source())
        glyphs.SetOrientationArray("v")
        glyphs.SetOrientationModeToDirection()
        glyphs.SetScaleArray("v")
        glyphs.SetScaleModeToScaleByMagnitude()
        glyphs.SetScaleFactor(scale)
        lut = pv.LookupTable(cmap="viridis", scalar_range=clim)
        lut.SetVectorModeToMagnitude()
        glyphs.SetLookupTable(lut)
        glyphs.SetScalarModeToUsePointFieldData()
        glyphs.SelectColorArray("v")
        glyphs.SetUseLookupTableScalarRange(True)
        arrows = vtkActor()
        arrows.SetMapper(glyphs)
        renderer.AddActor(arrows)
        cam = renderer.GetActiveCamera()
        cam.SetPosition(*camera.position)
        cam.SetFocalPoint(*camera.focal_point)
        cam.SetViewUp(*camera.up)
        cam.SetViewAngle(camera.view_angle)
        cam.SetClippingRange(*camera.clipping_range)
        self.grab = vtkWindowToImageFilter()
        self.grab.SetInput(self.window)
        self.grab.ReadFrontBufferOff()
        self.grab.ShouldRerenderOff()
        self.window.Render()
        self.image = self._read()
        _check(not self.window.GetNeverRendered(), "the bare VTK window never drew a frame")
        self.label = "bare VTK, glyph mapper, 4x MSAA"

    def _snapshot(self, phase_deg: float) -> np.ndarray:
        return (self.velocity * np.exp(1j * np.radians(phase_deg))).real

    def _read(self) -> np.ndarray:
        self.grab.Modified()
        self.grab.Update()
        return vtk_to_numpy(self.grab.GetOutput().GetPointData().GetScalars()).copy()

    def next(self, phase_deg: float) -> float:
        t0 = time.perf_counter()
        self.cloud.point_data["v"][:] = self._snapshot(phase_deg)
        self.cloud.GetPointData().GetArray("v").Modified()
        self.window.Render()
        image = self._read()
        seconds = time.perf_counter() - t0
        _check(not np.array_equal(image, self.image), f"{self.label}: the frame at {phase_deg:g} deg did not change")
        self.image = image
        return seconds

    def close(self) -> None:
        self.window.Finalize()


def frame_figures(n_frames: int) -> tuple[dict, dict, int]:
    """Next-frame times of each path, interleaved frame by frame; first-frame times."""
    mesh, points, velocity = ods_frame_scene()
    paths = [SldvFrames(mesh, points, velocity, anti_aliasing=aa) for aa in ("fxaa", "msaa")]
    first = {p.label: p.first_s for p in paths}
    ods, camera = paths[0].plotter.sldv.ods, paths[0].plotter.camera
    paths.append(BareVTKFrames(mesh, points, velocity, scale=ods["scale"], clim=ods["clim"], camera=camera))
    times: dict[str, list[float]] = {p.label: [] for p in paths}
    for k in range(n_frames):
        for p in paths:
            times[p.label].append(p.next(10.0 * (k + 1)))
    for p in paths:
        p.close()
    return times, first, mesh.n_faces


def gif_figures(out: Path) -> tuple[float, float]:
    """The 36-frame GIF of the demo campaign; checks that the file holds 36 distinct frames."""
    import imageio.v3 as iio

    from sldv_pyvista.campaign_scene import load_fused, show_campaign

    camp, fusion, freq = load_fused(out / "campaign.sldv")
    p = pv.Plotter(off_screen=True, window_size=(800, 600))
    p.set_background("white")
    show_campaign(p, camp, fusion, frequency_hz=freq[0])
    t0 = time.perf_counter()
    gif = p.sldv.animate_ods(out / "ods.gif", frames=36, progress=False)
    seconds = time.perf_counter() - t0
    p.close()
    frames = iio.imread(gif, index=None)
    _check(frames.shape[:3] == (36, 600, 800), f"the GIF holds frames of shape {frames.shape}")
    _check(len({f.tobytes() for f in frames}) == 36, "the GIF's 36 frames are not all different")
    return seconds, gif.stat().st_size / 1024


def _row(label: str, values: list[float], bound: list[float] | None = None) -> str:
    med = statistics.median(values)
    ratio = f"x{med / statistics.median(bound):.2f}" if bound else ""
    return f"{label:<44}{med:>8.2f}   {min(values):.2f}-{max(values):.2f}   {ratio}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=7, help="next frames per path (after the first)")
    args = ap.parse_args()
    times, first, n_tri = frame_figures(args.frames)
    bound = times["bare VTK, glyph mapper, 4x MSAA"]
    print(f"1920x1080, {n_tri} triangles, 5000 arrows; {args.frames} frames per path, interleaved")
    print(f"{'next frame (new phase, render, read back)':<44}{'median s':>8}   range       / bound")
    for label, values in times.items():
        print(_row(f"  {label}", values, None if values is bound else bound))
    for label, seconds in first.items():
        print(f"{f'first frame, {label}':<44}{seconds:>8.2f}")

    from sldv_core.demo import run_demo

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_demo(out, n_points=150, picture=False)
        gif_s, size_kb = gif_figures(out)
        campaign = out / "campaign.sldv"
        t0 = time.perf_counter()
        mb = pv.read(campaign)
        read_s = time.perf_counter() - t0
        _check(mb["points"].n_points == 150, "pv.read gave the wrong number of points")
        t0 = time.perf_counter()
        pv.read(campaign)
        read2_s = time.perf_counter() - t0
    print(f"{'36-frame GIF, 800x600, demo (150 points)':<44}{gif_s:>8.2f}   ({size_kb:.0f} kB, 36 distinct frames)")
    print(f"{'pv.read(demo campaign.sldv): first':<44}{read_s:>8.2f}   (fusion)")
    print(f"{'pv.read(demo campaign.sldv): again':<44}{read2_s:>8.2f}")


if __name__ == "__main__":
    main()
