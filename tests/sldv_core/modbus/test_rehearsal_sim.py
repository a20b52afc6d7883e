"""`sldv controller-sim --geometry FILE --plan plan.json --rig-out DIR --operator` over real TCP on 127.0.0.1."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there
pytest.importorskip("pyuff")

from sldv_core import SimulatedRig, read_geometry, read_modes  # noqa: E402
from sldv_core.geometry import read_ods  # noqa: E402
from sldv_core.modbus.client import ScannerController  # noqa: E402
from sldv_core.pose import Scanner, estimate_pose, read_targets  # noqa: E402
from sldv_core.workflow import read_points_table  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

_spec = importlib.util.spec_from_file_location(
    "_chain", ROOT / "tests" / "sldv_core" / "cli" / "test_correlate_chain.py"
)
_chain = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_chain)


def sldv(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
        **kw,
    )


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    """The FE plate model (5 modes) and the plan `sldv plan --format json` makes for it."""
    d = tmp_path_factory.mktemp("plate")
    _chain.plate_unv(d / "plate.unv")
    p = sldv("plan", "--geometry", d / "plate.unv", "--points-from-nodes", "--heads", "3", "--format", "json")
    assert p.returncode == 0, p.stderr
    (d / "plan.json").write_text(p.stdout)
    return d


def _sim_args(d, *more):
    return ["--geometry", str(d / "plate.unv"), "--modes", str(d / "plate.unv"), "--mode", "3", *map(str, more)]


def _plan_rig(d):
    from scipy.spatial.transform import Rotation

    from sldv_core.pose import Pose

    plan = json.loads((d / "plan.json").read_text())
    poses = [Pose(Rotation.from_quat(h["quaternion_xyzw"]), h["position_mm"]) for h in plan["heads"]]
    g = read_geometry(d / "plate.unv")
    return SimulatedRig.from_geometry(g, modes=read_modes(d / "plate.unv"), mode=3, heads=poses), plan


def test_rig_out_without_a_plan_writes_what_drives_the_rig(cli_server, plate, tmp_path):
    server = cli_server(*_sim_args(plate, "--seed", 2, "--head", 1, "--rig-out", tmp_path / "rig"))
    said = [server.proc.stdout.readline() for _ in range(6)]
    server.kill()
    g = read_geometry(plate / "plate.unv")
    rig = SimulatedRig.from_geometry(g, modes=read_modes(plate / "plate.unv"), mode=3, seed=2)
    x, y, z = rig.heads[1].translation
    assert said[0].startswith(f"head 1 (P2) of 3: at ({x:.1f}, {y:.1f}, {z:.1f}) mm, rotation ")
    assert said[1].startswith("vibration: ") and f"FE mode 3 at {rig.frequency_hz:g} Hz\n" in said[1]
    assert (
        said[2].startswith(f"targets: 8 ({rig.targets.names[0]}, ")
        and f"in {tmp_path / 'rig' / 'targets.csv'}" in said[2]
    )
    assert said[3].startswith("LDV noise: 0.2 mm/s") and "registration input noise 0.002 V" in said[3]
    assert said[4] == f"scanner: simulated chen-zhu-2016 head ({tmp_path / 'rig' / 'scanner.toml'})\n"
    # the targets, in the format `register-targets --targets` and `sldv plan --targets` read
    table = read_points_table(tmp_path / "rig" / "targets.csv")
    assert table.ids == rig.targets.names
    np.testing.assert_array_equal(table.xyz, rig.targets.points)
    assert Scanner.load(tmp_path / "rig" / "scanner.toml").to_toml() == rig.scanner.to_toml()
    truth = json.loads((tmp_path / "rig" / "truth.json").read_text())
    assert truth["head_played"] == 1 and truth["frequency_hz"] == rig.frequency_hz and truth["seed"] == 2
    for k, head in enumerate(truth["heads"]):
        np.testing.assert_allclose(head["translation_mm"], rig.heads[k].translation, atol=1e-9)
        np.testing.assert_allclose(head["quaternion_xyzw"], rig.heads[k].rotation.as_quat(), atol=1e-12)
    ids, ods, freq = read_ods(tmp_path / "rig" / "truth_ods.uff")
    assert ids.tolist() == g.node_ids.tolist() and freq == pytest.approx(rig.frequency_hz)
    np.testing.assert_allclose(ods, rig.velocity(g.nodes), rtol=1e-5, atol=1e-6 * np.abs(ods).max())
    assert sorted(p.name for p in (tmp_path / "rig").iterdir()) == sorted(
        ["targets.csv", "scanner.toml", "truth.json", "truth_ods.uff"]
    )


def test_the_plan_s_head_is_played_and_the_operator_aims_at_each_target(cli_server, plate, tmp_path):
    rig, plan = _plan_rig(plate)
    head = 2
    server = cli_server(
        *_sim_args(plate, "--plan", plate / "plan.json", "--head", head, "--rig-out", tmp_path / "rig", "--operator")
    )
    said = server.proc.stdout.readline()
    x, y, z = plan["heads"][head]["position_mm"]
    assert said.startswith(f"head 2 (H3 of {plate / 'plan.json'}) of 3: at ({x:.1f}, {y:.1f}, {z:.1f}) mm")
    p = sldv(
        "register-targets",
        "--targets",
        tmp_path / "rig" / "targets.csv",
        "--out",
        tmp_path / "P3.csv",
        "--port",
        server.port,
        "--interval",
        "0.3",
    )
    assert p.returncode == 0, p.stderr
    ts = read_targets(tmp_path / "P3.csv")
    assert ts.names == rig.targets.names
    true_inputs, _ = rig.scanner.inverse(rig.heads[head].structure_to_head(ts.points))
    err = ts.inputs - true_inputs
    # the operator's aiming noise is the rig's input noise, 0.002 V: every target held, none skipped
    assert np.abs(err).max() < 5 * rig.input_sigma and np.abs(err).max() > 0
    res = estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names)
    assert np.linalg.norm(res.translation - np.array(plan["heads"][head]["position_mm"])) < 10.0
    # a client's command ends the operator: the scan aims where it wants, and the reading is the plan head's
    point = rig.measurement_points[np.argmax(np.abs(rig.velocity(rig.measurement_points)).sum(axis=1))]
    x_in, _ = rig.scanner.inverse(rig.heads[head].structure_to_head(point[None, :]))
    with ScannerController("127.0.0.1", server.port) as ctl:
        m = ctl.aim_and_measure(*x_in[0])
    _, d = rig.beams(head, x_in)
    want = complex(-d[0] @ rig.velocity(point[None, :])[0])
    assert m.ok and abs(m.velocity - want) < 5 * 0.2 * np.sqrt(2) and abs(want) > 5.0


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "case, message",
    [
        ("garbage", r"bad\.json: not a plan of `sldv plan --format json`: not JSON"),
        ("no-heads", r'nohead\.json: not a plan of `sldv plan --format json`: no "heads" list'),
        ("bad-quaternion", r"head 1 \(H2\): quaternion_xyzw is not a unit quaternion"),
        ("head", r"--head 3: .*plan\.json has 3 heads \(0\.\.2\)"),
        ("other-geometry", r"other\.json was made for another geometry \(cylinder\.uff: 96 nodes\) than .*plate\.unv"),
        ("no-geometry", r"--plan, --rig-out and --operator go with --geometry FILE"),
        ("over-input", r"--rig-out .* would write truth\.json over the plan file; give another folder"),
        ("rig-out-file", r"--rig-out .*plate\.unv: is a file; give a folder"),
        ("operator", r"argument --operator: must be an integer >= 1; got 0"),
        ("missing", r"nosuch\.json: no such plan file"),
    ],
)
def test_plan_and_rig_out_errors_are_one_line(plate, tmp_path, case, message):
    plan = json.loads((plate / "plan.json").read_text())
    args = {
        "garbage": ["--plan", _write(tmp_path / "bad.json", "{heads: [1, 2")],
        "no-heads": ["--plan", _write(tmp_path / "nohead.json", json.dumps({"coverage": 1}))],
        "head": ["--plan", plate / "plan.json", "--head", "3"],
        "rig-out-file": ["--plan", plate / "plan.json", "--rig-out", plate / "plate.unv"],
        "operator": ["--operator", "0"],
        "missing": ["--plan", tmp_path / "nosuch.json"],
    }.get(case)
    if case == "bad-quaternion":
        plan["heads"][1]["quaternion_xyzw"] = [0.0, 0.0, 0.0, 2.0]
        args = ["--plan", _write(tmp_path / "q.json", json.dumps(plan))]
    elif case == "other-geometry":
        plan["geometry"] = {"source": "cylinder.uff", "nodes": 96, "bounds_mm": [[-83, -83, 0], [83, 83, 100]]}
        args = ["--plan", _write(tmp_path / "other.json", json.dumps(plan))]
    elif case == "over-input":
        args = ["--plan", _write(tmp_path / "truth.json", json.dumps(plan)), "--rig-out", tmp_path]
    if case == "no-geometry":
        argv = ["--plan", str(plate / "plan.json")]
    else:
        argv = _sim_args(plate, *args)
    p = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli.controller_sim", "--port", "0", *map(str, argv)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert p.returncode == (2 if case == "operator" else 1), p.stderr  # 2: argparse's usage error
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sldv controller-sim: error:"), p.stderr
    assert re.search(message, lines[0]), p.stderr
    assert not (tmp_path / "targets.csv").exists()  # nothing written
