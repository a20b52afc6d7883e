"""sldv_core inside ParaView's pvbatch (under xvfb-run), the way batch scripts will use it."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).parent

pytestmark = pytest.mark.paraview


def test_pose_in_pvbatch(data_dir):
    if shutil.which("pvbatch") is None or shutil.which("xvfb-run") is None:
        pytest.skip(
            "pvbatch and xvfb-run are required (Debian packages paraview, xvfb); ./dev/test installs them as root"
        )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        ["xvfb-run", "-a", "pvbatch", str(HERE / "pose_in_pvbatch.py"), str(data_dir)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("SLDV-JSON ")), None)
    assert line is not None, f"pvbatch printed no result (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    out = json.loads(line[len("SLDV-JSON ") :])
    assert out["versions"]["numpy"].startswith("1.24"), out["versions"]
    assert out["excluded"] == ["5"]
    np.testing.assert_allclose(out["T"], [5000, 8000, 10000], atol=0.01)
