"""Reading ``measurements`` rows back as :class:`~sldv_core.campaign.Measurement` objects, a batch at a time.

A campaign of 300 000 single-line spectra spent about 15 µs a row in Python when
each row was decoded on its own: formatting its CRC texts, two numpy calls for
its values and two for its inputs. :func:`decode_rows` makes the same checks on
each row, in the same order, in one tight loop (the parts of the CRC texts that
rows share are formatted once, the shared JSON decoded once), then builds the values and
inputs of the whole batch with one numpy call per kind of row; each
measurement's arrays are rows of those arrays (writable as before; no two
measurements share bytes, though a batch's array lives while any of its rows does).
A run of rows of one bulk append (what most of a big campaign is) is checked
whole first (:func:`_one_append`: the fields they share once, the CRC texts by
one comprehension and C-level maps); a run that fails any check goes through
the row loop, which names the row.

The checks and their errors are those of the former row-by-row reader exactly: a
row is refused at the first check it fails, and the first refused row of a batch
is the one named.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import itertools
import operator
from collections.abc import Callable, Iterator

import numpy as np

from ..exceptions import FileFormatError
from . import _store as store
from ._records import Measurement

__all__ = ["decode_rows", "paused_gc", "runs_of"]

_CHUNKS = "SELECT seq, chunk, data, crc FROM measurement_chunks WHERE seq BETWEEN ? AND ? ORDER BY seq, chunk"
_CACHE = 4096  # distinct JSON documents kept decoded (a bulk append gives all its rows the same one)


def _what(pid, ptid) -> str:
    return f"measurement of point {ptid!r} from placement {pid!r}"


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector for the block (restored after; never hold it across a yield).

    Reading allocates a few objects a measurement, none of them in a cycle; the
    collector's passes over them, and over every measurement already loaded, were
    a quarter of a whole load's time.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _damaged(source: str, pid, ptid, problem: str) -> FileFormatError:
    return FileFormatError(f"{source}: damaged campaign file: {_what(pid, ptid)} {problem}")


class _Chunks:
    """The value chunks of the rows of one batch (read once, when the first row with chunks needs them)."""

    def __init__(self, conn, lo: int, hi: int):
        self.conn, self.lo, self.hi = conn, lo, hi
        self.by_seq: dict | None = None

    def of(self, seq: int) -> list:
        if self.by_seq is None:
            self.by_seq = {}
            for s, chunk, data, c in self.conn.execute(_CHUNKS, (self.lo, self.hi)):
                self.by_seq.setdefault(s, []).append((chunk, data, c))
        return self.by_seq.get(seq, [])


def _chunked_raw(chunks: list, seq, head, what: str, source: str) -> bytes:
    """The raw bytes of a whole measurement: its head and its chunks, each checked (its length is checked after)."""
    parts = [head]
    for k, (chunk, data, c) in enumerate(chunks, start=1):
        if chunk != k or c != store.record_crc(f"{seq}|{chunk}", data):
            raise store.bad_crc(source, f"{what} (lines from {k * store.CHUNK_LINES})")
        parts.append(data)
    return b"".join(parts)


def decode_rows(conn, rows: list, source: str, axis: Callable, docs: dict, crcs: store.RowCrcs) -> list[Measurement]:
    """The checked measurements of ``rows`` (``MEASUREMENT_COLUMNS``, in increasing ``seq``).

    Parameters
    ----------
    conn : sqlite3.Connection
        The file the rows come from (their value chunks are read from it).
    rows : list of tuple
        The rows, in increasing ``seq``.
    source : str
        The file's name, for messages.
    axis : callable
        ``axis(axis_id)``: the shared frequency axis of that id (it checks and reads it).
    docs : dict
        Decoded JSON documents by their text, kept across batches (cleared when it grows large).
    crcs : RowCrcs
        The CRC texts rows share, kept across batches.

    Returns
    -------
    list of Measurement
        In the order of ``rows``.

    Raises
    ------
    FileFormatError
        The first row that fails a check, named by its placement and point ids, as
        the row-by-row reader named it.
    """
    if not rows:
        return []
    with paused_gc():
        return _checked(conn, rows, source, axis, docs, crcs)


def _checked(conn, rows: list, source: str, axis: Callable, docs: dict, crcs: store.RowCrcs) -> list[Measurement]:
    fast = _one_append(rows, axis, docs)
    if fast is not None:
        return fast
    chunks = _Chunks(conn, rows[0][0], rows[-1][0])
    runs = runs_of(rows, _SHARED)
    if len(runs) == 1:
        return _row_by_row(chunks, rows, source, axis, docs, crcs)
    # Rows of several appends: each run of one append checked whole, the others row by row, in order
    # (so the first row refused is still the first of the batch).
    out: list = []
    for run in runs:
        fast = _one_append(run, axis, docs) if len(run) >= _MIN_RUN else None
        out += fast if fast is not None else _row_by_row(chunks, run, source, axis, docs, crcs)
    return out


_SHARED = operator.itemgetter(1, 3, 4, 5, 6, 8)  # placement, kind, type, length, axis, JSON: one append's
_MIN_RUN = 8  # shorter runs are checked row by row (the whole-batch checks cost a few calls a batch)


def runs_of(rows: list, key: Callable) -> list[list]:
    """``rows`` cut into runs of consecutive rows with equal ``key``."""
    return [list(run) for _, run in itertools.groupby(rows, key)]


def _row_by_row(chunks: _Chunks, rows: list, source: str, axis: Callable, docs: dict, crcs) -> list[Measurement]:
    dtypes, chunk_lines = store.DTYPES, store.CHUNK_LINES
    value_crc, row_crc = crcs.value_crc, crcs.row_crc
    axes: dict = {}
    out, raws, ibs, with_inputs = [], [], [], []
    first, mixed = rows[0][4:6], False  # (code, n) of the first row, and whether the rows differ in it
    for seq, pid, ptid, kind, code, n, axis_id, ib, doc, head, rb, vc, c in rows:
        # 1. The row's CRCs (check_measurement_row): the value CRC, then the rest of the row.
        if vc != value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head) or c != row_crc(seq, vc, doc, rb):
            raise store.bad_crc(source, _what(pid, ptid))
        # 2. Its value type, then its values (head and chunks) whole.
        dt = dtypes.get(code)
        if dt is None:
            store.value_dtype(code, _what(pid, ptid), source)
        n_chunks = -(-n // chunk_lines)
        if n_chunks > 1:
            raw = _chunked_raw(chunks.of(seq), seq, head, _what(pid, ptid), source)
            got = len(chunks.of(seq)) + 1
        else:
            raw, got = head, 1
        if got != n_chunks or len(raw) != n * dt.itemsize:
            raise _damaged(source, pid, ptid, f"is missing some of its {n} values")
        # 3. Its JSON document, its kind and axis, its inputs, its reference.
        d = docs.get(doc)
        if d is None:
            if len(docs) > _CACHE:
                docs.clear()
            d = store.decode_json(doc, _what(pid, ptid), source)
            if not isinstance(d, dict) or not isinstance(d.get("meta", {}), dict):
                raise _damaged(source, pid, ptid, "has a malformed record")
            d = docs[doc] = (d.get("sample_rate_hz"), d.get("meta"), d.get("time_utc", ""))
        if kind == "spectrum" and axis_id is not None:
            freq = axes.get(axis_id)
            if freq is None:
                freq = axes[axis_id] = axis(axis_id)
        elif kind == "time" and axis_id is None and code == "f8":
            freq = None
        else:
            raise _damaged(source, pid, ptid, f"is of kind {kind!r} with axis {axis_id}")
        if ib is not None:
            if len(ib) != 16:
                raise _damaged(source, pid, ptid, "has malformed scanner inputs")
            ibs.append(ib)
            with_inputs.append(len(out))
        rate, meta, time_utc = d
        # (its values and inputs are set below, for the whole batch at once)
        out.append(
            Measurement(
                pid,
                ptid,
                raw,
                freq,
                rate,
                None if rb is None else store.decode_array(rb, _what(pid, ptid), source),
                None,
                copy.deepcopy(meta) if meta else {},
                time_utc,
            )
        )
        raws.append(raw)
        if not mixed and (code != first[0] or n != first[1]):
            mixed = True
    for m, value in zip(out, _values(rows, raws, first, mixed)):
        m.value = value
    if ibs:
        for at, value in zip(with_inputs, np.frombuffer(b"".join(ibs), "<f8").reshape(-1, 2).astype(float)):
            out[at].inputs = value
    return out


def _one_append(rows: list, axis: Callable, docs: dict) -> list[Measurement] | None:
    """The measurements of rows that one bulk append of one-chunk values wrote, checked a whole batch at once.

    The same checks as the row loop of :func:`_checked`, made on the whole batch:
    every row's two CRCs (``store.batch_value_crcs`` and ``store.batch_row_crcs``:
    the texts of ``value_crc`` and ``row_crc``, what the rows share formatted
    once), its type, its length, its JSON, kind and axis, its inputs. None when
    the rows are not such a batch or any of them fails a check: the row loop then
    makes the checks again, row by row, and names the first row refused.
    """
    seqs, pids, ptids, kinds, codes, ns, axis_ids, ibs, jdocs, heads, rbs, vcs, cs = zip(*rows)
    # Fields the rows share: one value of one type each (equal values of one type format alike).
    for col in (pids, kinds, codes, ns, axis_ids, jdocs):
        if len(set(col)) != 1 or len(set(map(type, col))) != 1:
            return None
    pid, kind, code, n, axis_id, doc = pids[0], kinds[0], codes[0], ns[0], axis_ids[0], jdocs[0]
    dt = store.DTYPES.get(code) if isinstance(code, str) else None
    if dt is None or type(n) is not int or not 1 <= n <= store.CHUNK_LINES or not isinstance(doc, str):
        return None
    if rbs.count(None) != len(rbs) or set(map(type, heads)) != {bytes} or len(heads[0]) != n * dt.itemsize:
        return None
    if ibs[0] is not None and len(ibs[0]) != 16:  # (batch_value_crcs checks they are all alike)
        return None
    # 1. Every row's CRCs.
    got = store.batch_value_crcs(seqs, pid, ptids, kind, code, n, axis_id, ibs, heads)
    if got is None or got != list(vcs) or store.batch_row_crcs(seqs, got, doc) != list(cs):
        return None
    # 2.-3. Its JSON document, its kind and axis (shared); inputs and lengths were checked with the CRCs.
    d = docs.get(doc)
    if d is None:
        try:
            d = store.decode_json(doc, "", "")
        except FileFormatError:
            return None
        if not isinstance(d, dict) or not isinstance(d.get("meta", {}), dict):
            return None
        if len(docs) > _CACHE:
            docs.clear()
        d = docs[doc] = (d.get("sample_rate_hz"), d.get("meta"), d.get("time_utc", ""))
    if kind == "spectrum" and axis_id is not None:
        try:
            freq = axis(axis_id)
        except FileFormatError:
            return None
    elif kind == "time" and axis_id is None and code == "f8":
        freq = None
    else:
        return None
    rate, meta, time_utc = d
    k = len(rows)
    values = list(_as_values(b"".join(heads), code, k, n))
    if ibs[0] is None:
        inputs = itertools.repeat(None, k)
    else:
        inputs = list(np.frombuffer(b"".join(ibs), "<f8").reshape(-1, 2).astype(float))
    metas = [copy.deepcopy(meta) for _ in range(k)] if meta else [{} for _ in range(k)]
    rep = itertools.repeat
    return list(
        map(
            Measurement,
            rep(pid, k),
            ptids,
            values,
            rep(freq, k),
            rep(rate, k),
            rep(None, k),
            inputs,
            metas,
            rep(time_utc, k),
        )
    )


def _values(rows: list, raws: list, first: tuple, mixed: bool) -> list:
    """Each row's values, decoded with one numpy call per (type, length): rows of one array per group."""
    if not mixed:
        return list(_as_values(b"".join(raws), first[0], len(raws), first[1]))
    groups: dict = {}
    for i, row in enumerate(rows):
        groups.setdefault((row[4], row[5]), []).append(i)
    out: list = [None] * len(rows)
    for (code, n), at in groups.items():
        for i, value in zip(at, _as_values(b"".join([raws[i] for i in at]), code, len(at), n)):
            out[i] = value
    return out


def _as_values(data: bytes, code: str, rows: int, n: int) -> np.ndarray:
    # A copy in the native type (frombuffer alone would be a read-only view of the row's bytes)
    return np.frombuffer(data, store.DTYPES[code]).reshape(rows, n).astype(complex if code == "c16" else float)
