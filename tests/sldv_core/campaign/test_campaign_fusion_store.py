"""The fused result stored in a campaign: block by block, read back exactly, replaced atomically."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.exceptions import CampaignWriteError, InputError, ReadOnlyCampaignError
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]
SCANNER = SimulatedRig.default(n_points=1).scanner
N_PTS, N_LINES = 7, 50


def _campaign(path=None) -> Campaign:
    ids = [f"n{k}" for k in range(N_PTS)]
    c = (
        Campaign(point_ids=ids, points=np.zeros((N_PTS, 3)))
        if path is None
        else Campaign.create(path, point_ids=ids, points=np.zeros((N_PTS, 3)))
    )
    for _ in range(3):
        c.add_placement(SCANNER)
    return c


def _truth(seed: int):
    gen = np.random.default_rng(seed)
    ods = gen.normal(size=(N_PTS, 3, N_LINES)) + 1j * gen.normal(size=(N_PTS, 3, N_LINES))
    cond = gen.uniform(1, 50, size=(N_PTS, N_LINES))
    return ods, cond


def _writer(c: Campaign, seed: int, *, background=False):
    return c.fusion_writer(
        placement_ids=["P1", "P2", "P3"],
        point_ids=c.point_ids[:N_PTS],
        frequency_hz=np.linspace(5.0, 55.0, N_LINES),
        point_arrays={"n_heads": np.full(N_PTS, 3, dtype=np.int8), "normal": np.eye(3)[[0] * N_PTS]},
        info={"seed": seed, "min_heads": 3, "nested": {"a": [1.5, None]}},
        background=background,
    )


def _write(c: Campaign, seed: int, cuts=(0, 13, 14, 40, N_LINES), commit=True, background=False):
    ods, cond = _truth(seed)
    freq = np.linspace(5.0, 55.0, N_LINES)
    w = _writer(c, seed, background=background)
    spans = list(zip(cuts[:-1], cuts[1:]))
    for a, z in reversed(spans):  # any order
        w.write_block(slice(a, z), {"ods": ods[..., a:z], "condition": cond[:, a:z]})
    if commit:
        w.commit()
    return ods, cond, freq


def _check(f, seed: int):
    ods, cond = _truth(seed)
    assert f.names == ("ods", "condition")
    assert f.placement_ids == ["P1", "P2", "P3"] and f.point_ids == [f"n{k}" for k in range(N_PTS)]
    assert f.info == {"seed": seed, "min_heads": 3, "nested": {"a": [1.5, None]}}
    np.testing.assert_array_equal(f.frequency_hz, np.linspace(5.0, 55.0, N_LINES))
    assert f.point_arrays["n_heads"].dtype == np.int8 and f.point_arrays["n_heads"].tolist() == [3] * N_PTS
    got = f.read("ods")
    assert got.dtype == ods.dtype and got.tobytes() == ods.tobytes()  # bit-exact
    assert f.read("condition").tobytes() == cond.tobytes()
    for sl in (slice(0, 1), slice(12, 15), slice(13, 14), slice(39, None), slice(None, 7), slice(-3, None)):
        np.testing.assert_array_equal(f.read("ods", sl), ods[..., sl])
    assert "7 points from placements P1, P2, P3, 50 frequency lines (5..55 Hz)" in f.summary()


@pytest.mark.parametrize("bound", [True, False])
def test_a_fusion_written_by_blocks_reads_back_exactly(tmp_path, bound):
    c = _campaign(tmp_path / "c.sldv" if bound else None)
    assert c.fusion() is None
    _write(c, seed=1)
    _check(c.fusion(), 1)
    c.save(tmp_path / "copy.sldv")
    _check(Campaign.load(tmp_path / "copy.sldv").fusion(), 1)
    _check(Campaign.open(tmp_path / "copy.sldv", readonly=True).fusion(), 1)
    loaded = Campaign.load(tmp_path / "copy.sldv")
    loaded.save(tmp_path / "again.sldv")  # an in-memory result is saved with the rest
    _check(Campaign.open(tmp_path / "again.sldv").fusion(), 1)


def test_a_new_fusion_replaces_the_old_one_only_when_committed(tmp_path):
    path = tmp_path / "c.sldv"
    c = _campaign(path)
    _write(c, seed=1)
    other = Campaign.open(path, readonly=True)
    ods2, _ = _truth(2)
    w = c.fusion_writer(
        placement_ids=["P1", "P2"], point_ids=["n0", "n1"], frequency_hz=[1.0, 2.0], point_arrays={}, info={"seed": 2}
    )
    w.write_block(slice(0, 2), {"ods": ods2[:2, :, :2]})
    _check(other.fusion(), 1)  # not committed yet: every reader still sees the first result
    _check(c.fusion(), 1)
    w.commit()
    f = other.fusion()
    assert f.info == {"seed": 2} and f.names == ("ods",) and f.point_arrays == {}
    np.testing.assert_array_equal(f.read("ods"), ods2[:2, :, :2])
    with sqlite3.connect(path) as conn:  # the old generation is gone from the file
        assert conn.execute("SELECT COUNT(*) FROM fusion_runs").fetchone()[0] == 1
        assert conn.execute("SELECT COUNT(DISTINCT gen) FROM fusion_arrays").fetchone()[0] == 1


_CRASH = textwrap.dedent("""
    import os, sys
    import numpy as np
    from sldv_core.campaign import Campaign
    c = Campaign.open(sys.argv[1])
    w = c.fusion_writer(placement_ids=["P1"], point_ids=["n0"], frequency_hz=[1.0, 2.0, 3.0],
                        point_arrays={"x": np.ones(1)}, info={"crashed": True})
    w.write_block(slice(0, 2), {"ods": np.ones((1, 3, 2))})
    os.kill(os.getpid(), 9)  # before commit
""")


def test_a_crash_before_commit_leaves_the_old_result(tmp_path):
    path = tmp_path / "c.sldv"
    c = _campaign(path)
    _write(c, seed=1)
    c.close()
    proc = subprocess.run([sys.executable, "-c", _CRASH, str(path)], env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.returncode == -signal.SIGKILL
    with sqlite3.connect(path) as conn:  # the crashed writer's rows are there, uncommitted
        assert conn.execute("SELECT COUNT(*) FROM fusion_runs WHERE committed = 0").fetchone()[0] == 1
    _check(Campaign.open(path).fusion(), 1)
    _check(Campaign.load(path).fusion(), 1)
    c = Campaign.open(path)
    _write(c, seed=3)  # the next commit clears the leftovers
    _check(c.fusion(), 3)
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(*) FROM fusion_runs").fetchone()[0] == 1


@pytest.mark.parametrize(
    "call, message",
    [
        (
            lambda c, w: w.write_block(slice(0, 5), {"ods": np.zeros((2, 4))}),
            r"array 'ods': its last axis must hold the block's 5 lines; got shape \(2, 4\)",
        ),
        (lambda c, w: w.write_block(slice(0, 5, 2), {"ods": np.zeros(3)}), "non-empty slice with step 1"),
        (lambda c, w: w.write_block(slice(4, 4), {"ods": np.zeros(0)}), "non-empty slice with step 1"),
        (lambda c, w: w.write_block([0, 1], {"ods": np.zeros(2)}), "lines must be a slice"),
        (lambda c, w: w.write_block(slice(0, 2), {}), "non-empty dict"),
        (lambda c, w: w.write_block(slice(0, 2), {"ods": np.array(["a", "b"])}), "must be a numeric"),
        (
            lambda c, w: (
                w.write_block(slice(0, 2), {"ods": np.zeros((3, 2))}),
                w.write_block(slice(2, 4), {"ods": np.zeros((4, 2))}),
            ),
            r"shape \(4,\) \+ lines.*differs",
        ),
        (
            lambda c, w: (
                w.write_block(slice(0, 3), {"ods": np.zeros(3)}),
                w.write_block(slice(2, 4), {"ods": np.zeros(2)}),
            ),
            "lines 2..3 overlap a block already written",
        ),
        (
            lambda c, w: (w.write_block(slice(0, 3), {"ods": np.zeros(3)}), w.commit()),
            "array 'ods': lines 3..4 were not written",
        ),
        (lambda c, w: (w.write_block(slice(0, 5), {"ods": np.zeros(5)}), w.commit(), w.commit()), "has committed"),
        (
            lambda c, w: (w.write_block(slice(0, 5), {"ods": np.zeros(5)}), w.commit(), c.fusion().read("nope")),
            r"no array 'nope' \(arrays: ods\)",
        ),
        (
            lambda c, w: c.fusion_writer(
                placement_ids=["P9"], point_ids=[], frequency_hz=[1.0], point_arrays={}, info={}
            ),
            "no placement 'P9'",
        ),
        (
            lambda c, w: c.fusion_writer(
                placement_ids=["P1"], point_ids=["zz"], frequency_hz=[1.0], point_arrays={}, info={}
            ),
            "no measurement point 'zz'",
        ),
        (
            lambda c, w: c.fusion_writer(
                placement_ids=["P1"], point_ids=[], frequency_hz=[np.nan], point_arrays={}, info={}
            ),
            "frequency_hz must be a non-empty 1-D array of finite numbers",
        ),
        (
            lambda c, w: c.fusion_writer(
                placement_ids=["P1"], point_ids=[], frequency_hz=[1.0], point_arrays={}, info={"x": object()}
            ),
            "fusion info must be JSON-serialisable",
        ),
        (
            lambda c, w: c.fusion_writer(
                placement_ids=["P1"], point_ids=[], frequency_hz=[1.0], point_arrays={"o": np.array([None])}, info={}
            ),
            "point array 'o' must be a numeric",
        ),
    ],
)
@pytest.mark.parametrize("bound", [True, False])
def test_bad_fusion_writes_name_the_problem(tmp_path, bound, call, message):
    c = _campaign(tmp_path / "c.sldv" if bound else None)
    w = c.fusion_writer(placement_ids=["P1"], point_ids=["n0"], frequency_hz=np.arange(5.0), point_arrays={}, info={})
    with pytest.raises(InputError, match=message):
        call(c, w)


def test_a_read_only_campaign_refuses_a_fusion_writer(tmp_path):
    path = tmp_path / "c.sldv"
    _campaign(path).close()
    c = Campaign.open(path, readonly=True)
    with pytest.raises(ReadOnlyCampaignError, match="campaign opened read-only"):
        c.fusion_writer(placement_ids=["P1"], point_ids=["n0"], frequency_hz=[1.0], point_arrays={}, info={})


def test_reading_the_stored_fusion_of_a_closed_campaign_says_so(tmp_path):
    c = _campaign(tmp_path / "c.sldv")
    _write(c, seed=1)
    f = c.fusion()
    c.close()
    with pytest.raises(InputError, match="the campaign was closed; open it again to read its stored fusion"):
        f.read("ods")
    assert f.point_arrays["n_heads"].tolist() == [3] * N_PTS  # read when it was opened


def _written_bytes() -> int:
    # Bytes this process has passed to write()/pwrite() so far (Linux), page cache included.
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("wchar:"):
            return int(line.split()[1])
    raise AssertionError("no wchar in /proc/self/io")


def test_replacing_a_stored_fusion_does_not_rewrite_the_old_one(tmp_path):
    # Debian's SQLite zeroes freed pages (SECURE_DELETE): deleting the old result would journal and
    # rewrite all its pages, three times the result's bytes in all. The campaign's connection turns
    # that off, so replacing a result writes about the new result once.
    n_pts, n_lines = 400, 512
    ids = [str(k) for k in range(n_pts)]
    c = Campaign.create(tmp_path / "big.sldv", point_ids=ids, points=np.zeros((n_pts, 3)))
    for _ in range(3):
        c.add_placement(SCANNER)
    ods = np.random.default_rng(3).normal(size=(n_pts, 3, 2 * n_lines)).view(complex)

    def fuse_once():
        w = c.fusion_writer(
            placement_ids=["P1", "P2", "P3"],
            point_ids=ids,
            frequency_hz=np.arange(1.0, n_lines + 1),
            point_arrays={},
            info={},
        )
        w.write_block(slice(0, n_lines), {"ods": ods})
        w.commit()

    fuse_once()
    before = _written_bytes()
    fuse_once()  # replaces the first: its pages are freed at the commit
    written = _written_bytes() - before
    assert ods.nbytes <= written < 1.5 * ods.nbytes, (written, ods.nbytes)
    assert c.fusion().read("ods").tobytes() == ods.tobytes()
    c.close()


@pytest.mark.parametrize("bound", [True, False])
def test_a_background_writer_stores_the_same(tmp_path, bound):
    before = threading.active_count()
    c = _campaign(tmp_path / "bg.sldv" if bound else None)
    _write(c, seed=4, background=True)  # blocks handed over in any order, each kept exactly
    _check(c.fusion(), 4)
    assert threading.active_count() == before  # the commit ended the writer's thread
    if bound:
        c.close()
        _check(Campaign.open(tmp_path / "bg.sldv").fusion(), 4)


def _background_writer(tmp_path):
    """A campaign file with result 1, the thread count before, and a background writer of result 2."""
    path = tmp_path / "bg.sldv"
    c = _campaign(path)
    _write(c, seed=1)
    return path, c, threading.active_count(), _writer(c, 2, background=True)


def _lines(seed: int, a: int, b: int) -> dict:
    ods, cond = _truth(seed)
    return {"ods": ods[..., a:b], "condition": cond[:, a:b]}


def test_a_background_write_s_error_is_raised_by_the_next_call(tmp_path):
    path, c, before, w = _background_writer(tmp_path)
    w.write_block(slice(0, 10), _lines(2, 0, 10))
    w.flush()  # stored
    other = Campaign.open(path)
    _write(other, seed=3)  # another fusion commits meanwhile: its commit deletes w's run
    other.close()
    w.write_block(slice(10, N_LINES), _lines(2, 10, N_LINES))  # handed over; fails there
    with pytest.raises(
        InputError,
        match=r"^this fusion was deleted by a later fusion committed meanwhile; "
        r"run it again$",
    ):
        w.commit()
    assert threading.active_count() == before
    _check(c.fusion(), 3)
    _write(c, seed=5)  # the campaign goes on: the next fusion commits and clears what w left
    _check(Campaign.open(path).fusion(), 5)
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(DISTINCT gen) FROM fusion_arrays").fetchone()[0] == 1


def test_an_aborted_background_writer_leaves_the_earlier_result(tmp_path):
    path, c, before, w = _background_writer(tmp_path)
    w.write_block(slice(0, 20), _lines(2, 0, 20))
    w.abort()  # waits for that write, then stops the thread
    w.abort()  # twice is harmless
    assert threading.active_count() == before
    with pytest.raises(InputError, match=r"^this fusion writer has committed or aborted; start another"):
        w.write_block(slice(20, N_LINES), _lines(2, 20, N_LINES))
    _check(c.fusion(), 1)
    _check(Campaign.open(path).fusion(), 1)
    _write(c, seed=6, background=True)
    _check(c.fusion(), 6)
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(*) FROM fusion_runs").fetchone()[0] == 1


def _encoded_on(monkeypatch, fail_at=None) -> list:
    """Small rows (several a block); each encoding records its thread and lines; ``fail_at`` raises there."""
    from sldv_core.campaign import _fusion_store as _campaign_fusion_store
    from sldv_core.campaign import _store as _campaign_store

    monkeypatch.setattr(_campaign_fusion_store, "PIECE_BYTES", N_PTS * 3 * 16 * 4)  # 4 lines of "ods" a row
    encode, seen = _campaign_store.encode_array_buffer, []

    def recording(a):
        seen.append((threading.current_thread().name, a.shape))
        if len(seen) == fail_at:
            raise MemoryError("no memory for this row")
        return encode(a)

    monkeypatch.setattr(_campaign_store, "encode_array_buffer", recording)
    return seen


def test_a_background_writer_encodes_its_rows_on_a_thread_of_their_own(tmp_path, monkeypatch):
    # The writer inserts one row while the next is encoded: the rows still arrive whole and in order.
    path, c, before, _ = _background_writer(tmp_path)
    c.close()
    c = Campaign.open(path)
    seen = _encoded_on(monkeypatch)
    _write(c, seed=7, background=True)
    _check(c.fusion(), 7)
    assert threading.active_count() == before
    assert all(name.startswith("sldv-fusion-encoder") for name, _ in seen)
    ods_rows = [shape[-1] for _, shape in seen if len(shape) == 3]  # blocks of 10, 26, 1 and 13 lines
    assert sorted(ods_rows) == [1, 1, 2, 2] + [4] * 11 and len(seen) == 20  # "condition": 5 rows


def test_an_error_encoding_a_row_is_raised_and_the_earlier_result_stays(tmp_path, monkeypatch):
    path, c, before, w = _background_writer(tmp_path)
    _encoded_on(monkeypatch, fail_at=2)
    w.write_block(slice(0, N_LINES), _lines(2, 0, N_LINES))
    with pytest.raises(MemoryError, match="^no memory for this row$"):
        w.commit()
    assert threading.active_count() == before  # both threads stopped
    _check(c.fusion(), 1)
    with sqlite3.connect(path) as conn:  # the failed block's transaction was rolled back whole
        assert conn.execute("SELECT COUNT(*) FROM fusion_arrays WHERE gen = 2 AND line0 >= 0").fetchone()[0] == 0
    _write(c, seed=8, background=True)
    _check(Campaign.open(path).fusion(), 8)


def test_a_background_writer_whose_file_was_replaced_says_so(tmp_path):
    path, c, _, w = _background_writer(tmp_path)
    other = tmp_path / "other.sldv"
    _campaign(other).close()
    os.replace(other, path)  # the name now points at another file: the worker opens by name
    w.write_block(slice(0, N_LINES), _lines(2, 0, N_LINES))
    with pytest.raises(
        CampaignWriteError,
        match=r"bg.sldv: the campaign file was moved or replaced during the "
        r"fusion; run it again$",
    ):
        w.commit()
    assert Campaign.open(path).fusion() is None  # nothing went into the file that took its name


def test_rows_of_one_array_that_differ_in_shape_are_named_not_joined():
    from sldv_core.campaign._fusion_store import memory_fusion
    from sldv_core.exceptions import FileFormatError

    blocks = {"ods": [(0, 2, np.zeros((7, 3, 2), complex)), (2, 4, np.zeros((6, 3, 2), complex))]}
    f = memory_fusion(["P1"], [f"n{k}" for k in range(7)], np.arange(4.0), {}, {}, blocks)
    np.testing.assert_array_equal(f.read("ods", slice(0, 2)), 0)  # the first row alone reads
    with pytest.raises(
        FileFormatError,
        match=r"^damaged campaign file: the rows of fused array 'ods' differ in "
        r"shape or type \(\(6, 3\), complex128 after \(7, 3\), complex128\)$",
    ):
        f.read("ods")
