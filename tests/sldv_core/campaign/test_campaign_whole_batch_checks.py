"""Batches of one bulk append are checked whole: the same contents and the same errors as the row-by-row checks."""

from __future__ import annotations

import re
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.campaign import Campaign
from sldv_core.campaign import _bulk as bulk
from sldv_core.campaign import _rowread as rowread
from sldv_core.campaign import _stack as stack
from sldv_core.campaign import _store as store
from sldv_core.exceptions import FileFormatError, InputError
from sldv_core.pose import Scanner

SCANNER = Scanner.from_preset("chen-zhu-2016")
N = 60  # points per bulk append


def _campaign(path):
    """Bulk appends of short values (one stored chunk each, the whole-batch path) of every kind, and single rows."""
    gen = np.random.default_rng(7)
    ids = [f"p{k}" for k in range(N - 2)] + ["Punkt-ä", "点 7"]  # non-ASCII ids too
    c = Campaign.create(path, overwrite=True, point_ids=ids, points=gen.normal(size=(N, 3)))
    p1, p2, p3, p4 = (c.add_placement(SCANNER, placement_id=p) for p in ("P1", "P2", "P3", "P4"))
    c.append_measurements(
        p1,
        ids,
        gen.normal(size=(N, 1)) + 1j * gen.normal(size=(N, 1)),
        frequency_hz=[45.0],
        inputs=gen.normal(size=(N, 2)),
    )
    c.append_measurements(p2, ids, gen.normal(size=(N, 256)) + 0j, frequency_hz=np.arange(256.0), meta={"run": [1, 2]})
    c.append_measurements(p3, ids, gen.normal(size=(N, 40)), sample_rate_hz=512.0, inputs=gen.normal(size=(N, 2)))
    c.append_measurements(p4, ids[:30], gen.normal(size=(30, 1)) + 1j, frequency_hz=[45.0])
    for p in ids[30:]:  # and single rows after them
        c.append_measurement(p4, p, gen.normal(size=1) + 1j, frequency_hz=[45.0], inputs=gen.normal(size=2))
    c.close()
    return path


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    return _campaign(tmp_path_factory.mktemp("whole") / "run.sldv")


def _row_by_row(monkeypatch) -> None:
    monkeypatch.setattr(rowread, "_one_append", lambda *a: None)
    monkeypatch.setattr(stack._FileStack, "_one_append", lambda *a: None)


def _counted(monkeypatch) -> list:
    """Count the batches the whole-batch checks accepted."""
    taken = []
    fast_rows, fast_stack = rowread._one_append, stack._FileStack._one_append

    def rows(*a):
        out = fast_rows(*a)
        taken.append(out is not None)
        return out

    def heads(*a):
        out = fast_stack(*a)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(rowread, "_one_append", rows)
    monkeypatch.setattr(stack._FileStack, "_one_append", heads)
    return taken


def _contents(path, batch: int) -> dict:
    """Everything load, iter_measurements and iter_stack give, as bytes and plain values."""

    def of(m):
        arrays = (m.value, m.frequency_hz, m.reference, m.inputs)
        return (
            m.placement_id,
            m.point_id,
            [None if a is None else (a.dtype.str, a.shape, a.tobytes(), a.flags.writeable) for a in arrays],
            m.sample_rate_hz,
            m.meta,
            m.time_utc,
        )

    out = {"load": [of(m) for m in Campaign.load(path).measurements]}
    with Campaign.open(path, readonly=True) as c:
        out["iter"] = [of(m) for m in c.iter_measurements(batch=batch)]
        out["stack"] = [
            (b.lines, b.values.tobytes(), b.inputs.tobytes())
            for b in c.iter_stack(placement_ids=["P1", "P4"], lines_per_block=None)
        ]
    return out


@pytest.mark.parametrize("rows_per_read", [1, 7, 1024])
def test_the_whole_batch_checks_give_the_contents_of_the_row_by_row_checks(written, monkeypatch, rows_per_read):
    monkeypatch.setattr(bulk, "_ROWS_PER_READ", rows_per_read)
    with monkeypatch.context() as mp:
        _row_by_row(mp)
        want = _contents(written, rows_per_read)
    taken = _counted(monkeypatch)
    got = _contents(written, rows_per_read)
    assert sum(taken) >= 3  # the whole-batch path read batches (the row loop the rest)
    assert got == want
    assert len(got["load"]) == 3 * N + N and got["load"] == got["iter"]
    # the meta of each measurement is its own copy
    ms = Campaign.load(written).measurements
    a, b = (m for m in ms if m.placement_id == "P2" and m.point_id in ("p0", "p1"))
    a.meta["run"].append(3)
    assert b.meta == {"run": [1, 2]}


def _damage(path, seq: int, how: str) -> None:
    conn = sqlite3.connect(path)
    names = [c.strip() for c in store.MEASUREMENT_COLUMNS.split(",")]
    f = dict(
        zip(
            names,
            conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements WHERE seq = ?", (seq,)).fetchone(),
        )
    )
    if how == "head":
        b = bytearray(f["head"])
        b[len(b) // 2] ^= 0x10
        conn.execute("UPDATE measurements SET head = ? WHERE seq = ?", (bytes(b), seq))
    elif how == "inputs":
        conn.execute("UPDATE measurements SET inputs = ? WHERE seq = ?", (b"\x01" + f["inputs"][1:], seq))
    elif how == "doc":
        conn.execute("UPDATE measurements SET doc = doc || ' ' WHERE seq = ?", (seq,))
    elif how == "crc":
        conn.execute("UPDATE measurements SET crc = crc + 1 WHERE seq = ?", (seq,))
    else:  # a field changed with both CRCs made good: the later checks refuse it
        column, value = how
        f[column] = value
        vc = store.value_crc(
            seq,
            f["placement_id"],
            f["point_id"],
            f["kind"],
            f["dtype"],
            f["n_lines"],
            f["axis_id"],
            f["inputs"],
            f["head"],
        )
        rc = store.row_crc(seq, vc, f["doc"], f["reference"])
        conn.execute(
            f"UPDATE measurements SET {column} = ?, value_crc = ?, crc = ? WHERE seq = ?", (value, vc, rc, seq)
        )
    conn.commit()
    conn.close()


def _load(path):
    Campaign.load(path)


def _iterate(path):
    with Campaign.open(path, readonly=True) as c:
        list(c.iter_measurements(batch=256))


def _stack(path):
    with Campaign.open(path, readonly=True) as c:
        list(c.iter_stack(placement_ids=["P1"]))


def _errors(path) -> list:
    """What load, iter_measurements and iter_stack say (type and message), None for no error."""
    out = []
    for read in (_load, _iterate, _stack):
        try:
            read(path)
            out.append(None)
        except (FileFormatError, InputError) as exc:
            out.append(f"{type(exc).__name__}: {exc}")
    return out


CASES = {
    "head": "checksum mismatch in measurement of point 'p{k}' from placement 'P1'",
    "inputs": "checksum mismatch in measurement of point 'p{k}' from placement 'P1'",
    "doc": "checksum mismatch in measurement of point 'p{k}' from placement 'P1'",
    "crc": "checksum mismatch in measurement of point 'p{k}' from placement 'P1'",
    ("dtype", "i4"): "measurement of point 'p{k}' from placement 'P1' has unknown value type 'i4'",
    ("n_lines", 2): "measurement of point 'p{k}' from placement 'P1' is missing some of its 2 values",
    ("inputs", b"\x00" * 8): "measurement of point 'p{k}' from placement 'P1' has malformed scanner inputs",
    ("doc", "[1]"): "measurement of point 'p{k}' from placement 'P1' has a malformed record",
    ("kind", "time"): r"measurement of point 'p{k}' from placement 'P1' is of kind 'time' with axis \d+",
}


@pytest.mark.parametrize("how", list(CASES), ids=str)
@pytest.mark.parametrize("k", [0, 29, 57])
def test_a_damaged_row_of_a_whole_batch_gives_the_row_by_row_error(tmp_path, monkeypatch, how, k):
    path = _campaign(tmp_path / "run.sldv")
    with sqlite3.connect(path) as conn:
        (seq,) = conn.execute(
            "SELECT seq FROM measurements WHERE placement_id = 'P1' AND point_id = ?", (f"p{k}",)
        ).fetchone()
    _damage(path, seq, how)
    got = _errors(path)
    with monkeypatch.context() as mp:
        _row_by_row(mp)
        assert got == _errors(path)  # the very same error and message, or the same absence of one
    message = f"^FileFormatError: {re.escape(str(path))}: damaged campaign file: " + CASES[how].format(k=k) + "$"
    assert re.match(message, got[0]) and re.match(message, got[1]), got
    if how in ("head", "inputs"):  # streaming checks the value CRC of every row it uses
        assert re.match(message, got[2]), got


texts = st.text(max_size=6) | st.text(st.sampled_from(["a", "é", "\udcff", "{", "}", "%", "|", ":"]), max_size=4)


@settings(max_examples=150, deadline=None)
@given(
    seqs=st.lists(st.integers(0, 2**63), min_size=1, max_size=8),
    pid=texts,
    ptid_list=st.lists(texts, min_size=8, max_size=8),
    kind=st.sampled_from(["spectrum", "time", "x{}%s"]),
    code=st.sampled_from(["c16", "f8"]),
    n=st.integers(-2, 10**6),
    axis_id=st.one_of(st.none(), st.integers(0, 10**6)),
    ilen=st.sampled_from([None, 0, 16, 17]),
    hlen=st.sampled_from([0, 16, 4096]),
    doc=texts,
    data=st.data(),
)
def test_the_batch_crcs_are_those_of_the_definitions(
    seqs, pid, ptid_list, kind, code, n, axis_id, ilen, hlen, doc, data
):
    k = len(seqs)
    ptids = ptid_list[:k]
    ibs = [None if ilen is None else data.draw(st.binary(min_size=ilen, max_size=ilen)) for _ in range(k)]
    heads = [data.draw(st.binary(min_size=hlen, max_size=hlen)) for _ in range(k)]
    want = [store.value_crc(s, pid, p, kind, code, n, axis_id, ib, h) for s, p, ib, h in zip(seqs, ptids, ibs, heads)]
    assert store.batch_value_crcs(seqs, pid, ptids, kind, code, n, axis_id, ibs, heads) == want
    assert store.batch_row_crcs(seqs, want, doc) == [store.row_crc(s, v, doc, None) for s, v in zip(seqs, want)]
    if k > 1:  # rows unlike in their inputs or head lengths are not batched (the caller checks them row by row)
        mixed = [None] + [b"\x00" * 16] * (k - 1)
        assert store.batch_value_crcs(seqs, pid, ptids, kind, code, n, axis_id, mixed, heads) is None
        longer = heads[:-1] + [heads[-1] + b"\x00"]
        assert store.batch_value_crcs(seqs, pid, ptids, kind, code, n, axis_id, ibs, longer) is None
