"""Fixtures of the Modbus tests: real TCP on 127.0.0.1, ephemeral ports, a timeout guard on every test."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sldv_core.modbus.options import SimulatorOptions  # needs no pymodbus

try:
    from sldv_core.modbus._minirig import MiniRig
    from sldv_core.modbus.server import ControllerSimulator
except ImportError:
    # No pymodbus (Debian's python3, ParaView's): each test module here that needs it skips with
    # the reason (pytest.importorskip at its top), and test_modbus_codec.py still runs.
    MiniRig = ControllerSimulator = None

ROOT = Path(__file__).resolve().parents[3]
C_DIR = Path(__file__).parent / "c"
TEST_TIMEOUT_S = 30


@pytest.fixture(autouse=True)
def _timeout_guard():
    """Fail (instead of hanging) a test that runs longer than TEST_TIMEOUT_S."""

    def expired(signum, frame):
        raise TimeoutError(f"test exceeded its {TEST_TIMEOUT_S} s guard")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(TEST_TIMEOUT_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


SIM_OPTIONS = frozenset(SimulatorOptions.__dataclass_fields__)


def make_sim(rig=None, **kwargs) -> ControllerSimulator:
    """A ControllerSimulator (MiniRig by default, no settle time, a measurement per read); SimulatorOptions
    fields may be given as keywords with the simulator's own arguments."""
    kwargs.setdefault("settle_time_s", 0.0)
    kwargs.setdefault("measure_period_s", 0.0)
    options = SimulatorOptions(**{k: kwargs.pop(k) for k in list(kwargs) if k in SIM_OPTIONS})
    return ControllerSimulator(rig if rig is not None else MiniRig(), options=options, **kwargs)


@pytest.fixture
def start_sim():
    """``start_sim(rig=None, **kwargs) -> ControllerSimulator`` running on an ephemeral loopback port."""
    started = []

    def start(rig=None, **kwargs):
        sim = make_sim(rig, **kwargs)
        sim.start("127.0.0.1", 0)
        started.append(sim)
        return sim

    yield start
    for sim in started:
        sim.stop()


@pytest.fixture
def sim(start_sim):
    return start_sim()


class CliServer:
    """``sldv controller-sim`` in a subprocess (so it can be killed like a crashed controller)."""

    def __init__(self, *args, port=0):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sldv_core.cli.controller_sim", "--port", str(port), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )
        line = self.proc.stdout.readline()
        if not line.startswith("listening on "):
            self.proc.kill()
            raise RuntimeError(f"controller-sim did not start: {line!r} {self.proc.stderr.read()}")
        self.port = int(line.rsplit(":", 1)[1])

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(5)
        self.proc.stdout.close()
        self.proc.stderr.close()


@pytest.fixture
def cli_server():
    servers = []

    def start(*args, port=0, retries=20):
        for _ in range(retries):  # the old listener's port may take a moment to be free again
            try:
                s = CliServer(*args, port=port)
                break
            except RuntimeError:
                if port == 0:
                    raise
                time.sleep(0.1)
        else:
            raise RuntimeError(f"could not restart controller-sim on port {port}")
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.kill()


@pytest.fixture(scope="session")
def libmodbus_server_exe(tmp_path_factory):
    """The C server of tests/sldv_core/modbus/c, compiled against Debian's libmodbus in a tmp dir."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed (Debian: gcc libc6-dev); ./dev/test installs it as root")
    if not Path("/usr/include/modbus/modbus.h").exists():
        pytest.skip("libmodbus headers not installed (Debian: libmodbus-dev); ./dev/test installs it as root")
    out = tmp_path_factory.mktemp("libmodbus") / "sldv_libmodbus_server"
    subprocess.run(
        [
            "gcc",
            "-O1",
            "-Wall",
            "-o",
            str(out),
            str(C_DIR / "sldv_libmodbus_server.c"),
            "-I/usr/include/modbus",
            "-lmodbus",
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return out


@pytest.fixture
def libmodbus_server(libmodbus_server_exe):
    procs = []

    def start(word_order):
        p = subprocess.Popen([str(libmodbus_server_exe), word_order], stdout=subprocess.PIPE, text=True)
        line = p.stdout.readline()
        procs.append(p)
        assert line.startswith("port "), line
        return int(line.split()[1])

    yield start
    for p in procs:
        p.kill()
        p.wait(5)
        p.stdout.close()


@pytest.fixture
def check_aim_and_measure():
    """``check(ctl, rig)``: aim at three points and measure; each reading is e . v at the new beam point."""

    def check(ctl, rig, head=0):
        for x, y in [(0.0, 0.0), (4.0, -3.0), (-5.0, 5.0)]:
            snap = ctl.aim(x, y)
            assert snap["scanner_settled"] and abs(snap["mirror_x_feedback"] - x) <= 0.01
            m = ctl.measure()
            assert m.ok and m.sequence != snap["sequence_counter"]
            pts, hit = rig.beam_hit(head, [[x, y]])
            assert hit[0]
            truth = complex(rig.line_of_sight(head, [[x, y]])[0] @ rig.velocity(pts)[0])
            # noise 0.001 mm/s per part; float32 and the beam position keep it under 0.01
            assert abs(m.velocity - truth) < 0.01
            assert m.feedback == pytest.approx((x, y), abs=1e-6)
            assert m.frequency_hz == 120.0

    return check
