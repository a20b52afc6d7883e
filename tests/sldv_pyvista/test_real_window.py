"""``sldv register`` in a real window on our own Xvfb display, clicked with xdotool as a person would."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")

from xwindow import xdotool  # noqa: E402

from sldv_core import Campaign, SimulatedRig, read_targets  # noqa: E402

W, H = 900, 700


def _projected(mesh, points):
    """Where the targets land in the window: the same scene and camera (--view top) built off-screen."""
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    from sldv_pyvista.cli_register import top_view

    p = pv.Plotter(off_screen=True, window_size=(W, H))
    p.sldv.add_structure(mesh)
    top_view(p)
    p.render()
    c = vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    out = []
    for q in points:
        c.SetValue(*q)
        x, y = c.GetComputedDoubleDisplayValue(p.renderer)
        out.append((x, H - 1 - y))  # X11: origin top left
    pixel_mm = 2.0 * p.camera.parallel_scale / H
    p.close()
    return np.array(out), pixel_mm


def test_register_window_clicked_withxdotool(display, tmp_path):
    rig = SimulatedRig.default(seed=0, n_points=10)
    geometry = tmp_path / "plate.sldv"
    Campaign(name="plate", mesh=rig.mesh).save(geometry)
    targets = rig.register(0)
    inputs_csv = tmp_path / "inputs.csv"
    inputs_csv.write_text(targets.to_csv())
    scanner = tmp_path / "head.toml"
    rig.scanner.save(scanner)
    out_csv, shot = tmp_path / "P1_targets.csv", tmp_path / "window.png"
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    env["DISPLAY"] = display
    repo = Path(__file__).resolve().parents[2]
    app = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sldv_core.cli",
            "register",
            "--geometry",
            geometry,
            "--scanner",
            scanner,
            "--inputs",
            inputs_csv,
            "--out",
            out_csv,
            "--view",
            "top",
            "--window-size",
            f"{W}x{H}",
            "--screenshot",
            shot,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=repo,
    )
    try:
        found = xdotool(display, "search", "--sync", "--name", "sldv register", timeout=120)
        assert found.returncode == 0, found.stderr
        wid = found.stdout.split()[0]
        time.sleep(1.5)  # the first frame drawn
        where, pixel_mm = _projected(rig.mesh, targets.points)
        n = 5
        for x, y in where[:n]:
            assert xdotool(display, "mousemove", "--window", wid, int(round(x)), int(round(y))).returncode == 0
            assert xdotool(display, "click", "1").returncode == 0
            time.sleep(0.4)
        xdotool(display, "mousemove", "--window", wid, 3, 3)
        xdotool(display, "click", "1")  # the background: nothing added
        time.sleep(0.4)
        xdotool(display, "key", "--window", wid, "q")
        stdout, stderr = app.communicate(timeout=120)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    assert app.returncode == 0, stderr
    assert stdout.startswith(f"{n} targets written to {out_csv}"), stdout
    got = read_targets(out_csv)
    assert got.names == targets.names[:n]
    np.testing.assert_array_equal(got.inputs, targets.inputs[:n])
    err = got.points - targets.points[:n]
    assert np.abs(err[:, :2]).max() <= 1.5 * pixel_mm  # within the pick tolerance (integer pixels)
    np.testing.assert_allclose(err[:, 2], 0.0, atol=1e-3)  # on the faces
    assert "T (mm):" in stdout  # the pose summary (5 targets)
    # The screenshot of the real window: a target marker (blue, or red for an outlier) on each clicked target.
    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB")).astype(int)
    assert img.shape == (H, W, 3)
    for x, y in where[:n]:
        c, r = int(round(x)), int(round(y))
        win = img[max(r - 7, 0) : r + 8, max(c - 7, 0) : c + 8]
        blue = (win[..., 2] > 150) & (win[..., 0] < 80)
        red = (win[..., 0] > 180) & (win[..., 1] < 80)
        assert (blue | red).sum() > 5, (c, r)
