"""ScannerController against the pymodbus controller simulator over real TCP on 127.0.0.1."""

from __future__ import annotations

import socket

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there
from pymodbus.client import ModbusTcpClient

from sldv_core.exceptions import ControllerConnectionError
from sldv_core.modbus import ModbusExceptionError, RegisterMap, encode_value
from sldv_core.modbus._minirig import MiniRig
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions

DEFAULT = RegisterMap.default()


def _truth(rig, head, x, y):
    pts, hit = rig.beam_hit(head, [[x, y]])
    e = rig.line_of_sight(head, [[x, y]])[0]
    return complex(e @ rig.velocity(pts)[0])


def test_snapshot_reads_every_quantity_in_one_request_per_table(sim):
    with ScannerController("127.0.0.1", sim.port) as ctl:
        before = ctl.transport.stats["requests"]
        snap = ctl.snapshot()
        assert ctl.transport.stats["requests"] - before == 3 == snap.requests
    assert set(snap.values) == set(DEFAULT.names)
    assert snap["ldv_range"] == 100.0 and snap["reference_frequency"] == 120.0
    assert snap["laser_on"] is True


def test_aim_and_measure_returns_e_dot_v_at_the_new_point(start_sim, check_aim_and_measure):
    rig = MiniRig(ldv_sigma_mm_s=0.001)
    sim = start_sim(rig, settle_time_s=0.03, measure_period_s=0.002)
    with ScannerController("127.0.0.1", sim.port) as ctl:
        check_aim_and_measure(ctl, rig)


@pytest.mark.parametrize("order", ["big", "little"])
def test_both_word_orders_end_to_end(start_sim, order):
    rmap = DEFAULT.with_word_order(order)
    sim = start_sim(register_map=rmap, initial_counter=65534)
    with ScannerController("127.0.0.1", sim.port, register_map=rmap) as ctl:
        seqs = [ctl.aim_and_measure(1.5, -2.25).sequence for _ in range(4)]
        # raw words: the counter's carry shows up in the word the map says is high
        raw = ModbusTcpClient("127.0.0.1", port=sim.port)
        raw.connect()
        words = raw.read_input_registers(8, count=2, device_id=1).registers
        fb = raw.read_input_registers(0, count=2, device_id=1).registers
        raw.close()
    assert seqs == sorted(seqs) and seqs[0] > 65534
    hi, lo = (words[0], words[1]) if order == "big" else (words[1], words[0])
    assert hi >= 1 and (hi << 16 | lo) > seqs[-1]
    assert fb == encode_value(rmap["mirror_x_feedback"], 1.5)
    assert ModbusTcpClient.convert_from_registers(fb, ModbusTcpClient.DATATYPE.FLOAT32, word_order=order) == 1.5


def test_mismatched_word_order_garbles_the_values(start_sim):
    # mirror command -> feedback is symmetric (garbled both ways); the constants are not
    sim = start_sim(register_map=DEFAULT.with_word_order("little"))
    with ScannerController("127.0.0.1", sim.port) as ctl:
        snap = ctl.snapshot()
    assert snap["ldv_range"] != 100.0 and snap["reference_frequency"] != 120.0
    with ScannerController("127.0.0.1", sim.port, register_map=DEFAULT.with_word_order("little")) as ctl:
        snap = ctl.snapshot()
    assert snap["ldv_range"] == 100.0 and snap["reference_frequency"] == 120.0


def test_codec_agrees_with_pymodbus_converters():
    conv, dt = ModbusTcpClient.convert_to_registers, ModbusTcpClient.DATATYPE
    for order in ("big", "little"):
        m = DEFAULT.with_word_order(order)
        assert encode_value(m["velocity_phase"], -30.25) == conv(-30.25, dt.FLOAT32, word_order=order)
        assert encode_value(m["sequence_counter"], 2**32 - 5) == conv(2**32 - 5, dt.UINT32, word_order=order)


def test_sequence_counter_wraps_at_2_to_the_32(start_sim):
    sim = start_sim(initial_counter=2**32 - 2)
    with ScannerController("127.0.0.1", sim.port, options=ControllerOptions(measure_timeout_s=1.0)) as ctl:
        ctl.aim(0.5, 0.5)
        seqs = [ctl.measure().sequence for _ in range(4)]
    assert 0 in seqs or 1 in seqs
    assert all((b - a) % 2**32 >= 1 for a, b in zip(seqs, seqs[1:]))


def test_unmapped_address_gives_the_modbus_exception_code_and_address(sim):
    with ScannerController("127.0.0.1", sim.port) as ctl:
        with pytest.raises(
            ModbusExceptionError,
            match=r"read input registers 0..15: Modbus exception code 2 "
            r"\(illegal data address\) at address 0",
        ) as info:
            ctl.transport.read("input", 0, 16)
    assert (info.value.code, info.value.address, info.value.table) == (2, 0, "input")


def test_nothing_listening_gives_a_connection_error_naming_the_address():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound but not listening: connection refused
        ctl = ScannerController("127.0.0.1", port, options=ControllerOptions(timeout_s=0.2, retries=1, backoff_s=0.01))
        with pytest.raises(ControllerConnectionError, match=rf"cannot connect to the controller at 127.0.0.1:{port}"):
            ctl.connect()
        with pytest.raises(ControllerConnectionError, match=r"could not read .* \(after 2 attempts\)"):
            ctl.snapshot()
