"""What a scan tells the campaign besides its measurements: the points to measure, those left out, each failure."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.aiming import aim, make_scan_list
from sldv_core.campaign import Campaign
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.runner import MemorySink, run_scan
from sldv_core.sim import SimulatedRig


def test_a_scan_records_its_plan_what_aiming_left_out_and_why_a_point_failed(start_sim, tmp_path):
    rig = SimulatedRig.default(seed=3)  # 150 points: 10 hidden from head 1
    head = 1
    res = aim(rig.scanner, rig.heads[head], rig.measurement_points, normals=rig.normals, mesh=rig.mesh)
    sl = make_scan_list(res, rig.point_ids)
    assert sl.skipped and all("hidden" in why for why in sl.skipped.values())
    inputs = np.array(sl.inputs)
    inputs[2] = [9.0, 9.0]  # past the plate's edge: the LDV sees nothing there
    out = next(p for p in rig.point_ids if p not in sl.skipped and p not in sl.point_ids[:5])
    sl = dataclasses.replace(sl, inputs=inputs, skipped={**sl.skipped, out: "outside the scanner limits: inputs"})
    path = tmp_path / "run.sldv"
    camp = Campaign.create(path, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals)
    pid = camp.add_placement(rig.scanner, pose=rig.heads[head])
    sim = start_sim(rig, head=head, seed=5)
    with ScannerController("127.0.0.1", sim.port) as ctl:
        rep = run_scan(ctl, sl, camp, pid)
    camp.close()
    bad = sl.point_ids[2]
    assert list(rep.failed) == [bad]
    with Campaign.open(path, readonly=True) as c:
        status, _ = c.scan_status()
        measured = c.measured_points(pid)
    assert status[(pid, bad)][0] == "failed" and status[(pid, bad)][1] == rep.failed[bad]
    assert "signal not OK (level 0 %)" in status[(pid, bad)][1]
    for p, why in sl.skipped.items():
        if p == out:
            continue  # also in the scan list (measured, which wins): the record says out of range
        assert status[(pid, p)] == ("hidden", why)
    assert status[(pid, out)] == ("out of range", "outside the scanner limits: inputs")
    # every point of the scan list was recorded "to measure" when the run began; measured ones say so by their rows
    assert {p for (_, p), (s, _) in status.items() if s == "to measure"} == set(sl.point_ids) - {bad, out}
    assert measured == set(sl.point_ids) - {bad}
    # a sink without records (a JSON-lines file, memory) scans as before
    sink = MemorySink()
    with ScannerController("127.0.0.1", sim.port) as ctl:
        assert list(run_scan(ctl, sl, sink, pid).failed) == [bad]


def test_out_of_range_is_told_from_hidden(start_sim, tmp_path):
    from sldv_core.modbus.runner import _skipped_status

    assert _skipped_status("hidden behind the structure") == "hidden"
    for why in (
        "outside the scanner limits: inputs (-40.7, 0) deg",
        "grazing incidence 80.0 deg > 75 deg",
        "at the beam origin",
    ):
        assert _skipped_status(why) == "out of range"
