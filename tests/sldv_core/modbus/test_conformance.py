"""The controller simulator as a conforming Modbus server, tried with raw bytes over a socket.

Every request is an MBAP header built by hand plus a PDU, so no client library
can hide or reinterpret the reply; replies are compared byte for byte with the
Modbus Application Protocol Specification v1.1b3 (exception response = function
code | 0x80 and one exception-code byte; section 7) and the Messaging on TCP/IP
guide (MBAP header echoed: transaction id, protocol 0, length, unit id).
"""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.exceptions import ControllerError, InputError
from sldv_core.modbus._minirig import MiniRig
from sldv_core.modbus.options import SimulatorOptions
from sldv_core.modbus.server import ControllerSimulator, Faults

ROOT = Path(__file__).resolve().parents[3]

TID = 0x1234


def raw(port: int, pdu: bytes, *, unit: int = 1, tid: int = TID, timeout: float = 1.5) -> bytes | None:
    """Send one MBAP frame and return the whole reply, or None if nothing came within ``timeout``."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        s.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, unit) + pdu)
        try:
            head = _recv(s, 7)
        except TimeoutError:
            return None
        _, _, length, _ = struct.unpack(">HHHB", head)
        return head + _recv(s, length - 1)


def _recv(s, n):
    out = b""
    while len(out) < n:
        chunk = s.recv(n - len(out))
        if not chunk:
            raise ConnectionError("server closed the connection")
        out += chunk
    return out


def exception_reply(fc: int, code: int, unit: int = 1) -> bytes:
    return struct.pack(">HHHBBB", TID, 0, 3, unit, fc | 0x80, code)


def read(fc, address, count):
    return struct.pack(">BHH", fc, address, count)


def write_floats(address, *values):
    data = b"".join(struct.pack(">f", v) for v in values)
    return struct.pack(">BHHB", 16, address, len(data) // 2, len(data)) + data


@pytest.fixture
def port(start_sim):
    return start_sim().port


# -- exception replies: quantity (3), function (1), address (2) -------------------------------------
@pytest.mark.parametrize(
    "pdu, fc, code",
    [
        (read(3, 0, 0), 3, 3),  # quantity 0
        (read(3, 0, 126), 3, 3),  # > 125 registers
        (read(4, 0, 0), 4, 3),
        (read(4, 0, 126), 4, 3),
        (read(1, 0, 0), 1, 3),  # bits: 1..2000
        (read(1, 0, 2001), 1, 3),
        (read(2, 0, 0), 2, 3),
        (read(2, 0, 2001), 2, 3),
        (struct.pack(">BHHB", 16, 0, 0, 0), 16, 3),  # write multiple: 1..123
        (struct.pack(">BHHB", 16, 0, 124, 248) + bytes(248), 16, 3),
        (struct.pack(">BHHB", 16, 0, 2, 2) + bytes(2), 16, 3),  # byte count is not 2 x quantity
        (struct.pack(">BHH", 5, 0, 0x1234), 5, 3),  # write single coil: 0x0000 or 0xFF00 only
        (struct.pack(">BHHB", 15, 0, 0, 0), 15, 3),
        (struct.pack(">BHHB", 15, 0, 1969, 247) + bytes(247), 15, 3),
        (bytes([0x41, 0, 0]), 0x41, 1),  # unknown function codes
        (bytes([0x08, 0, 0, 0, 0]), 0x08, 1),  # diagnostics: not served by this controller
        (bytes([0x2B, 0x0E, 1, 0]), 0x2B, 1),
        (bytes([0x64]), 0x64, 1),
        (read(4, 0, 16), 4, 2),  # input 15 is not mapped
        (read(4, 15, 1), 4, 2),
        (read(3, 4, 1), 3, 2),  # holding 4 is not mapped
        (read(3, 0xFFFF, 2), 3, 2),  # runs past the end of the address space
        (read(2, 0, 5), 2, 2),  # discrete inputs 0..3 only, bit by bit
        (read(2, 4, 1), 2, 2),
        (read(2, 15, 1), 2, 2),
        (read(2, 16, 1), 2, 2),
        (read(1, 0, 1), 1, 2),  # the default map has no coils
        (struct.pack(">BHH", 5, 0, 0xFF00), 5, 2),
        (struct.pack(">BHH", 6, 4, 1), 6, 2),
    ],
)
def test_bad_requests_get_the_specified_exception_reply(port, pdu, fc, code):
    assert raw(port, pdu) == exception_reply(fc, code)


def test_the_whole_mapped_tables_are_served(port):
    rep = raw(port, read(4, 0, 15))
    assert rep[:9] == struct.pack(">HHHBBB", TID, 0, 33, 1, 4, 30)
    rep = raw(port, read(2, 0, 4))
    assert rep == struct.pack(">HHHBBBB", TID, 0, 4, 1, 2, 1, 0b0111)  # settled, laser on, signal ok
    rep = raw(port, read(3, 0, 4))
    assert rep == struct.pack(">HHHBBB", TID, 0, 11, 1, 3, 8) + bytes(8)


# -- mirror commands: NaN, infinite or outside the limits are refused, state unchanged ----------------
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf"), 10.5, -11.0, 1e30])
def test_invalid_mirror_commands_are_refused_and_change_nothing(start_sim, bad):
    sim = start_sim()
    ok = raw(sim.port, write_floats(0, 2.5, -1.5))
    assert ok == struct.pack(">HHHBBHH", TID, 0, 6, 1, 16, 0, 4)
    before_regs = raw(sim.port, read(3, 0, 4))
    before_inputs = raw(sim.port, read(4, 0, 4))  # feedback
    for pdu in (write_floats(0, bad, 0.0), write_floats(2, bad), write_floats(0, 1.0, bad)):
        assert raw(sim.port, pdu) == exception_reply(16, 3)
    assert raw(sim.port, read(3, 0, 4)) == before_regs
    assert raw(sim.port, read(4, 0, 4)) == before_inputs
    assert struct.unpack(">ff", raw(sim.port, read(4, 0, 4))[9:]) == (2.5, -1.5)
    assert sim.refused_commands == 3
    # and the input table still answers normally (it used to answer exception 4 after a NaN command)
    assert raw(sim.port, read(4, 0, 15))[7] == 4


def test_a_half_written_float_that_makes_nan_is_refused(start_sim):
    sim = start_sim()
    nan_hi = struct.unpack(">HH", struct.pack(">f", float("nan")))[0]
    assert raw(sim.port, struct.pack(">BHH", 6, 0, nan_hi)) == exception_reply(6, 3)
    assert raw(sim.port, read(3, 0, 2)) == struct.pack(">HHHBBB", TID, 0, 7, 1, 3, 4) + bytes(4)


def test_command_limits_come_from_the_map_too(start_sim):
    from sldv_core.modbus.regmap import RegisterMap

    text = (
        RegisterMap.default()
        .to_toml()
        .replace('name = "mirror_x_command"', 'name = "mirror_x_command"\nmin = -2.0\nmax = 2.0')
    )
    sim = start_sim(register_map=RegisterMap.from_toml(text))
    assert raw(sim.port, write_floats(0, 2.5, 0.0)) == exception_reply(16, 3)
    assert raw(sim.port, write_floats(0, 1.5, 0.0))[7] == 16


# -- unit ids ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("unit", [0, 2, 7, 247, 255])
def test_unit_ids_not_served_get_gateway_target_exception(start_sim, unit):
    sim = start_sim()
    assert raw(sim.port, read(3, 0, 4), unit=unit) == exception_reply(3, 0x0B, unit=unit)
    assert sim.not_served == 1


def test_the_transaction_id_is_echoed(port):
    rep = raw(port, read(3, 0, 2), tid=0xBEEF)
    assert rep[:2] == b"\xbe\xef"
    rep = raw(port, read(3, 0, 0), tid=0xBEEF)
    assert rep[:2] == b"\xbe\xef" and rep[7:] == b"\x83\x03"


# -- fault options range-checked ------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            dict(exception_code=99),
            "exception_code must be a Modbus exception code (1, 2, 3, 4, 5, 6, 7, 8, 10, 11); got 99",
        ),
        (dict(exception_code=0), "exception_code must be a Modbus exception code"),
        (dict(delay_s=-1.0), "delay_s must be a finite number of seconds >= 0; got -1.0"),
        (dict(delay_s=float("nan")), "delay_s must be a finite number of seconds >= 0; got nan"),
        (dict(delay_every=0), "delay_every must be an integer >= 1; got 0"),
        (dict(exception_every=-3), "exception_every must be an integer >= 1; got -3"),
        (dict(drop_after=-1), "drop_after must be an integer >= 0; got -1"),
        (dict(exception_table="holdings"), "exception_table must be coil, discrete, holding or input"),
    ],
)
def test_fault_options_are_range_checked(kwargs, message):
    with pytest.raises(InputError) as exc:
        Faults(**kwargs)
    assert str(exc.value).startswith(message)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(settle_time_s=float("nan")), "SimulatorOptions.settle_time_s must be finite and within 0..inf; got nan"),
        (dict(measure_period_s=-0.1), "SimulatorOptions.measure_period_s must be finite and within 0..inf; got -0.1"),
        (
            dict(measure_period_s=float("inf")),
            "SimulatorOptions.measure_period_s must be finite and within 0..inf; got inf",
        ),
        (dict(ldv_range=-1), "SimulatorOptions.ldv_range must be finite and within 0..inf; got -1"),
        (dict(signal_level=150), "SimulatorOptions.signal_level must be finite and within 0..100; got 150"),
        (
            dict(initial_counter=-1),
            "SimulatorOptions.initial_counter must be an integer 0..4294967295 (uint32); got -1",
        ),
        (dict(initial_counter=2**32), "SimulatorOptions.initial_counter must be an integer 0..4294967295"),
        (dict(seed=-1), "SimulatorOptions.seed must be an integer >= 0; got -1"),
    ],
)
def test_simulator_options_are_range_checked(kwargs, message):
    with pytest.raises(InputError) as exc:
        SimulatorOptions(**kwargs)
    assert str(exc.value).startswith(message)


def test_simulator_arguments_are_range_checked():
    with pytest.raises(InputError, match=r"^device_id must be 0..255; got 300$"):
        ControllerSimulator(MiniRig(), device_id=300)
    with pytest.raises(InputError, match=r"^options must be a SimulatorOptions; got dict$"):
        ControllerSimulator(MiniRig(), options={"seed": 1})


def test_port_already_in_use_is_reported_as_such(start_sim):
    busy = start_sim().port
    sim = ControllerSimulator(MiniRig())
    with pytest.raises(ControllerError) as exc:
        sim.start("127.0.0.1", busy)
    assert str(exc.value) == (
        f"controller simulator cannot listen on 127.0.0.1:{busy}: port {busy} is already in "
        "use (another server listens there; pick another --port, or 0)"
    )


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "controller-sim", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=20,
    )


@pytest.mark.parametrize(
    "args, code, message",
    [
        (
            ["--exception", "9"],
            1,
            "--exception must be a Modbus exception code (1, 2, 3, 4, 5, 6, 7, 8, 10, 11); got 9",
        ),
        (["--exception", "99"], 2, "argument --exception: must be an integer in 1..11; got 99"),
        (["--delay", "-1"], 2, "argument --delay: must be a number >= 0 s; got -1"),
        (["--delay", "nan"], 2, "argument --delay: must be a number >= 0 s; got nan"),
        (["--settle", "nan"], 2, "argument --settle: must be a number >= 0 s; got nan"),
        (["--measure-period", "inf"], 2, "argument --measure-period: must be a number >= 0 s; got inf"),
        (["--measure-period", "-1"], 2, "argument --measure-period: must be a number >= 0 s; got -1"),
        (["--delay-every", "0"], 2, "argument --delay-every: must be an integer >= 1; got 0"),
        (["--exception-every", "-2"], 2, "argument --exception-every: must be an integer >= 1; got -2"),
        (["--drop-after", "-1"], 2, "argument --drop-after: must be an integer >= 0; got -1"),
        (["--seed", "-5"], 2, "argument --seed: must be an integer >= 0; got -5"),
        (["--head", "-1"], 2, "argument --head: must be an integer >= 0; got -1"),
        (["--initial-counter", "-1"], 2, "argument --initial-counter: must be an integer in 0..4294967295; got -1"),
        (["--ldv-range", "-3"], 2, "argument --ldv-range: must be a number > 0 mm/s/V; got -3"),
    ],
)
def test_cli_options_are_range_checked(args, code, message):
    # a value out of an option's range is argparse's usage error (2); a code in 1..11 that Modbus
    # does not define is the command's own check (1)
    r = _cli("--port", "0", *args)
    assert r.returncode == code
    usage = " (see sldv controller-sim --help)" if code == 2 else ""
    assert r.stderr == f"sldv controller-sim: error: {message}{usage}\n"
    assert r.stdout == ""


def test_cli_port_in_use_is_one_line(start_sim):
    busy = start_sim().port
    r = _cli("--port", str(busy), "--rig", "mini")
    assert r.returncode == 1
    assert r.stderr == (
        f"sldv controller-sim: error: controller simulator cannot listen on 127.0.0.1:{busy}: "
        f"port {busy} is already in use (another server listens there; pick another --port, or 0)\n"
    )


def test_coils_are_checked_bit_by_bit_too(start_sim):
    from sldv_core.modbus.regmap import RegisterMap

    text = RegisterMap.default().to_toml()
    # laser_on moves from discrete input 1 to coil 5: coils then hold exactly address 5
    block = text[text.index('name = "laser_on"') :]
    block = block[: block.index("[[register]]")] if "[[register]]" in block else block
    moved = block.replace('table = "discrete"', 'table = "coil"').replace("address = 1", "address = 5")
    sim = start_sim(register_map=RegisterMap.from_toml(text.replace(block, moved)))
    assert raw(sim.port, read(1, 5, 1)) == struct.pack(">HHHBBBB", TID, 0, 4, 1, 1, 1, 1)  # the laser is on
    assert raw(sim.port, read(1, 4, 2)) == exception_reply(1, 2)
    assert raw(sim.port, read(1, 5, 2)) == exception_reply(1, 2)
    assert raw(sim.port, struct.pack(">BHH", 5, 5, 0x0000)) == struct.pack(">HHHBBHH", TID, 0, 6, 1, 5, 5, 0)
    assert raw(sim.port, read(1, 5, 1))[-1] == 1  # a status bit reports the state, whatever was written
    assert raw(sim.port, struct.pack(">BHH", 5, 6, 0xFF00)) == exception_reply(5, 2)
    assert raw(sim.port, struct.pack(">BHHBB", 15, 5, 1, 1, 0)) == struct.pack(">HHHBBHH", TID, 0, 6, 1, 15, 5, 1)
    assert raw(sim.port, struct.pack(">BHHBB", 15, 5, 2, 1, 0)) == exception_reply(15, 2)
    assert raw(sim.port, struct.pack(">BHHBB", 15, 5, 2, 2, 0)) == exception_reply(15, 3)  # byte count != 1
    # and discrete input 1 is no longer served
    assert raw(sim.port, read(2, 1, 1)) == exception_reply(2, 2)
    assert raw(sim.port, read(2, 0, 1))[7] == 2
