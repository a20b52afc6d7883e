"""`sldv scan` checks each point's beam as it stores it, against the controller simulator over real TCP."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core import estimate_pose
from sldv_core.aiming import ScanList, aim, make_scan_list
from sldv_core.campaign import Campaign
from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[3]


def _scan(tmp_path, port, *extra):
    cmd = [sys.executable, "-m", "sldv_core.cli.scan", str(tmp_path / "head.scan.csv"), "--out"]
    cmd += [str(tmp_path / "run.sldv"), "--placement", "P1", "--port", str(port), *extra]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=60)


def test_a_point_whose_stored_inputs_aim_elsewhere_is_named_and_kept_flagged(start_sim, tmp_path):
    rig = SimulatedRig.default(seed=3, n_points=40)
    head = 0
    sim = start_sim(rig, head=head, seed=21)
    sl = make_scan_list(aim(rig.scanner, rig.heads[head], rig.measurement_points, normals=rig.normals), rig.point_ids)
    # two rows of the list carry each other's inputs: those points are aimed at each other
    ids, x = list(sl.point_ids), np.array(sl.inputs)
    a, b = ids.index(rig.point_ids[3]), ids.index(rig.point_ids[30])
    x[[a, b]] = x[[b, a]]
    ScanList(ids, x, input_unit=sl.input_unit).save(tmp_path / "head.scan.csv")
    ts = rig.register(head, rng=5)
    with Campaign.create(
        tmp_path / "run.sldv", point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ) as c:
        c.add_placement(rig.scanner, pose=estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names))
    proc = _scan(tmp_path, sim.port)
    assert proc.returncode == 3, proc.stderr  # all measured, but two beams miss their points
    assert f"placement P1: {len(ids)} measured, 0 already in the file, 0 failed" in proc.stdout
    named = re.findall(
        r"^  beam misses (\S+): its beam passes ([\d.]+) mm from the point \(tolerance 2 mm\): stored, flagged$",
        proc.stdout,
        re.M,
    )
    assert sorted(p for p, _ in named) == sorted([rig.point_ids[3], rig.point_ids[30]]), proc.stdout
    miss = np.linalg.norm(rig.measurement_points[3] - rig.measurement_points[30])
    assert all(0.5 * miss < float(m) < 1.5 * miss for _, m in named)  # about the distance between the two
    assert "2 stored measurements whose beam misses its point" in proc.stdout
    # said as it went, point by point
    assert f"sldv scan: P1 point {rig.point_ids[3]}: its beam passes" in proc.stderr
    with Campaign.open(tmp_path / "run.sldv", readonly=True) as c:
        assert c.n_measurements == len(ids)  # nothing lost
        flagged = {m.point_id for m in c.iter_measurements() if "beam_miss" in m.meta}
    assert flagged == {rig.point_ids[3], rig.point_ids[30]}


def test_a_correct_list_flags_nothing_and_a_fixed_tolerance_is_checked(start_sim, tmp_path):
    rig = SimulatedRig.default(seed=3, n_points=12)
    sim = start_sim(rig, head=1, seed=22)
    sl = make_scan_list(aim(rig.scanner, rig.heads[1], rig.measurement_points, normals=rig.normals), rig.point_ids)
    sl.save(tmp_path / "head.scan.csv")
    with Campaign.create(tmp_path / "run.sldv", point_ids=rig.point_ids, points=rig.measurement_points) as c:
        c.add_placement(rig.scanner, pose=rig.heads[1])
    proc = _scan(tmp_path, sim.port, "--beam-tolerance", "-2")
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [  # argparse's usage error
        "sldv scan: error: argument --beam-tolerance: must be a number > 0 mm; got -2 (see sldv scan --help)"
    ]
    proc = _scan(tmp_path, sim.port)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "beam misses" not in proc.stdout and "its beam passes" not in proc.stderr
