"""The rehearsal of docs/campaign-workflow.md, shell commands only, gives the truth back.

Its ``sh`` block (section "Rehearse from the shell, on your own structure") is run as
tests/test_readme.py runs every block (bash, ``set -euo pipefail``, the fixed port replaced by a free
one, background jobs left running fail the run), in a scratch folder that holds what the guide's
blocks made before it: ``out/plate_model.unv``, the FE plate model of examples/fe_correlation.py.
``sldv`` is this checkout's command line. The fused ODS must correlate with the simulator's mode (MAC >
0.99) and every registered pose must lie within 3 sigma of the true pose in ``out/rig/truth.json``.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)  # as tests/test_readme.py reads blocks
SECTION = "## Rehearse from the shell, on your own structure"


def rehearsal_block() -> str:
    section = (ROOT / "docs" / "campaign-workflow.md").read_text().split(SECTION, 1)[1].split("\n## ", 1)[0]
    blocks = [m.group(2) for m in FENCE.finditer(section) if m.group(1).strip() == "sh"]
    assert len(blocks) == 1, "the section has one sh block"
    return blocks[0]


def test_the_block_is_run_as_the_readme_test_runs_it():
    block = rehearsal_block()
    assert block.count("--port 5020") == 3 and "kill $sim" in block and "wait $sim" in block
    for step in ("sldv plan", "controller-sim", "register-targets", "add-placement", "sldv scan", "fuse", "correlate"):
        assert step in block, step


@pytest.mark.slow
def test_the_shell_rehearsal_gives_back_the_mode_and_the_poses(tmp_path):
    from scipy.spatial.transform import Rotation

    from sldv_core import Campaign

    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugin")]))
    subprocess.run(
        [sys.executable, str(ROOT / "examples" / "fe_correlation.py")], cwd=out, env=env, check=True, timeout=600
    )
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "sldv").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m sldv_core.cli "$@"\n')
    (bin_dir / "sldv").chmod(0o755)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env['PATH']}"
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    body = re.sub(r"(--port\s+)5020\b", lambda m: f"{m.group(1)}{port}", rehearsal_block())
    script = (
        "set -euo pipefail\n"
        "trap 'for j in $(jobs -p); do kill -9 $j 2>/dev/null || true; done' EXIT\n"
        + body
        + 'left=$(jobs -rp)\n[ -z "$left" ] || { echo "background jobs left running: $left" >&2; exit 3; }\n'
    )
    r = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    # what the simulator says it plays
    for k in range(3):
        log = (out / f"sim{k}.log").read_text()
        assert log.startswith("listening on 127.0.0.1:") and f"\nhead {k} (H{k + 1} of out/plan.json) of 3: at (" in log
        assert "targets: 8 (" in log and "in out/rig/targets.csv" in log and "LDV noise: 0.2 mm/s" in log
        assert (
            "FE mode 3 at 153.846 Hz" in log and "scanner: simulated chen-zhu-2016 head (out/rig/scanner.toml)" in log
        )
    # the MAC against the FE mode the simulator vibrated in
    best = re.search(r"^\s+3\s+153\.846\s+([0-9.]+)\s+<- best$", r.stdout, re.M)
    assert best, r.stdout[-2000:]
    assert float(best.group(1)) > 0.99
    # each registered pose within 3 sigma of the truth
    truth = json.loads((out / "rig" / "truth.json").read_text())
    assert truth["frequency_hz"] == pytest.approx(153.846, abs=1e-3) and len(truth["heads"]) == 3
    plan = json.loads((out / "plan.json").read_text())
    with Campaign.open(out / "rehearse.sldv", readonly=True) as c:
        for k, head in enumerate(truth["heads"]):
            np.testing.assert_allclose(head["translation_mm"], plan["heads"][k]["position_mm"], atol=1e-9)
            pose = c.placements[f"P{k}"].pose
            sd = np.sqrt(np.diag(pose.covariance))
            dt = pose.translation - np.array(head["translation_mm"])
            dr = (pose.rotation * Rotation.from_quat(head["quaternion_xyzw"]).inv()).as_rotvec()
            z = np.r_[dr, dt] / sd
            assert np.all(np.abs(z) < 3.0), (k, z)
            assert np.linalg.norm(dt) > 0  # estimated, not copied from the truth
