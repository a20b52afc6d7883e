"""`sldv fuse` on a campaign big enough to stream: progress, Ctrl-C and a failing disk leave the file as it was."""

from __future__ import annotations

import os
import re
import resource
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core import Campaign, Pose, SimulatedRig
from sldv_core.campaign import load_fusion

REPO = Path(__file__).resolve().parents[3]
N_POINTS, N_LINES, BLOCK = 3000, 1024, 32  # 147 MB of readings, 32 blocks


def _sldv(*args, preexec=None, **env_vars) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), **env_vars)
    return subprocess.Popen(
        [sys.executable, "-m", "sldv_core.cli", *map(str, args)],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=preexec,
    )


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
    out, err = _finish(p)
    assert p.returncode == 0 and f"{N_POINTS} of {N_POINTS} points" in out, (out, err)
    return path


def _finish(p: subprocess.Popen, timeout: float = 300) -> tuple[str, str]:
    """Its stdout and stderr once it ends; killed (never left running) if it does not end in time."""
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        raise


def _stored(path: Path) -> bytes:
    with Campaign.open(path, readonly=True) as c:
        return load_fusion(c).velocity.tobytes()


def test_progress_goes_to_stderr_and_quiet_silences_it(campaign):
    p = _sldv("fuse", campaign, "--lines-per-block", 256)
    out, err = _finish(p)
    assert p.returncode == 0
    # Not a terminal: a line at the first block and at every quarter.
    # (a slow run also says the time left: " (about 3 s left)", from the rate so far)
    shown = [re.sub(r" \(about \d+(\.\d)? (s|min|h) left\)$", "", line) for line in err.splitlines()]
    assert shown == [f"  fused lines: {k}/{N_LINES}" for k in (256, 512, 768, 1024)]
    p = _sldv("fuse", campaign, "--quiet")
    out, err = _finish(p)
    assert p.returncode == 0 and err == "" and "stored the fused ODS" in out


def test_ctrl_c_during_a_fusion_keeps_the_earlier_result(campaign):
    before = _stored(campaign)
    p = _sldv("fuse", campaign, "--lines-per-block", BLOCK, "--min-heads", 3)
    first = p.stderr.readline()  # the first block is fused and being stored: interrupt now
    assert first == f"  fused lines: {BLOCK}/{N_LINES}\n"
    p.send_signal(signal.SIGINT)
    out, err = _finish(p)
    assert p.returncode == 130, (out, first + err)
    assert err.splitlines()[-1] == "sldv fuse: interrupted" and "Traceback" not in err
    assert _stored(campaign) == before  # the old result, whole; the new one's rows are never seen
    p = _sldv("fuse", campaign, "--quiet")  # and the file takes the next fusion
    assert _finish(p) and p.returncode == 0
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
    out, err = _finish(p)
    assert p.returncode == 1 and out == "", (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"sldv fuse: error: {path}: cannot write the campaign file ("), err
    assert _stored(path) == before
    p = _sldv("fuse", path, "--quiet")  # with room again, it fuses
    assert _finish(p) and p.returncode == 0 and _stored(path) == before


def test_two_fusions_of_one_file_at_once(campaign):
    # Each writes its own uncommitted result; commits are serialised. The later commit wins, and an
    # earlier fusion whose result a later commit deleted says so in one line.
    before = _stored(campaign)
    procs = [_sldv("fuse", campaign, "--quiet", "--lines-per-block", 128) for _ in range(2)]
    results = [_finish(p) + (p.returncode,) for p in procs]
    codes = sorted(r[2] for r in results)
    assert codes in ([0, 0], [0, 1]), results
    for out, err, code in results:
        if code == 1:
            assert err == (
                "sldv fuse: error: this fusion was deleted by a later fusion committed meanwhile; run it again\n"
            ), err
        else:
            assert err == "" and "stored the fused ODS" in out
    assert _stored(campaign) == before
    with sqlite3.connect(f"file:{campaign}?mode=ro", uri=True) as conn:  # one result, no rows of another
        assert conn.execute("SELECT COUNT(*) FROM fusion_runs").fetchone()[0] == 1
        assert conn.execute("SELECT COUNT(DISTINCT gen) FROM fusion_arrays").fetchone()[0] == 1


_APPENDER = """
import sys
import numpy as np
from sldv_core import Campaign, SimulatedRig
path, n = sys.argv[1], int(sys.argv[2])
rig = SimulatedRig.default(seed=4, n_points=16)
with Campaign.open(path) as c:
    pid = c.add_placement(rig.scanner, pose=rig.heads[0], placement_id="P4")
    print("started", flush=True)
    freq = np.linspace(1.0, 800.0, 1024)
    for k in range(n):  # what `sldv scan` does: one durable commit per point
        c.append_measurement(pid, str(k), np.full(1024, 1.0 + k), frequency_hz=freq, inputs=[0.0, 0.0])
print("appended", n, flush=True)
"""


def test_a_fusion_while_another_process_appends(campaign, tmp_path):
    before = _stored(campaign)
    path = tmp_path / "busy.sldv"
    with sqlite3.connect(campaign) as conn:
        conn.execute("VACUUM INTO ?", (str(path),))
    env = dict(os.environ, PYTHONPATH=str(REPO))
    appender = subprocess.Popen(
        [sys.executable, "-c", _APPENDER, str(path), "400"],
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert appender.stdout.readline() == "started\n"
    fuse = _sldv("fuse", path, "--quiet", "--placements", "P1,P2,P3", "--lines-per-block", 64)
    f_out, f_err = _finish(fuse)
    a_out, a_err = _finish(appender)
    assert fuse.returncode == 0 and f_err == "", f_err
    assert appender.returncode == 0 and a_out == "appended 400\n", a_err
    assert _stored(path) == before
    with Campaign.open(path, readonly=True) as c:
        assert len(c.measured_points("P4")) == 400


def test_out_of_memory_is_one_line_that_says_what_to_lower(campaign):
    # The address space this process needs after its imports, plus 100 MB: a block of 1024 lines
    # (147 MB of readings) does not fit. (Fusing under such a limit is not tried: Debian's OpenBLAS
    # then hangs in its batched products instead of failing.)
    # One BLAS thread: each OpenBLAS thread reserves address space of its own.
    env = dict(os.environ, PYTHONPATH=str(REPO), OPENBLAS_NUM_THREADS="1")
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sldv_core.cli.fuse, sldv_core.campaign, numpy\n"
            "print(next(int(l.split()[1]) for l in open('/proc/self/status') "
            "if l.startswith('VmSize:')))",
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    limit = (int(probe.stdout) << 10) + (100 << 20)

    def small_memory():
        resource.setrlimit(resource.RLIMIT_AS, (limit, resource.RLIM_INFINITY))

    before = _stored(campaign)
    p = _sldv("fuse", campaign, "--quiet", "--lines-per-block", N_LINES, preexec=small_memory, OPENBLAS_NUM_THREADS="1")
    out, err = _finish(p)
    assert p.returncode == 1 and "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("sldv fuse: error: out of memory: ") and err.endswith(
        f"; a smaller --lines-per-block (now {N_LINES}) needs less\n"
    ), err
    assert _stored(campaign) == before


def test_a_fusion_of_no_point_fails_with_the_reasons_counted(tmp_path, capsys):
    from sldv_core.cli import main as sldv_main
    from sldv_core.demo import run_demo

    run_demo(tmp_path, n_points=20, picture=False)
    capsys.readouterr()
    assert sldv_main(["fuse", str(tmp_path / "campaign.sldv"), "--max-condition", "1.0", "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == "sldv fuse: error: no point was fused (20 condition number above --max-condition)"


def test_a_fusion_without_ldv_noise_says_so_in_the_report_and_the_csv(tmp_path, capsys):
    from sldv_core import Campaign, SimulatedRig, aim
    from sldv_core.cli import main as sldv_main

    rig = SimulatedRig.default(seed=1, n_points=12)
    path = tmp_path / "run.sldv"
    c = Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        for point, x in zip(rig.point_ids, aim(rig.scanner, head, rig.measurement_points).inputs):
            c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[45.0], inputs=x)
    c.close()
    assert sldv_main(["fuse", str(path), "--quiet"]) == 0  # neither --ldv-sigma nor the campaign's
    capsys.readouterr()
    assert sldv_main(["report", str(path)]) == 0
    report = capsys.readouterr().out
    assert "equal weights, uncertainty from the pose covariances only" in report
    assert "uncertainty from LDV noise" not in report and "note: no LDV noise given" in report
    assert sldv_main(["export", str(path), "--csv", str(tmp_path / "ods.csv"), "--quiet"]) == 0
    head = (tmp_path / "ods.csv").read_text().splitlines()[:3]
    assert head[1].startswith("# note: no LDV noise given") and head[2].startswith("point_id,")
    assert "sldv export: note: no LDV noise given" in capsys.readouterr().err
