"""The ParaView batch examples render the campaign: checked by their pixels, in one process and under MPI."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

pytestmark = pytest.mark.paraview


def image(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def classify(img: np.ndarray) -> dict:
    """Fractions of the frame: background (white), structure (grey), warm arrow colours (the ODS's largest)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    white = (img >= 250).all(axis=2)
    grey = (np.abs(r - g) < 12) & (np.abs(g - b) < 20) & (r > 90) & (r < 235)
    warm = (r >= 100) & (r - b >= 60) & (r - g >= 30)
    coloured = (img.max(axis=2) - img.min(axis=2)) > 80
    return {"background": white.mean(), "structure": grey.mean(), "warm": warm.mean(), "coloured": coloured.mean()}


def run_example(pv_tools, name, cwd, campaign, *, mpi_display=None):
    script = pv_tools.root / "examples" / name
    if mpi_display is None:
        pv_tools.require("pvbatch", "xvfb-run")
        cmd, env = pv_tools.xvfb_run + ["pvbatch", str(script), str(campaign)], pv_tools.env()
    else:
        pv_tools.require("pvbatch", "mpirun")
        env = pv_tools.env(DISPLAY=mpi_display, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = ["mpirun", "-np", "2", "-x", "DISPLAY", "-x", "PYTHONPATH", "pvbatch", str(script), str(campaign)]
    for attempt in range(3):
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900, env=env)
        # xvfb-run -a can pick the display number another run is taking, and an X connection now and then
        # fails as the window is made: both are the shared machine's X servers, not the plugin; run again.
        said = proc.stdout + proc.stderr  # (ParaView's logger writes to either)
        if proc.returncode == 0 or not ("CreateAWindow" in said or "xvfb-run: error" in said):
            break
    assert proc.returncode == 0, f"{name} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def check_campaign_image(img):
    parts = classify(img)
    assert img.shape == (800, 1200, 3)
    assert 0.3 < parts["background"] < 0.9, parts  # not blank, not all structure
    assert parts["structure"] > 0.05, parts  # the plate and its clamp in grey
    assert parts["warm"] > 0.001, parts  # the largest ODS arrows, red/orange on the colour map
    return parts


def test_campaign_images_one_process_and_mpi(pv_tools, tmp_path, demo_campaign, xvfb_display):
    one, two = tmp_path / "one", tmp_path / "mpi"
    one.mkdir()
    two.mkdir()
    proc = run_example(pv_tools, "paraview_campaign_images.py", one, demo_campaign)
    pngs = sorted(one.glob("sldv_line*_*Hz.png"))
    assert [p.name for p in pngs] == ["sldv_line0_45.696Hz.png"]
    for line in proc.stdout.splitlines():
        if "differs from the stored pose" in line:
            assert float(line.split(" by ")[1].split()[0]) < 1e-6, line
    check_campaign_image(image(pngs[0]))
    state = (one / "sldv_campaign.pvsm").read_text()
    for proxy in ("SLDVCampaignReader", "SLDVPose", "SLDVFusion", "Glyph"):
        assert f'type="{proxy}"' in state, proxy

    run_example(pv_tools, "paraview_campaign_images.py", two, demo_campaign, mpi_display=xvfb_display)
    a, b = image(pngs[0]), image(two / pngs[0].name)
    check_campaign_image(b)
    differ = (np.abs(a - b).max(axis=2) > 32).mean()
    assert differ < 0.01, f"{differ:.2%} of the pixels differ between 1 and 2 MPI ranks"


def test_ods_animation_frames(pv_tools, tmp_path, demo_campaign):
    run_example(pv_tools, "paraview_animate_ods.py", tmp_path, demo_campaign)
    frames = [image(tmp_path / f"ods_frame_{k:02d}.png") for k in range(12)]
    parts = [classify(f) for f in frames]
    assert all(0.3 < p["background"] < 0.95 for p in parts), parts
    assert parts[0]["warm"] > 0.005 and parts[6]["warm"] > 0.005, parts  # the tip at its extremes: red
    # half a cycle apart the plate is warped the other way: the frames differ, a full cycle repeats
    half = (np.abs(frames[0] - frames[6]).max(axis=2) > 32).mean()
    step = (np.abs(frames[0] - frames[1]).max(axis=2) > 32).mean()
    assert half > 0.02, half
    assert step > 0.001, step
    # phase 90 deg (frame 3) and 270 deg (frame 9) are mirror states as well
    assert (np.abs(frames[3] - frames[9]).max(axis=2) > 32).mean() > 0.005
