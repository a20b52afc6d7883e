"""Fault tolerance of the link: each fault gives a clear error or a recovered scan, and the
measurements in the campaign file / sink are never lost nor duplicated."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sldv_core.aiming import ScanList
from sldv_core.campaign import Campaign
from sldv_core.exceptions import ControllerConnectionError, ControllerTimeout
from sldv_core.modbus import MeasurementError, ModbusExceptionError
from sldv_core.modbus._minirig import MiniRig
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions
from sldv_core.modbus.runner import MemorySink, run_scan
from sldv_core.modbus.server import Faults

RIG = MiniRig()


def _scan_list(n=20):
    g = np.linspace(-6.0, 6.0, 5)
    xy = np.array([(x, y) for y in g for x in g])[:n]
    return ScanList([f"P{k:03d}" for k in range(len(xy))], xy)


def _ctl(port, **kw):
    kw.setdefault("timeout_s", 0.2)
    kw.setdefault("retries", 3)
    kw.setdefault("backoff_s", 0.01)
    return ScannerController("127.0.0.1", port, options=ControllerOptions(**kw))


def _assert_each_once(ids, sl):
    assert sorted(ids) == sorted(sl.point_ids) and len(ids) == len(set(ids))


def _campaign(tmp_path, sl):
    c = Campaign.create(
        tmp_path / "faults.sldv", point_ids=sl.point_ids, points=np.column_stack([sl.inputs, np.zeros(len(sl))])
    )
    return c, c.add_placement(RIG.scanner, placement_id="H0")


def test_server_killed_mid_scan_then_resumed(cli_server, tmp_path):
    sl = _scan_list(20)
    camp, pid = _campaign(tmp_path, sl)
    server = cli_server("--rig", "mini", "--settle", "0.001", "--measure-period", "0")

    def kill_after_7(k, n, point_id, m):
        if k == 7:
            server.kill()

    with _ctl(server.port, retries=2) as ctl:
        with pytest.raises(ControllerConnectionError, match=rf"127.0.0.1:{server.port}.*after 3 attempts"):
            run_scan(ctl, sl, camp, pid, progress=kill_after_7)
    camp.close()
    # what was appended before the crash is in the file
    assert Campaign.load(tmp_path / "faults.sldv").measured_points(pid) == set(sl.point_ids[:7])
    restarted = cli_server("--rig", "mini", "--settle", "0.001", "--measure-period", "0", port=server.port)
    camp = Campaign.open(tmp_path / "faults.sldv")
    with _ctl(restarted.port) as ctl:
        rep = run_scan(ctl, sl, camp, pid)
    camp.close()
    assert rep.already == sl.point_ids[:7] and rep.measured == sl.point_ids[7:] and rep.complete
    final = Campaign.load(tmp_path / "faults.sldv")
    _assert_each_once([m.point_id for m in final.measurements], sl)
    assert all(m.meta["status"]["signal_ok"] for m in final.measurements)


def test_dropped_connections_are_reopened_and_the_scan_completes(start_sim):
    sim = start_sim(faults=Faults(drop_after=9))
    sink, sl = MemorySink(), _scan_list(20)
    with _ctl(sim.port) as ctl:
        rep = run_scan(ctl, sl, sink, "H0")
        assert ctl.transport.stats["reconnects"] >= 5
    assert rep.complete and sim.dropped >= 5
    _assert_each_once([r["point_id"] for r in sink.rows], sl)


def test_replies_delayed_past_the_timeout_give_controller_timeout(start_sim):
    sim = start_sim(faults=Faults(delay_s=0.6))
    with _ctl(sim.port, timeout_s=0.1, retries=1) as ctl:
        with pytest.raises(
            ControllerTimeout,
            match=rf"no reply from the controller at 127.0.0.1:{sim.port} to "
            r"write holding registers 0..3 within 0.1 s \(after 2 attempts\)",
        ):
            ctl.aim(1.0, 1.0)


def test_occasional_late_replies_are_retried_without_duplicates(start_sim):
    sim = start_sim(faults=Faults(delay_s=0.3, delay_every=11))
    sink, sl = MemorySink(), _scan_list(15)
    with _ctl(sim.port, timeout_s=0.1) as ctl:
        rep = run_scan(ctl, sl, sink, "H0")
        assert ctl.transport.stats["retries"] >= 3
    assert rep.complete
    _assert_each_once([r["point_id"] for r in sink.rows], sl)
    # every record is the reading at its own point, though late duplicate writes may have moved the mirrors
    for r, (x, y) in zip(sink.rows, sl.inputs):
        assert r["inputs"] == pytest.approx([x, y], abs=0.01)


def test_exception_response_names_code_and_address(start_sim):
    sim = start_sim(faults=Faults(exception_code=4, exception_table="discrete"))
    with _ctl(sim.port) as ctl:
        with pytest.raises(
            ModbusExceptionError,
            match=r"refused to read discrete inputs 0..3: Modbus exception "
            r"code 4 \(server device failure\) at address 0",
        ) as info:
            ctl.aim(0.5, 0.5)
        assert ctl.transport.stats["retries"] == 0  # a real refusal is not retried
    assert (info.value.code, info.value.function_code, info.value.address) == (4, 2, 0)


def test_busy_exceptions_are_retried(start_sim):
    sim = start_sim(faults=Faults(exception_code=6, exception_every=5))
    sink, sl = MemorySink(), _scan_list(10)
    with _ctl(sim.port) as ctl:
        rep = run_scan(ctl, sl, sink, "H0")
        assert ctl.transport.stats["retries"] >= 3
    assert rep.complete
    _assert_each_once([r["point_id"] for r in sink.rows], sl)


def test_frozen_counter_times_out_and_the_scan_resumes(start_sim, tmp_path):
    sim = start_sim()
    sl = _scan_list(12)
    camp, pid = _campaign(tmp_path, sl)

    def freeze_after_4(k, n, point_id, m):
        if k == 4:
            sim.faults.freeze_counter = True

    with _ctl(sim.port, measure_timeout_s=0.3) as ctl:
        with pytest.raises(ControllerTimeout, match=r"no new measurement .* within 0.3 s: sequence counter stuck at"):
            run_scan(ctl, sl, camp, pid, progress=freeze_after_4)
        assert camp.measured_points(pid) == set(sl.point_ids[:4])
        sim.faults.freeze_counter = False
        rep = run_scan(ctl, sl, camp, pid)
    camp.close()
    assert rep.measured == sl.point_ids[4:]
    _assert_each_once([m.point_id for m in Campaign.load(tmp_path / "faults.sldv").measurements], sl)


@pytest.mark.parametrize(
    "force, message",
    [
        ({"velocity_amplitude": float("nan")}, "velocity_amplitude is NaN"),
        ({"signal_level": 250.0}, r"signal_level = 250 % outside 0..100"),
        ({"velocity_phase": float("inf")}, "velocity_phase is infinite"),
        ({"signal_ok": False}, r"signal not OK \(level 85 %\)"),
        ({"over_range": True}, "velocity over the LDV range"),
    ],
)
def test_bad_values_skip_the_point_and_a_rerun_fills_it(start_sim, force, message):
    sim = start_sim()
    sink, sl = MemorySink(), _scan_list(8)

    with _ctl(sim.port, bad_retries=1) as ctl:
        sim.faults.force = {}
        first = run_scan(ctl, ScanList(sl.point_ids[:2], sl.inputs[:2]), sink, "H0")
        sim.faults.force = dict(force)
        bad = run_scan(ctl, sl, sink, "H0")
        assert bad.measured == [] and list(bad.failed) == sl.point_ids[2:]
        assert all(re.search(message, why) for why in bad.failed.values())
        with pytest.raises(MeasurementError, match=message):
            run_scan(ctl, sl, sink, "H0", on_bad="raise")
        sim.faults.force = {}
        good = run_scan(ctl, sl, sink, "H0")
    assert first.complete and good.complete and good.measured == sl.point_ids[2:]
    _assert_each_once([r["point_id"] for r in sink.rows], sl)


def test_nan_mirror_feedback_is_reported_while_aiming(start_sim):
    sim = start_sim(faults=Faults(force={"mirror_y_feedback": float("nan")}))
    with _ctl(sim.port) as ctl:
        with pytest.raises(
            MeasurementError,
            match=r"unusable mirror feedback while aiming at \(1, 2\) V: "
            r"mirror_y_feedback is NaN",
        ):
            ctl.aim(1.0, 2.0)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stop_after=st.integers(1, 11), drop_after=st.sampled_from([None, 3, 8]))
def test_property_any_interruption_resumes_to_each_point_exactly_once(start_sim, stop_after, drop_after):
    sl = _scan_list(12)
    sink = MemorySink()
    sim = start_sim(faults=Faults(drop_after=drop_after))

    def switch_off(k, n, point_id, m):
        if k == stop_after:
            sim.stop()

    with _ctl(sim.port, retries=1) as ctl:
        with pytest.raises(ControllerConnectionError):
            run_scan(ctl, sl, sink, "H0", progress=switch_off)
    assert [r["point_id"] for r in sink.rows] == sl.point_ids[:stop_after]
    again = start_sim(faults=Faults(drop_after=drop_after))
    with _ctl(again.port) as ctl:
        rep = run_scan(ctl, sl, sink, "H0")
    assert rep.already == sl.point_ids[:stop_after] and rep.complete
    _assert_each_once([r["point_id"] for r in sink.rows], sl)
