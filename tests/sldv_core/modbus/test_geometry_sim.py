"""`sldv controller-sim --geometry FILE (--modes FE.unv --mode K | --ods FILE)` over real TCP on 127.0.0.1."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

pyuff = pytest.importorskip("pyuff")

from uffwriter import ods_55, write_uff  # noqa: E402

from sldv_core import SimulatedRig, read_geometry, read_modes  # noqa: E402
from sldv_core.modbus.client import ScannerController  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

_spec = importlib.util.spec_from_file_location(
    "_chain", ROOT / "tests" / "sldv_core" / "cli" / "test_correlate_chain.py"
)
_chain = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_chain)


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    d = tmp_path_factory.mktemp("plate")
    _chain.plate_unv(d / "plate.unv")
    return d / "plate.unv"


def _measure_points(ctl, rig, head, points):
    """Aim the true head at each point and read the LDV; returns (readings, truths)."""
    inputs, _ = rig.scanner.inverse(rig.heads[head].structure_to_head(points))
    got, want = [], []
    for x in inputs:
        m = ctl.aim_and_measure(*x)
        assert m.ok
        got.append(m.velocity)
        _, d = rig.beams(head, x[None, :])
        want.append(complex(-d[0] @ rig.velocity(points[len(want)][None, :])[0]))
    return np.array(got), np.array(want), m


def test_controller_sim_vibrates_in_the_fe_mode(cli_server, plate):
    server = cli_server(
        "--geometry",
        str(plate),
        "--modes",
        str(plate),
        "--mode",
        "3",
        "--head",
        "1",
        "--settle",
        "0.002",
        "--seed",
        "3",
    )
    rig = SimulatedRig.from_geometry(read_geometry(plate), modes=read_modes(plate), mode=3, seed=3)
    pts = rig.measurement_points[[5, 20, 31, 40, 57]]
    with ScannerController("127.0.0.1", server.port) as ctl:
        got, want, last = _measure_points(ctl, rig, 1, pts)
    assert last.frequency_hz == pytest.approx(rig.frequency_hz, rel=1e-6)
    assert np.abs(want).max() > 20.0  # the points move (mode 3 of a 100 mm/s peak)
    assert np.abs(got - want).max() < 1.5  # LDV noise 0.2 mm/s per part, float32 registers


def test_controller_sim_vibrates_in_a_nodal_ods_file(cli_server, plate, tmp_path):
    g = read_geometry(plate)
    ods = np.zeros((g.n_nodes, 3), complex)
    ods[:, 2] = 50.0 * np.exp(1j * g.nodes[:, 0] / 100.0)  # a travelling wave along x, mm/s
    ods[:, 0] = 10.0j
    ods_file = tmp_path / "ods.uff"
    write_uff(ods_file, [ods_55(88.5, g.node_ids, ods)])
    server = cli_server("--geometry", str(plate), "--ods", str(ods_file), "--settle", "0.002")
    rig = SimulatedRig.from_geometry(g, ods=ods, frequency_hz=88.5, seed=0)
    with ScannerController("127.0.0.1", server.port) as ctl:
        got, want, last = _measure_points(ctl, rig, 0, rig.measurement_points[[3, 33, 50]])
    assert last.frequency_hz == pytest.approx(88.5)
    assert np.abs(got - want).max() < 1.5


@pytest.mark.parametrize(
    "args, message",
    [
        (["--geometry", "{plate}"], "--geometry needs either --modes FE.unv --mode K or --ods FILE"),
        (["--geometry", "{plate}", "--modes", "{plate}"], "--modes needs --mode K"),
        (
            ["--geometry", "{plate}", "--modes", "{plate}", "--mode", "9"],
            r"no mode 9 in .*plate\.unv; its modes are \[1, 2, 3, 4, 5\]",
        ),
        (["--geometry", "{plate}", "--rig", "mini", "--ods", "{plate}"], "--geometry replaces --rig"),
        (["--modes", "{plate}", "--mode", "1"], "go with --geometry FILE"),
        (["--geometry", "/no/such.unv", "--ods", "{plate}"], r"/no/such\.unv: no such file"),
        (
            ["--geometry", str(ROOT / "tests" / "data" / "uff" / "testlab_wireframe_15_82.uff"), "--ods", "{plate}"],
            "is a wireframe: the simulated rig needs surfaces",
        ),
    ],
)
def test_controller_sim_geometry_errors(plate, args, message):
    args = [a.replace("{plate}", str(plate)) for a in args]
    p = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli.controller_sim", "--port", "0", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sldv controller-sim: error:"), p.stderr
    assert re.search(message, lines[0]), p.stderr
