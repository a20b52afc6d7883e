"""Off-screen rendering speed of the PyVista plugin: a 1920x1080 frame, a 36-frame GIF, pv.read of a campaign.

- frame: the simulated plate and clamp re-meshed to about 50 000 triangles
  with 5 000 ODS arrows, 1920 x 1080 off-screen (EGL): the first frame
  (window, shaders, uploads) and the next ones (new phase: arrows rebuilt,
  render, read back), target < 1 s after the first;
- GIF: one 36-frame cycle of the demo campaign's ODS at 800 x 600 through
  ``plotter.sldv.animate_ods`` (target < 30 s);
- ``pv.read`` of the demo campaign (``sldv demo --points 150``, made first):
  fusion and the multiblock.

Run: .venv/bin/python benchmarks/plugin_rendering.py [--frames 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402

from sldv_core.sim import plate_mesh  # noqa: E402


def frame_figures(n_frames: int) -> tuple[int, int, float, list]:
    mesh = plate_mesh(nx=155, ny=80)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(0, 300, 5000), rng.uniform(0, 200, 5000), np.zeros(5000)]
    vel = np.c_[0.1 * pts[:, 1], np.zeros(5000), pts[:, 0] * (1 + 0.3j)]
    t0 = time.perf_counter()
    p = pv.Plotter(off_screen=True, window_size=(1920, 1080))
    p.set_background("white")
    p.sldv.add_structure(mesh)
    p.sldv.add_ods(vel, pts)
    p.sldv.view_isometric()
    img = p.screenshot(return_img=True)
    first = time.perf_counter() - t0
    assert img.shape[:2] == (1080, 1920)
    later = []
    for k in range(n_frames):
        t0 = time.perf_counter()
        p.sldv.set_phase(10.0 * (k + 1))
        p.screenshot(return_img=True)
        later.append(time.perf_counter() - t0)
    n_arrows = len(pts)
    p.close()
    return mesh.n_faces, n_arrows, first, later


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=5, help="frames after the first")
    args = ap.parse_args()
    n_tri, n_arrows, first, later = frame_figures(args.frames)
    print(f"{'figure':<58}{'seconds':>10}")
    print(f"{f'1920x1080 frame, {n_tri} triangles, {n_arrows} arrows: first':<58}{first:>10.2f}")
    print(f"{'  next frames (new phase), median of ' + str(len(later)):<58}{statistics.median(later):>10.2f}")
    print(f"{'  next frames, max':<58}{max(later):>10.2f}")

    from sldv_core.demo import run_demo

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        run_demo(out, n_points=150, picture=False)
        campaign = out / "campaign.sldv"
        t0 = time.perf_counter()
        mb = pv.read(campaign)
        read_s = time.perf_counter() - t0
        assert mb["points"].n_points == 150
        t0 = time.perf_counter()
        mb = pv.read(campaign)
        read2_s = time.perf_counter() - t0

        from sldv_pyvista.campaign_scene import load_fused, show_campaign

        camp, fusion, freq = load_fused(campaign)
        p = pv.Plotter(off_screen=True, window_size=(800, 600))
        p.set_background("white")
        show_campaign(p, camp, fusion, frequency_hz=freq[0])
        t0 = time.perf_counter()
        gif = p.sldv.animate_ods(out / "ods.gif", frames=36, progress=False)
        gif_s = time.perf_counter() - t0
        size_kb = gif.stat().st_size / 1024
        p.close()
    print(f"{'36-frame GIF, 800x600, demo campaign (150 points)':<58}{gif_s:>10.2f}   ({size_kb:.0f} kB)")
    print(f"{'pv.read(demo campaign.sldv): first (imports, fusion)':<58}{read_s:>10.2f}")
    print(f"{'pv.read(demo campaign.sldv): again':<58}{read2_s:>10.2f}")


if __name__ == "__main__":
    main()
