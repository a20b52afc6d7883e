"""`sldv controller-sim` and `sldv register-targets` as subprocesses, over real TCP on 127.0.0.1."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.exceptions import ControllerTimeout
from sldv_core.modbus import MeasurementError
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions
from sldv_core.pose import estimate_pose, read_targets
from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[3]

ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def test_controller_sim_picks_a_free_port_and_serves(cli_server):
    server = cli_server("--rig", "mini", "--settle", "0.005")
    assert server.port > 0
    with ScannerController("127.0.0.1", server.port) as ctl:
        m = ctl.aim_and_measure(2.0, 1.0)
    assert m.ok and m.frequency_hz == 120.0


def test_controller_sim_fault_flags(cli_server):
    frozen = cli_server("--rig", "mini", "--freeze-counter")
    with ScannerController("127.0.0.1", frozen.port, options=ControllerOptions(measure_timeout_s=0.3)) as ctl:
        with pytest.raises(ControllerTimeout, match="sequence counter stuck at 0"):
            ctl.aim_and_measure(1.0, 1.0)
    nan = cli_server("--rig", "mini", "--force", "velocity_amplitude=nan", "--force", "signal_ok=0")
    with ScannerController("127.0.0.1", nan.port, options=ControllerOptions(bad_retries=0)) as ctl:
        with pytest.raises(MeasurementError, match=r"velocity_amplitude is NaN; signal not OK"):
            ctl.aim_and_measure(1.0, 1.0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--force", "bogus=1"], "no quantity named 'bogus'"),
        (["--force", "signal_level"], "--force expects NAME=VALUE"),
        (["--head", "3", "--rig", "mini"], r"head must be 0..0"),
        (["--map", "/nonexistent.toml"], "cannot read register map"),
    ],
)
def test_controller_sim_rejects_bad_options(args, message):
    p = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli.controller_sim", "--port", "0", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=30,
    )
    assert p.returncode == 1 and "sldv controller-sim: error:" in p.stderr
    assert re.search(message, p.stderr), p.stderr


def test_register_targets_fills_the_target_list_from_the_feedback(start_sim, tmp_path):
    rig = SimulatedRig.default(seed=5, n_points=4)
    head = 2
    sim = start_sim(rig, head=head, settle_time_s=0.002)
    visible = rig.register(head)  # which targets this head sees
    true_inputs, _ = rig.scanner.inverse(rig.heads[head].structure_to_head(visible.points))
    args = []
    for name, (x, y, z) in zip(visible.names, visible.points):
        args += ["--target", name, *(repr(float(c)) for c in (x, y, z))]
    out = tmp_path / "targets.csv"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.register_targets",
            *args,
            "--out",
            str(out),
            "--port",
            str(sim.port),
            "--samples",
            "3",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    joystick = ScannerController("127.0.0.1", sim.port).connect()
    try:
        for k, name in enumerate(visible.names):
            prompt = proc.stderr.readline()
            assert f"aim at {name} " in prompt and "press Enter" in prompt
            # the operator steers the beam onto the target (here: with a little aiming error)
            joystick.aim(*(true_inputs[k] + [0.0003, -0.0002]))
            proc.stdin.write("\n")
            proc.stdin.flush()
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        joystick.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    ts = read_targets(out)
    assert ts.names == visible.names
    np.testing.assert_allclose(ts.inputs, true_inputs + [0.0003, -0.0002], atol=1e-6)
    res = estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names)
    assert np.linalg.norm(res.translation - rig.heads[head].translation) < 5.0


def test_register_targets_reports_end_of_input(start_sim, tmp_path):
    sim = start_sim()
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.register_targets",
            "--target",
            "T1",
            "0",
            "0",
            "0",
            "--out",
            str(tmp_path / "t.csv"),
            "--port",
            str(sim.port),
        ],
        input="",
        capture_output=True,
        text=True,
        env=ENV,
        timeout=30,
    )
    assert p.returncode == 1 and "input ended before target 'T1' was recorded" in p.stderr
    assert not (tmp_path / "t.csv").exists()


def test_subcommands_plug_into_the_sldv_entry_point(start_sim, tmp_path, capsys):
    import sldv_core.cli as cli
    from sldv_core.aiming import ScanList
    from sldv_core.modbus.runner import JsonLinesSink

    sim = start_sim()
    ScanList(["a", "b", "c"], [[0, 0], [1, 2], [-2, 1]]).save(tmp_path / "s.csv")
    rc = cli.main(
        [
            "scan",
            str(tmp_path / "s.csv"),
            "--out",
            str(tmp_path / "o.jsonl"),
            "--placement",
            "H0",
            "--port",
            str(sim.port),
            "--quiet",
        ]
    )
    assert rc == 0 and "3 measured" in capsys.readouterr().out
    assert [r["point_id"] for r in JsonLinesSink(tmp_path / "o.jsonl").rows()] == ["a", "b", "c"]
    rc = cli.main(
        [
            "scan",
            str(tmp_path / "missing.csv"),
            "--out",
            str(tmp_path / "o.jsonl"),
            "--placement",
            "H0",
            "--port",
            str(sim.port),
        ]
    )
    assert rc == 1 and "no such scan list file" in capsys.readouterr().err
