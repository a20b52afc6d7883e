"""Scan status records (to measure, failed with its reason, hidden, out of range) and reading what is new."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from sldv_core import Campaign, FileFormatError, InputError, Scanner


def _campaign(path=None, n=4):
    ids = [f"p{i}" for i in range(n)]
    kw = {"point_ids": ids, "points": np.arange(3 * n, dtype=float).reshape(n, 3)}
    c = Campaign.create(path, **kw) if path is not None else Campaign(**kw)
    c.add_placement(Scanner.from_preset("chen-zhu-2016"), placement_id="P1")
    return c


@pytest.mark.parametrize("on_file", [True, False])
def test_status_records_are_read_back_and_a_later_one_replaces_the_earlier(tmp_path, on_file):
    c = _campaign(tmp_path / "run.sldv" if on_file else None)
    c.record_scan_status("P1", {"p0": ("to measure", ""), "p1": ("to measure", None), "p2": ("hidden", "hidden x")})
    first, mark = c.scan_status()
    assert first == {
        ("P1", "p0"): ("to measure", ""),
        ("P1", "p1"): ("to measure", ""),
        ("P1", "p2"): ("hidden", "hidden x"),
    }
    c.record_scan_status("P1", {"p1": ("failed", "signal not OK (level 0 %)")})
    if on_file:
        new, mark2 = c.scan_status(after=mark)
        assert new == {("P1", "p1"): ("failed", "signal not OK (level 0 %)")} and mark2 > mark
        assert c.scan_status(after=mark2) == ({}, mark2)
    everything, _ = c.scan_status()
    assert everything[("P1", "p1")] == ("failed", "signal not OK (level 0 %)") and len(everything) == 3
    c.close()


def test_a_bad_status_or_an_unknown_point_writes_nothing(tmp_path):
    c = _campaign(tmp_path / "run.sldv")
    with pytest.raises(InputError, match=r"point 'p0': scan status must be one of to measure, failed, hidden, "):
        c.record_scan_status("P1", {"p1": ("to measure", ""), "p0": ("lost", "")})
    with pytest.raises(InputError, match="no measurement point 'zz' in this campaign"):
        c.record_scan_status("P1", {"zz": ("failed", "x")})
    with pytest.raises(InputError, match="no placement 'P9'"):
        c.record_scan_status("P9", {"p0": ("failed", "x")})
    assert c.scan_status() == ({}, 0)
    c.close()


def test_a_file_without_records_reads_none_and_a_read_only_handle_sees_what_a_writer_records(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path).close()
    with sqlite3.connect(path) as db:  # what sldv before the records wrote: no table at all
        assert not db.execute("SELECT name FROM sqlite_master WHERE name = 'scan_status'").fetchall()
    reader = Campaign.open(path, readonly=True)
    assert reader.scan_status() == ({}, 0)
    with Campaign.open(path) as writer:
        writer.record_scan_status("P1", {"p3": ("out of range", "outside the scanner limits")})
    assert reader.scan_status()[0] == {("P1", "p3"): ("out of range", "outside the scanner limits")}
    reader.close()
    Campaign.load(path)  # the integrity check passes with the table in the file


def test_a_damaged_record_is_a_file_format_error_naming_it(tmp_path):
    path = tmp_path / "run.sldv"
    with _campaign(path) as c:
        c.record_scan_status("P1", {"p2": ("failed", "no signal")})
    with sqlite3.connect(path) as db:
        db.execute("UPDATE scan_status SET reason = 'fine'")
    with Campaign.open(path, readonly=True) as c, pytest.raises(FileFormatError) as err:
        c.scan_status()
    assert str(err.value) == (
        f"{path}: damaged campaign file (the scan status of point 'p2' from placement 'P1' fails its checksum)"
    )


@pytest.mark.parametrize("on_file", [True, False])
def test_measurements_since_gives_each_new_one_once(tmp_path, on_file):
    c = _campaign(tmp_path / "run.sldv" if on_file else None, n=3000)
    assert c.measurements_since(0)[0] == []
    ids = c.point_ids
    c.append_measurements("P1", ids[:2500], np.ones((2500, 1)) * 1j, frequency_hz=[45.0])
    got, mark = c.measurements_since(0)  # more rows than one read takes
    assert [m.point_id for m in got] == ids[:2500]
    c.append_measurement("P1", ids[2500], [2j], frequency_hz=[45.0])
    c.append_measurement("P1", ids[0], [3j], frequency_hz=[45.0], replace=True)
    got, mark = c.measurements_since(mark)
    assert [(m.point_id, complex(m.value[0])) for m in got] == [(ids[2500], 2j), (ids[0], 3j)]
    assert c.measurements_since(mark) == ([], mark)
    with pytest.raises(InputError, match="mark must be a whole number >= 0; got -1"):
        c.measurements_since(-1)
    c.close()
