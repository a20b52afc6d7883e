"""Full scans against the controller simulator on the simulated rig, over real TCP on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.aiming import aim, make_scan_list
from sldv_core.campaign import Campaign
from sldv_core.fusion import fuse, line_of_sight
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.runner import JsonLinesSink, run_scan
from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def rig():
    return SimulatedRig.default(seed=3, n_points=40)


def _scan_list(rig, head):
    res = aim(rig.scanner, rig.heads[head], rig.measurement_points, normals=rig.normals)
    sl = make_scan_list(res, rig.point_ids)
    assert len(sl) == len(rig.point_ids), sl.skipped  # every point reachable from every head
    return sl


def test_cli_scan_of_one_head_matches_the_truth(rig, start_sim, tmp_path):
    head = 1
    sim = start_sim(rig, head=head, seed=11)
    sl = _scan_list(rig, head)
    sl.save(tmp_path / "head.scan.csv")
    out = tmp_path / "head.jsonl"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.scan",
            str(tmp_path / "head.scan.csv"),
            "--out",
            str(out),
            "--placement",
            "H1",
            "--port",
            str(sim.port),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"placement H1: {len(sl)} measured, 0 already in the file, 0 failed" in proc.stdout
    assert f"[{len(sl)}/{len(sl)}]" in proc.stderr
    rows = JsonLinesSink(out).rows()
    assert [r["point_id"] for r in rows] == sl.point_ids
    got = np.array([r["value"] for r in rows])
    inputs = np.array([r["inputs"] for r in rows])
    np.testing.assert_allclose(inputs, sl.inputs, atol=1e-5)  # float32 feedback
    idx = [rig.point_ids.index(p) for p in sl.point_ids]
    e = line_of_sight(rig.scanner, rig.heads[head], sl.inputs)
    truth = np.einsum("ij,ij->i", e, rig.velocity(rig.measurement_points[idx]))
    z = np.concatenate([(got - truth).real, (got - truth).imag]) / rig.ldv_sigma_mm_s
    assert np.abs(z).max() < 4.5 and 0.6 < z.std() < 1.5
    # a second run resumes: nothing to do, nothing duplicated
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.scan",
            str(tmp_path / "head.scan.csv"),
            "--out",
            str(out),
            "--placement",
            "H1",
            "--port",
            str(sim.port),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert proc.returncode == 0 and f"0 measured, {len(sl)} already in the file" in proc.stdout
    assert len(JsonLinesSink(out).rows()) == len(sl)


def test_three_heads_fused_match_the_truth_within_uncertainty(rig, start_sim, tmp_path):
    camp = Campaign.create(
        tmp_path / "three.sldv",
        name="modbus 3 heads",
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
    )
    pids = []
    for head in range(3):
        sim = start_sim(rig, head=head, seed=100 + head, settle_time_s=0.0)
        pid = camp.add_placement(rig.scanner, pose=rig.heads[head], true_pose=rig.heads[head])
        with ScannerController("127.0.0.1", sim.port) as ctl:
            rep = run_scan(ctl, _scan_list(rig, head), camp, pid)
        assert rep.complete and len(rep.measured) == len(rig.point_ids)
        pids.append(pid)
    camp.close()
    camp = Campaign.load(tmp_path / "three.sldv")
    values, inputs, freq = camp.stack()
    assert values.shape == (len(rig.point_ids), 3, 1) and freq.tolist() == [pytest.approx(rig.frequency_hz)]
    e = np.stack([line_of_sight(rig.scanner, rig.heads[k], inputs[:, k]) for k in range(3)], axis=1)
    res = fuse(e, values[..., 0], ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    assert res.fused.all()
    err = res.velocity - rig.velocity(rig.measurement_points)
    chi2 = []
    for part, cov in ((err.real, res.covariance), (err.imag, res.covariance_imag)):
        for r, c in zip(part, cov):
            chi2.append(r @ np.linalg.solve(c, r))
    chi2 = np.array(chi2)
    # 3 degrees of freedom each: mean 3; the largest of 80 stays well under 20
    assert 2.0 < chi2.mean() < 4.2 and chi2.max() < 20


def test_ctrl_c_mid_scan_keeps_every_measurement_and_the_next_run_resumes(rig, start_sim, tmp_path):
    # 5 ms per point in the simulator: the scan is still running when the signal comes.
    head = 0
    sim = start_sim(rig, head=head, seed=12, measure_period_s=0.005)
    sl = _scan_list(rig, head)
    sl.save(tmp_path / "head.scan.csv")
    path = tmp_path / "run.sldv"
    with Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals) as c:
        c.add_placement(rig.scanner, pose=rig.heads[head], placement_id="P1")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [
        sys.executable,
        "-m",
        "sldv_core.cli.scan",
        str(tmp_path / "head.scan.csv"),
        "--out",
        str(path),
        "--placement",
        "P1",
        "--port",
        str(sim.port),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    for _ in range(10):  # ten points stored (each with its durable commit), then Ctrl-C
        assert proc.stderr.readline().startswith("[")
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.splitlines()[-1] == "sldv scan: interrupted", err
    assert "Traceback" not in err
    with Campaign.open(path, readonly=True) as c:
        done = c.measured_points("P1")
    assert 10 <= len(done) < len(sl)  # every point it said it took, and it did stop
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"{len(sl) - len(done)} measured, {len(done)} already in the file, 0 failed" in proc.stdout
    with Campaign.open(path, readonly=True) as c:
        assert sorted(c.measured_points("P1")) == sorted(sl.point_ids)
        assert c.n_measurements == len(sl)  # none twice
