"""Modbus RTU over a serial line: ScannerController against the controller simulator on a socat pty pair.

socat links two pseudo-terminals back to back (a null-modem cable in
software): the simulator serves RTU on one end, the client opens the other.
Real pyserial, real RTU framing and CRCs, no mocks. CI installs socat; without
it these tests fail (not skip) with a message saying so.
"""

from __future__ import annotations

import os
import select
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("serial", reason="Modbus RTU needs pyserial (pip install pyserial)")

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from pymodbus.client import ModbusSerialClient  # noqa: E402
from pymodbus.framer import FramerType  # noqa: E402

from sldv_core.aiming import ScanList  # noqa: E402
from sldv_core.exceptions import ControllerConnectionError, ControllerTimeout, InputError  # noqa: E402
from sldv_core.modbus import ModbusExceptionError, RegisterMap, encode_value  # noqa: E402
from sldv_core.modbus._minirig import MiniRig  # noqa: E402
from sldv_core.modbus.client import ScannerController  # noqa: E402
from sldv_core.modbus.options import ControllerOptions, SimulatorOptions  # noqa: E402
from sldv_core.modbus.runner import JsonLinesSink, MemorySink, run_scan  # noqa: E402
from sldv_core.modbus.server import ControllerSimulator, Faults  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
DEFAULT = RegisterMap.default()
BAUD = 115200  # a pty ignores the speed; the client's polling interval follows it (1 ms at 115200)


@pytest.fixture
def pty_pair(tmp_path):
    """``(client_end, server_end)``: paths of two pseudo-terminals linked by socat, killed at the end."""
    exe = shutil.which("socat")
    if exe is None:
        pytest.skip(
            "socat is not installed: the Modbus RTU tests need it to link two pseudo-terminals "
            "(Debian/Ubuntu: apt-get install socat)"
        )
    a, b = tmp_path / "ctl", tmp_path / "dev"
    log = tmp_path / "socat.log"
    with open(log, "w") as err:
        proc = subprocess.Popen(
            [exe, "-d", "-d", f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    try:
        deadline = time.monotonic() + 5.0
        while not (a.exists() and b.exists() and "starting data transfer loop" in log.read_text()):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"socat did not link the pty pair (exit code {proc.poll()}): {log.read_text()}")
            time.sleep(0.01)
        yield str(a), str(b)
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture
def rtu_sim(pty_pair):
    """``rtu_sim(rig=None, **kwargs) -> (ControllerSimulator, client_end)`` serving RTU on the pty pair."""
    client_end, server_end = pty_pair
    started = []

    def start(rig=None, **kwargs):
        kwargs.setdefault("settle_time_s", 0.0)
        kwargs.setdefault("measure_period_s", 0.0)
        fields = SimulatorOptions.__dataclass_fields__
        options = SimulatorOptions(**{k: kwargs.pop(k) for k in list(kwargs) if k in fields})
        sim = ControllerSimulator(rig if rig is not None else MiniRig(), options=options, **kwargs)
        assert sim.start_serial(server_end, baudrate=BAUD) == server_end
        started.append(sim)
        return sim, client_end

    yield start
    for sim in started:
        sim.stop()


def _rtu(port, **kwargs):
    kwargs.setdefault("timeout_s", 0.5)
    fields = ControllerOptions.__dataclass_fields__
    options = ControllerOptions(baudrate=BAUD, **{k: kwargs.pop(k) for k in list(kwargs) if k in fields})
    return ScannerController(serial_port=port, options=options, **kwargs)


def _truth(rig, head, x, y):
    pts, hit = rig.beam_hit(head, [[x, y]])
    assert hit[0]
    e = rig.line_of_sight(head, [[x, y]])[0]
    return complex(e @ rig.velocity(pts)[0])


def test_snapshot_over_rtu_reads_every_quantity_in_three_requests(rtu_sim):
    sim, port = rtu_sim()
    with _rtu(port) as ctl:
        assert ctl.where == f"{port} (RTU, {BAUD} baud)"
        before = ctl.transport.stats["requests"]
        snap = ctl.snapshot()
        assert ctl.transport.stats["requests"] - before == 3 == snap.requests
    assert set(snap.values) == set(DEFAULT.names)
    assert snap["ldv_range"] == 100.0 and snap["reference_frequency"] == 120.0
    assert snap["laser_on"] is True and snap["scanner_settled"] is True
    assert sim.requests == 3  # they reached the simulator's datastore over the serial line


def test_aim_and_measure_over_rtu_returns_e_dot_v_at_the_new_point(rtu_sim, check_aim_and_measure):
    rig = MiniRig(ldv_sigma_mm_s=0.001)
    sim, port = rtu_sim(rig, settle_time_s=0.03, measure_period_s=0.002)
    with _rtu(port) as ctl:
        check_aim_and_measure(ctl, rig)


@pytest.mark.parametrize("order", ["big", "little"])
def test_both_word_orders_over_rtu(rtu_sim, order):
    rmap = DEFAULT.with_word_order(order)
    sim, port = rtu_sim(register_map=rmap, initial_counter=65534)
    with _rtu(port, register_map=rmap) as ctl:
        seqs = [ctl.aim_and_measure(1.5, -2.25).sequence for _ in range(4)]
    # raw words through pymodbus's own RTU client (the device is exclusive: after ctl closed it)
    raw = ModbusSerialClient(port, framer=FramerType.RTU, baudrate=BAUD, timeout=0.5, retries=0)
    assert raw.connect()
    try:
        words = raw.read_input_registers(8, count=2, device_id=1).registers
        fb = raw.read_input_registers(0, count=2, device_id=1).registers
    finally:
        raw.close()
    assert seqs == sorted(seqs) and seqs[0] > 65534
    hi, lo = (words[0], words[1]) if order == "big" else (words[1], words[0])
    assert hi >= 1 and (hi << 16 | lo) > seqs[-1]
    assert fb == encode_value(rmap["mirror_x_feedback"], 1.5)


def _mbpoll_rtu(device, *args, write=()):
    if shutil.which("mbpoll") is None:
        pytest.skip("mbpoll not installed (Debian: mbpoll); ./dev/test installs it as root")
    p = subprocess.run(
        [
            "mbpoll",
            "-m",
            "rtu",
            "-b",
            str(BAUD),
            "-P",
            "none",
            "-a",
            "1",
            "-1",
            "-o",
            "2",
            *args,
            device,
            *(["--", *write] if write else []),
        ],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    # '[ref]: value' lines, references 1-based
    return {
        int(k.strip("[]")): v.strip()
        for k, v in (ln.split(":", 1) for ln in p.stdout.splitlines() if ln.startswith("["))
    }


@pytest.mark.parametrize("order", ["big", "little"])
def test_mbpoll_commands_and_reads_the_simulator_over_rtu(rtu_sim, order):
    # libmodbus's RTU master (Debian's mbpoll), an implementation nobody here wrote
    rmap = DEFAULT.with_word_order(order)
    sim, port = rtu_sim(register_map=rmap)
    big = ["-B"] if order == "big" else []  # mbpoll's float default is little word order
    _mbpoll_rtu(port, "-t", "4:float", *big, "-r", "1", write=["2.5", "-1.5"])
    flt = _mbpoll_rtu(port, "-t", "3:float", *big, "-r", "1", "-c", "4")
    assert [float(flt[k]) for k in (1, 3, 5, 7)] == [2.5, -1.5, 100.0, 120.0]
    bits = _mbpoll_rtu(port, "-t", "1", "-r", "1", "-c", "4")
    assert [bits[k] for k in (1, 2, 3, 4)] == ["1", "1", "1", "0"]
    with _rtu(port, register_map=rmap) as ctl:
        snap = ctl.read(["mirror_x_command", "mirror_y_command"])
    assert (snap["mirror_x_command"], snap["mirror_y_command"]) == (2.5, -1.5)


def test_scan_of_ten_points_over_rtu_no_duplicates_and_resumes(rtu_sim):
    rig = MiniRig(ldv_sigma_mm_s=0.001)
    sim, port = rtu_sim(rig, seed=5)
    xs = [(-6.0 + 1.5 * k, 4.0 - 0.8 * k) for k in range(10)]
    ids = [f"p{k}" for k in range(10)]
    sl = ScanList(ids, xs)
    sink = MemorySink()
    with _rtu(port) as ctl:
        rep = run_scan(ctl, sl, sink, "H0")
        again = run_scan(ctl, sl, sink, "H0")
    assert rep.complete and rep.measured == ids and not rep.failed
    assert again.measured == [] and again.already == ids
    assert [r["point_id"] for r in sink.rows] == ids  # each point once, in scan order
    for r, (x, y) in zip(sink.rows, xs):
        assert r["inputs"] == pytest.approx([x, y], abs=1e-6)
        assert abs(r["value"] - _truth(rig, 0, x, y)) < 0.01
        assert r["frequency_hz"] == 120.0
    assert len({r["meta"]["sequence"] for r in sink.rows}) == 10


def test_exception_response_over_rtu_gives_code_and_address(rtu_sim):
    sim, port = rtu_sim(faults=Faults(exception_code=4, exception_table="input"))
    with _rtu(port, retries=1, backoff_s=0.01) as ctl:
        with pytest.raises(
            ModbusExceptionError,
            match=r"read input registers 0..14: Modbus exception code 4 "
            r"\(server device failure\) at address 0",
        ) as info:
            ctl.snapshot()
    assert (info.value.code, info.value.table, info.value.address) == (4, "input", 0)
    assert str(port) in str(info.value)


def test_reply_later_than_the_timeout_over_rtu_is_a_controller_timeout(rtu_sim):
    sim, port = rtu_sim(faults=Faults(delay_s=0.6))
    with _rtu(port, timeout_s=0.15, retries=1, backoff_s=0.01) as ctl:
        with pytest.raises(
            ControllerTimeout,
            match=rf"no reply from the controller at {port} \(RTU, {BAUD} baud\) "
            r"to read holding registers 0..3 within 0.15 s "
            r"\(after 2 attempts\)",
        ):
            ctl.snapshot()
        # the controller recovers: late replies to the timed-out requests are not taken for new ones
        sim.faults.delay_s = 0.0
        time.sleep(0.7)
        snap = ctl.snapshot()
    assert snap["ldv_range"] == 100.0 and snap["reference_frequency"] == 120.0


def test_missing_serial_device_is_a_connection_error_naming_it(tmp_path):
    port = str(tmp_path / "ttyUSB9")
    ctl = _rtu(port, timeout_s=0.2, retries=1, backoff_s=0.01)
    with pytest.raises(
        ControllerConnectionError,
        match=rf"cannot connect to the controller at {port} \(RTU, {BAUD} baud\) "
        r"\(timeout 0.2 s\): no such device",
    ):
        ctl.connect()
    with pytest.raises(ControllerConnectionError, match=rf"{port} .*could not read .* \(after 2 attempts\)"):
        ctl.snapshot()


def test_serial_device_is_opened_exclusively(rtu_sim):
    sim, port = rtu_sim()
    with _rtu(port) as first:
        second = _rtu(port, timeout_s=0.2, retries=0)
        with pytest.raises(
            ControllerConnectionError,
            match=rf"cannot connect to the controller at {port} .*"
            r"cannot open it \(in use by another program",
        ):
            second.connect()
        assert first.snapshot()["ldv_range"] == 100.0


def test_bad_baudrate_and_serial_sim_without_device(tmp_path):
    with pytest.raises(InputError, match=r"ControllerOptions.baudrate must be an integer >= 1 \(bits/s\); got 0"):
        ControllerOptions(baudrate=0)
    sim = ControllerSimulator(MiniRig())
    with pytest.raises(InputError, match="baudrate must be a positive integer"):
        sim.start_serial(str(tmp_path / "ttyS9"), baudrate=-1)
    sim = ControllerSimulator(MiniRig(), faults=Faults(drop_after=3))
    with pytest.raises(InputError, match="drop_after fault needs a TCP connection"):
        sim.start_serial(str(tmp_path / "ttyS9"))


def test_cli_controller_sim_serves_rtu(pty_pair):
    client_end, server_end = pty_pair
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "sldv_core.cli.controller_sim", "--rig", "mini", "--settle", "0.005"]
    bad = subprocess.run(
        [*cmd, "--serial", server_end, "--port", "5020"], capture_output=True, text=True, env=env, timeout=20
    )
    assert bad.returncode == 1 and "--serial replaces TCP" in bad.stderr
    bad = subprocess.run([*cmd, "--baudrate", "9600"], capture_output=True, text=True, env=env, timeout=20)
    assert bad.returncode == 1 and "--baudrate applies to --serial DEVICE only" in bad.stderr
    proc = subprocess.Popen(
        [*cmd, "--serial", server_end, "--baudrate", str(BAUD)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        assert line == f"listening on {server_end} (RTU, {BAUD} baud)\n", proc.stderr.read() if not line else line
        with _rtu(client_end) as ctl:
            m = ctl.aim_and_measure(2.0, 1.0)
        assert m.ok and m.frequency_hz == 120.0 and m.feedback == pytest.approx((2.0, 1.0), abs=1e-6)
    finally:
        proc.kill()
        proc.wait(5)
        proc.stdout.close()
        proc.stderr.close()


def test_cli_scan_over_rtu(rtu_sim, tmp_path):
    rig = MiniRig(ldv_sigma_mm_s=0.001)
    sim, port = rtu_sim(rig, seed=9)
    xs = [(-4.0 + 1.0 * k, 2.0 - 0.5 * k) for k in range(6)]
    ScanList([f"q{k}" for k in range(6)], xs).save(tmp_path / "rtu.scan.csv")
    out = tmp_path / "rtu.jsonl"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.scan",
            str(tmp_path / "rtu.scan.csv"),
            "--out",
            str(out),
            "--placement",
            "R1",
            "--serial",
            port,
            "--baudrate",
            str(BAUD),
            "--timeout",
            "0.5",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "placement R1: 6 measured, 0 already in the file, 0 failed" in proc.stdout
    rows = JsonLinesSink(out).rows()
    assert [r["point_id"] for r in rows] == [f"q{k}" for k in range(6)]
    for r, (x, y) in zip(rows, xs):
        assert abs(r["value"] - _truth(rig, 0, x, y)) < 0.01


def _crc16(frame: bytes) -> bytes:
    """Modbus RTU CRC-16 (polynomial 0xA001, initial 0xFFFF), low byte first."""
    crc = 0xFFFF
    for b in frame:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return struct.pack("<H", crc)


def _raw_rtu(device, frame: bytes, *, wait_s: float = 0.6) -> bytes:
    """Write one RTU frame (CRC appended) on the client end; everything that comes back within ``wait_s``."""
    fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        os.write(fd, frame + _crc16(frame))
        out, deadline = b"", time.monotonic() + wait_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            if ready:
                out += os.read(fd, 256)
        return out
    finally:
        os.close(fd)


def test_raw_rtu_unit_ids_not_served_get_no_reply_and_bad_quantities_exception_3(rtu_sim):
    sim, client_end = rtu_sim()
    assert _crc16(bytes.fromhex("01 03 00 00 00 0a")) == bytes.fromhex("c5 cd")  # the specification's example
    ok = _raw_rtu(client_end, struct.pack(">BBHH", 1, 3, 0, 4))
    assert ok[:3] == bytes([1, 3, 8]) and ok[-2:] == _crc16(ok[:-2])
    for unit in (0, 2, 7, 247):  # a slave that is not addressed stays silent
        assert _raw_rtu(client_end, struct.pack(">BBHH", unit, 3, 0, 4)) == b""
    assert sim.not_served == 4
    bad = _raw_rtu(client_end, struct.pack(">BBHH", 1, 3, 0, 0))
    assert bad == bytes([1, 0x83, 3]) + _crc16(bytes([1, 0x83, 3]))
    unmapped = _raw_rtu(client_end, struct.pack(">BBHH", 1, 2, 4, 1))
    assert unmapped == bytes([1, 0x82, 2]) + _crc16(bytes([1, 0x82, 2]))


def test_raw_rtu_unknown_function_gets_exception_1(rtu_sim):
    sim, client_end = rtu_sim()
    rep = _raw_rtu(client_end, bytes([1, 0x41, 0, 0]))
    assert rep == bytes([1, 0xC1, 1]) + _crc16(bytes([1, 0xC1, 1]))
    # and the line is still in step afterwards
    ok = _raw_rtu(client_end, struct.pack(">BBHH", 1, 3, 0, 4))
    assert ok[:3] == bytes([1, 3, 8])
