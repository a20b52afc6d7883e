"""Campaign.remove_placement: one transaction removes a placement, its pose, its measurements and a fusion of it."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.campaign import _store as store
from sldv_core.exceptions import CampaignLockedError, FileFormatError, InputError, ReadOnlyCampaignError
from sldv_core.sim import SimulatedRig

SCANNER = SimulatedRig.default(n_points=1).scanner
FREQ = np.arange(1.0, 601.0)  # 600 lines: several value chunks per measurement


def _fuse(c, pids):
    w = c.fusion_writer(placement_ids=pids, point_ids=["a"], frequency_hz=FREQ, point_arrays={}, info={})
    w.write_block(slice(0, len(FREQ)), {"v": np.ones((1, len(FREQ)))})
    w.commit()


def _campaign(path, *, fuse=("P1",)):
    """Three points, P1 and P2 each measured at all of them, and a stored fusion of ``fuse``."""
    c = Campaign.create(path, point_ids=["a", "b", "c"], points=np.eye(3))
    rng = np.random.default_rng(7)
    for _ in range(2):
        pid = c.add_placement(SCANNER)
        values = rng.normal(size=(3, len(FREQ))) + 1j
        c.append_measurements(pid, ["a", "b", "c"], values, frequency_hz=FREQ, inputs=np.zeros((3, 2)))
    if fuse:
        _fuse(c, list(fuse))
    c.close()


def _rows(path) -> dict:
    conn = sqlite3.connect(path)
    try:
        return {
            t: conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]
            for t in ("placements", "measurements", "measurement_chunks", "fusion_runs", "fusion_arrays")
        }
    finally:
        conn.close()


def test_removes_the_placement_its_measurements_and_the_fusion_that_used_it(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    before = _rows(path)
    assert before["measurements"] == 6 and before["measurement_chunks"] >= 12 and before["fusion_runs"] == 1
    p2 = Campaign.load(path).measurement("P2", "b").value
    with Campaign.open(path) as c:
        assert c.remove_placement("P1") == {"measurements": 3, "fusion_removed": True}
        assert list(c.placements) == ["P2"] and c.n_measurements == 3 and c.fusion() is None
    chunks = before["measurement_chunks"] // 2  # P2's own chunks, no more, no fewer
    assert _rows(path) == {
        "placements": 1, "measurements": 3, "measurement_chunks": chunks, "fusion_runs": 0, "fusion_arrays": 0
    }  # fmt: skip
    back = Campaign.load(path)  # the whole file's checks (integrity, references, CRCs) pass
    assert list(back.placements) == ["P2"] and back.measured_points("P2") == {"a", "b", "c"}
    assert np.array_equal(back.measurement("P2", "b").value, p2)
    with Campaign.open(path) as c:  # the id is free again; a new placement gets a new row
        assert c.add_placement(SCANNER, placement_id="P1") == "P1"


def test_a_fusion_of_other_placements_stays(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path, fuse=("P2",))
    with Campaign.open(path) as c:
        assert c.remove_placement("P1") == {"measurements": 3, "fusion_removed": False}
        assert c.fusion().placement_ids == ["P2"]
    assert Campaign.load(path).fusion().placement_ids == ["P2"]


def test_in_memory(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    c = Campaign.load(path)
    assert c.remove_placement("P1") == {"measurements": 3, "fusion_removed": True}
    assert list(c.placements) == ["P2"] and c.n_measurements == 3 and c.fusion() is None
    c.save(tmp_path / "copy.sldv")
    assert _rows(tmp_path / "copy.sldv")["measurements"] == 3


def test_an_unknown_id_names_the_ids_there_are(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    with Campaign.open(path) as c:
        with pytest.raises(InputError, match=r"^no placement 'P9' in this campaign \(placements: P1, P2\)$"):
            c.remove_placement("P9")
    assert _rows(path)["measurements"] == 6


def test_read_only_refuses_and_leaves_the_file(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    before = _rows(path)
    with Campaign.open(path, readonly=True) as c:
        with pytest.raises(ReadOnlyCampaignError, match="campaign opened read-only"):
            c.remove_placement("P1")
        assert list(c.placements) == ["P1", "P2"]
    assert _rows(path) == before


def test_an_error_inside_the_transaction_rolls_everything_back(tmp_path):
    # An unfinished fusion run whose description is not JSON: the removal reads it inside its
    # transaction, fails there, and nothing of the placement has gone.
    path = tmp_path / "run.sldv"
    _campaign(path)
    conn = sqlite3.connect(path, isolation_level=None)
    fb = store.encode_array(FREQ)
    conn.execute("INSERT INTO fusion_runs VALUES (9, 0, '{not json', ?, ?)", (fb, store.crc(9, 0, "{not json", fb)))
    conn.close()
    before = _rows(path)
    with Campaign.open(path) as c:
        with pytest.raises(FileFormatError, match="the stored fusion is not valid JSON"):
            c.remove_placement("P1")
        assert list(c.placements) == ["P1", "P2"]
    assert _rows(path) == before
    assert Campaign.load(path).measured_points("P1") == {"a", "b", "c"}


_HOLD_LOCK = textwrap.dedent("""
    import sqlite3, sys, time
    conn = sqlite3.connect(sys.argv[1], isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    print("locked", flush=True)
    time.sleep(600)
""")


def test_another_writer_holding_the_lock_gives_a_clear_error_and_nothing_is_lost(tmp_path, monkeypatch):
    path = tmp_path / "run.sldv"
    _campaign(path)
    monkeypatch.setattr(store, "BUSY_TIMEOUT_S", 0.2)
    monkeypatch.setattr(store, "WRITE_ATTEMPTS", 2)
    c = Campaign.open(path)
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(CampaignLockedError, match="another process kept the campaign file locked"):
            c.remove_placement("P1")
        assert list(c.placements) == ["P1", "P2"]
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        holder.stdout.close()
    assert _rows(path)["measurements"] == 6
    assert c.remove_placement("P1")["measurements"] == 3  # the same handle, lock gone
    c.close()


def test_another_process_sees_the_removal(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path, fuse=())
    reader = Campaign.open(path)
    with Campaign.open(path) as c:
        c.remove_placement("P2")
    reader.refresh()
    assert list(reader.placements) == ["P1"] and reader.n_measurements == 3
    with pytest.raises(InputError, match=r"no placement 'P2' in this campaign \(placements: P1\)"):
        reader.remove_placement("P2")
    reader.close()
