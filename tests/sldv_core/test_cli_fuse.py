"""`sldv fuse` on a campaign big enough to stream: progress, Ctrl-C and a failing disk leave the file as it was."""

from __future__ import annotations

import os
import resource
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core import Campaign, Pose, SimulatedRig
from sldv_core.campaign_fusion import load_fusion

REPO = Path(__file__).resolve().parents[2]
N_POINTS, N_LINES, BLOCK = 3000, 1024, 32  # 147 MB of readings, 32 blocks


def _sldv(*args, preexec=None) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-m", "sldv_core.cli", *map(str, args)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    """N_POINTS points on the plate x 3 registered heads x N_LINES lines (bulk appends), fused once."""
    rig = SimulatedRig.default(seed=4, n_points=16)
    rng = np.random.default_rng(4)
    pts = np.c_[rng.uniform(-140, 140, N_POINTS), rng.uniform(-90, 90, N_POINTS), np.full(N_POINTS, 2.5)]
    ids = [str(k) for k in range(N_POINTS)]
    path = tmp_path_factory.mktemp("fuse") / "big.sldv"
    freq = np.linspace(1.0, 800.0, N_LINES)
    with Campaign.create(path, point_ids=ids, points=pts, meta={"ldv_sigma_mm_s": 0.2}) as c:
        for h in rig.heads:
            pid = c.add_placement(rig.scanner, pose=Pose(h.rotation, h.translation, np.diag([1e-8] * 3 + [0.25] * 3)))
            inputs = rig.scanner.inverse(h.structure_to_head(pts))[0]
            vals = rng.normal(size=(N_POINTS, N_LINES)) + 1j * rng.normal(size=(N_POINTS, N_LINES))
            c.append_measurements(pid, ids, vals, frequency_hz=freq, inputs=inputs)
    p = _sldv("fuse", path, "--lines-per-block", 256)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0 and f"{N_POINTS} of {N_POINTS} points" in out, (out, err)
    return path


def _stored(path: Path) -> bytes:
    with Campaign.open(path, readonly=True) as c:
        return load_fusion(c).velocity.tobytes()


def test_progress_goes_to_stderr_and_quiet_silences_it(campaign):
    p = _sldv("fuse", campaign, "--lines-per-block", 256)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0
    # Not a terminal: a line at the first block and at every quarter.
    assert err.splitlines() == [f"  fused lines: {k}/{N_LINES}" for k in (256, 512, 768, 1024)]
    p = _sldv("fuse", campaign, "--quiet")
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0 and err == "" and "stored the fused ODS" in out


def test_ctrl_c_during_a_fusion_keeps_the_earlier_result(campaign):
    before = _stored(campaign)
    p = _sldv("fuse", campaign, "--lines-per-block", BLOCK, "--min-heads", 3)
    first = p.stderr.readline()  # the first block is fused and being stored: interrupt now
    assert first == f"  fused lines: {BLOCK}/{N_LINES}\n"
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 130, (out, first + err)
    assert err.splitlines()[-1] == "sldv fuse: interrupted" and "Traceback" not in err
    assert _stored(campaign) == before  # the old result, whole; the new one's rows are never seen
    p = _sldv("fuse", campaign, "--quiet")  # and the file takes the next fusion
    assert p.wait(timeout=300) == 0
    assert _stored(campaign) == before  # same readings, same result


def test_a_write_failure_mid_fusion_is_one_line_and_keeps_the_earlier_result(campaign, tmp_path):
    before = _stored(campaign)
    path = tmp_path / "full.sldv"
    with sqlite3.connect(campaign) as conn:  # a copy without free pages: a new result must grow the file
        conn.execute("VACUUM INTO ?", (str(path),))
    size = path.stat().st_size

    def small_disk():
        # The file may grow by 4 MB: the fusion starts (its per-point arrays take about 1 MB) and
        # the worker storing the first block (37 MB in 8 MB rows) hits the limit.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (size + (4 << 20), resource.RLIM_INFINITY))

    p = _sldv("fuse", path, "--quiet", preexec=small_disk)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 1 and out == "", (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"sldv fuse: error: {path}: cannot write the campaign file ("), err
    assert _stored(path) == before
    p = _sldv("fuse", path, "--quiet")  # with room again, it fuses
    assert p.wait(timeout=300) == 0 and _stored(path) == before
