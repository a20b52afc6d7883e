"""Interoperability with Modbus implementations nobody here wrote: a server built on Debian's
libmodbus (tests/sldv_core/modbus/c, compiled in the test setup) and Debian's mbpoll as a client of the
controller simulator. Both word orders."""

from __future__ import annotations

import cmath
import math
import re
import shutil
import struct
import subprocess

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.modbus import ModbusExceptionError, RegisterMap
from sldv_core.modbus._minirig import MiniRig
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions

DEFAULT = RegisterMap.default()
ORDERS = ["big", "little"]


def _words(x: float, order: str) -> list:
    hi, lo = struct.unpack(">HH", struct.pack(">f", x))
    return [hi, lo] if order == "big" else [lo, hi]


# ---------------------------------------------------------------- libmodbus server
@pytest.mark.parametrize("order", ORDERS)
def test_client_against_libmodbus_server(libmodbus_server, order):
    port = libmodbus_server(order)
    rmap = DEFAULT.with_word_order(order)
    with ScannerController("127.0.0.1", port, register_map=rmap, options=ControllerOptions(timeout_s=1.0)) as ctl:
        snap = ctl.snapshot()
        assert snap["ldv_range"] == 100.0 and snap["reference_frequency"] == 45.5
        assert snap["signal_level"] == pytest.approx(87.3)
        assert snap["laser_on"] and snap["signal_ok"] and not snap["over_range"]
        m = ctl.aim_and_measure(1.25, -3.5)
        m2 = ctl.aim_and_measure(-0.75, 2.0)
    assert m.ok and m.feedback == (1.25, -3.5) and m2.feedback == (-0.75, 2.0)
    assert (m.amplitude_mm_s, m.phase_deg, m.frequency_hz) == (12.5, -30.25, 45.5)
    assert m.velocity == pytest.approx(cmath.rect(12.5, math.radians(-30.25)), abs=1e-9)
    # the C server's counter started at 65534: past 65535 only a right word order reads it
    assert 65535 < m.sequence < m2.sequence < 65600


def test_libmodbus_exception_response_is_reported(libmodbus_server):
    port = libmodbus_server("big")
    with ScannerController("127.0.0.1", port) as ctl:
        with pytest.raises(
            ModbusExceptionError,
            match=r"read input registers 0..19: Modbus exception code 2 "
            r"\(illegal data address\)",
        ) as info:
            ctl.transport.read("input", 0, 20)
    assert info.value.code == 2


def test_wrong_word_order_against_libmodbus_is_visible(libmodbus_server):
    port = libmodbus_server("little")
    with ScannerController("127.0.0.1", port, register_map=DEFAULT.with_word_order("big")) as ctl:
        snap = ctl.snapshot()
    assert snap["ldv_range"] != 100.0 and snap["reference_frequency"] != 45.5


# ---------------------------------------------------------------- mbpoll client
def _mbpoll(port, *args):
    if shutil.which("mbpoll") is None:
        pytest.skip("mbpoll not installed (Debian: mbpoll); ./dev/test installs it as root")
    p = subprocess.run(
        ["mbpoll", "-m", "tcp", "-p", str(port), "-a", "1", "-1", "-o", "2", *args],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def _values(out):
    """mbpoll prints '[ref]: value' lines, references 1-based."""
    return {int(k): v.split()[0] for k, v in re.findall(r"^\[(\d+)\]:\s+(\S+(?: \(\S+\))?)", out, re.M)}


@pytest.mark.parametrize("order", ORDERS)
def test_mbpoll_reads_the_simulator(start_sim, order):
    rmap = DEFAULT.with_word_order(order)
    sim = start_sim(MiniRig(), register_map=rmap)
    with ScannerController("127.0.0.1", sim.port, register_map=rmap) as ctl:
        ctl.aim(1.25, -3.5)
    # raw input registers 0..3 (mbpoll references 1..4): the feedback, words in the map's order
    raw = _values(_mbpoll(sim.port, "-t", "3", "-r", "1", "-c", "4", "127.0.0.1"))
    assert [int(raw[k]) for k in (1, 2, 3, 4)] == _words(1.25, order) + _words(-3.5, order)
    # mbpoll's own float decoding: little word order by default, -B for big
    flt = _values(
        _mbpoll(sim.port, "-t", "3:float", *(["-B"] if order == "big" else []), "-r", "1", "-c", "3", "127.0.0.1")
    )
    assert (float(flt[1]), float(flt[3]), float(flt[5])) == (1.25, -3.5, 100.0)
    bits = _values(_mbpoll(sim.port, "-t", "1", "-r", "1", "-c", "4", "127.0.0.1"))
    assert [bits[k] for k in (1, 2, 3, 4)] == ["1", "1", "1", "0"]
    # signal level: input register 14 = reference 15, 0.1 % per count
    lvl = _values(_mbpoll(sim.port, "-t", "3", "-r", "15", "-c", "1", "127.0.0.1"))
    assert int(lvl[15]) == 850


@pytest.mark.parametrize("order", ORDERS)
def test_mbpoll_commands_the_mirrors(start_sim, order):
    rmap = DEFAULT.with_word_order(order)
    sim = start_sim(MiniRig(), register_map=rmap)
    _mbpoll(sim.port, "-t", "4:float", *(["-B"] if order == "big" else []), "-r", "1", "127.0.0.1", "--", "2.5", "-1.5")
    with ScannerController("127.0.0.1", sim.port, register_map=rmap) as ctl:
        snap = ctl.read(["mirror_x_command", "mirror_y_command", "mirror_x_feedback", "mirror_y_feedback"])
    assert [snap[k] for k in ("mirror_x_command", "mirror_y_command", "mirror_x_feedback", "mirror_y_feedback")] == [
        2.5,
        -1.5,
        2.5,
        -1.5,
    ]


def test_mbpoll_sees_illegal_address_outside_the_map(start_sim):
    sim = start_sim()
    p = subprocess.run(
        [
            "mbpoll",
            "-m",
            "tcp",
            "-p",
            str(sim.port),
            "-a",
            "1",
            "-1",
            "-o",
            "2",
            "-t",
            "3",
            "-r",
            "16",
            "-c",
            "1",
            "127.0.0.1",
        ],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert "Illegal data address" in p.stdout + p.stderr
