"""The ParaView GUI itself, under Xvfb, with the plugin found through PV_PLUGIN_PATH: a campaign, fused, on screen."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.paraview


def test_gui_loads_the_plugin_and_renders_a_campaign(pv_tools, tmp_path, demo_campaign, xvfb_display):
    pv_tools.require("paraview")
    shot, result = tmp_path / "gui.png", tmp_path / "gui.json"
    env = pv_tools.env(
        DISPLAY=xvfb_display,
        PV_PLUGIN_PATH=str(pv_tools.plugin.parent),
        SLDV_CAMPAIGN=str(demo_campaign),
        SLDV_SCREENSHOT=str(shot),
        SLDV_RESULT=str(result),
        HOME=str(tmp_path),
    )  # a fresh settings folder: no user's settings, no first-run dialogs
    env["PV_PLUGIN_PATH"] = str(pv_tools.plugin.parent)
    script = Path(__file__).with_name("gui_script.py")
    assert script.is_file(), script  # ParaView waits, without a word, for a --script that is not there
    proc = subprocess.run(
        ["paraview", "--dr", f"--script={script}"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert result.exists(), f"the GUI script did not finish (exit {proc.returncode}):\n{proc.stderr[-3000:]}"
    out = json.loads(result.read_text())
    assert "error" not in out, out
    assert out["proxies"] == ["SLDVCampaignReader", "SLDVFusion", "SLDVPose", "SLDVLinesOfSight", "SLDVUFFReader"]
    assert out["n_points"] == 150
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape == (700, 1000, 3)
    background = img[0, 0]
    differs = (np.abs(img - background).max(axis=2) > 30).mean()
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    reddish = ((r - b > 40) & (r - g > 20)).mean()
    assert 0.05 < differs < 0.9, differs  # the plate fills part of the frame
    assert reddish > 0.002, reddish  # the largest arrows, warm on the |v| colour map
