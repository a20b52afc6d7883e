"""Several writers on one campaign file: real processes, serialised appends, handles never left broken."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.campaign import _store as store
from sldv_core.exceptions import CampaignLockedError, DuplicateMeasurementError
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]
SCANNER = SimulatedRig.default(n_points=1).scanner
N = 120

# Each writer waits for "go" on stdin (so both start together), then races the other one: it adds a
# placement with an automatic id, a batch of its own points, per-point appends and a bulk append.
_WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from sldv_core.campaign import Campaign
    from sldv_core.pose import Scanner
    path, tag, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    c = Campaign.open(path)
    sys.stdin.readline()
    pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"), meta={"writer": tag})
    c.add_points([f"{tag}-{k}" for k in range(5)], np.full((5, 3), float(len(tag))))
    for k in range(n):
        c.append_measurement(pid, str(k), [complex(k, len(tag)), 1.0], frequency_hz=[10.0, 20.0],
                             inputs=[k, -k])
    c.append_measurements(pid, [f"{tag}-{k}" for k in range(5)], np.ones((5, 2)) * (1 + 1j),
                          frequency_hz=[10.0, 20.0])
    print(pid, flush=True)
""")


def _env():
    return dict(os.environ, PYTHONPATH=str(REPO))


def _new(path: Path, n: int = N) -> None:
    Campaign.create(path, point_ids=[str(k) for k in range(n)], points=np.zeros((n, 3))).close()


def test_two_processes_append_to_one_file_and_every_row_is_there(tmp_path):
    path = tmp_path / "shared.sldv"
    _new(path)
    stale = Campaign.open(path)  # opened before the writers: its counters must not be trusted
    tags = ["alpha", "be"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, str(path), tag, str(N)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=_env(),
        )
        for tag in tags
    ]
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    pids = [out.strip() for out, _ in outs]
    assert sorted(pids) == ["P1", "P2"]  # chosen inside the write transaction: never the same id

    d = Campaign.load(path)
    assert list(d.placements) == ["P1", "P2"]
    assert len(d.point_ids) == N + 10 and len(set(d.point_ids)) == N + 10
    assert d.n_measurements == 2 * (N + 5)
    for tag, pid in zip(tags, pids):
        assert d.placements[pid].meta == {"writer": tag}
        assert d.measured_points(pid) == {str(k) for k in range(N)} | {f"{tag}-{k}" for k in range(5)}
        for k in (0, 17, N - 1):
            m = d.measurement(pid, str(k))
            assert m.value.tolist() == [complex(k, len(tag)), 1.0] and m.inputs.tolist() == [k, -k]
        np.testing.assert_array_equal(d.points[d.point_ids.index(f"{tag}-3")], [len(tag)] * 3)

    # The stale handle catches up instead of failing: new placement id, appends, points.
    assert stale.add_placement(SCANNER) == "P3"
    stale.append_measurement("P1", "0", [5j, 5j], frequency_hz=[10.0, 20.0], replace=True)
    stale.add_points(["late"], [[1.0, 2.0, 3.0]])
    assert "alpha-0" in stale.point_ids and stale.measured_points("P2") == d.measured_points("P2")
    with pytest.raises(DuplicateMeasurementError, match="placement 'P2' already has a measurement of point '3'"):
        stale.append_measurement("P2", "3", [1j, 1j], frequency_hz=[10.0, 20.0])
    stale.close()
    e = Campaign.load(path)
    assert e.measurement("P1", "0").value.tolist() == [5j, 5j] and e.point_ids[-1] == "late"
    assert len(e.placements) == 3 and e.n_measurements == 2 * (N + 5)


_HOLD_LOCK = textwrap.dedent("""
    import sqlite3, sys, time
    conn = sqlite3.connect(sys.argv[1], isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    print("locked", flush=True)
    time.sleep(600)
""")


def test_a_writer_locked_out_gets_a_clear_error_and_its_handle_still_works(tmp_path, monkeypatch):
    path = tmp_path / "locked.sldv"
    _new(path, 3)
    monkeypatch.setattr(store, "BUSY_TIMEOUT_S", 0.2)
    monkeypatch.setattr(store, "WRITE_ATTEMPTS", 2)
    c = Campaign.open(path)
    pid = c.add_placement(SCANNER)
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(CampaignLockedError, match=r"another process kept the campaign file locked for 2 x 0.2 s"):
            c.append_measurement(pid, "0", [1j], frequency_hz=[1.0])
        with pytest.raises(CampaignLockedError):
            c.check_writable()
        with pytest.raises(CampaignLockedError):
            c.add_placement(SCANNER)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        holder.stdout.close()
    # Same handle, lock gone: everything works and nothing of the failed calls was stored.
    c.check_writable()
    c.append_measurement(pid, "0", [1j], frequency_hz=[1.0])
    assert c.add_placement(SCANNER) == "P2"
    c.close()
    d = Campaign.load(path)
    assert list(d.placements) == ["P1", "P2"] and d.n_measurements == 1


def test_a_reader_sees_what_another_process_committed(tmp_path):
    path = tmp_path / "live.sldv"
    _new(path, 4)
    reader = Campaign.open(path, readonly=True)
    writer = Campaign.open(path)
    pid = writer.add_placement(SCANNER)
    writer.add_points(["new"], [[0, 0, 1.0]])
    writer.append_measurement(pid, "new", [2j], frequency_hz=[3.0], inputs=[0.5, 0.25])
    assert reader.measured_points(pid) == {"new"}  # an unknown placement makes the reader catch up
    values, inputs, freq = reader.stack()
    assert values.shape == (5, 1, 1) and values[4, 0, 0] == 2j and inputs[4, 0].tolist() == [0.5, 0.25]
    writer.close()
    reader.close()
