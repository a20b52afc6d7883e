"""The measurements of a campaign: appending one or many, and reading them back.

:class:`Measurements` is the part of :class:`sldv_core.campaign.Campaign` that
keeps its measurements. Without a store (an unbound campaign) they are held in
memory; given a :class:`~sldv_core.campaign._filestore.CampaignStore`, each
append is written through in one of the store's transactions and measurements
are read from the file when asked, so that opening stays fast and memory stays
small at any size. The campaign checks the placement and point ids first.
"""

from __future__ import annotations

import dataclasses
import sqlite3

import numpy as np

from .. import validation as v
from ..exceptions import DuplicateMeasurementError, InputError, ShapeMismatchError
from . import _rowread as rowread
from . import _store as store
from ._filestore import CampaignStore
from ._records import Measurement, now_utc

__all__ = ["Measurements", "put_memory_measurements", "check_bulk", "duplicate"]

_ROWS_PER_INSERT = 4096  # measurements encoded per executemany: bounds the memory of a big save or bulk append
_ROWS_PER_READ = 1024  # measurements checked and decoded together by a whole read (load, all)


def _doc(sample_rate_hz, meta, time_utc) -> str:
    # Inputs are a column of their own (read by iter_stack without decoding JSON).
    return store.encode_json({"sample_rate_hz": sample_rate_hz, "meta": meta, "time_utc": time_utc})


def _inputs_bytes(inputs) -> bytes | None:
    return None if inputs is None else np.asarray(inputs, dtype="<f8").tobytes()


def _insert(conn, rows, chunks) -> None:
    conn.executemany(store.INSERT_MEASUREMENT, rows)
    if chunks:
        conn.executemany(store.INSERT_CHUNK, chunks)


def _measurement_row(seq, m: Measurement, axis_id):
    code = store.dtype_code(m.value)
    raw = np.ascontiguousarray(m.value, dtype=store.DTYPES[code]).tobytes()
    return store.measurement_rows(
        store.MeasurementRow(
            seq=seq,
            pid=m.placement_id,
            ptid=m.point_id,
            kind=m.kind,
            code=code,
            n=len(m.value),
            axis_id=axis_id,
            ib=_inputs_bytes(m.inputs),
            doc=_doc(m.sample_rate_hz, m.meta, m.time_utc),
            raw=raw,
            rb=store.encode_array(m.reference),
        )
    )


def put_memory_measurements(conn, measurements) -> None:
    """Write in-memory measurements (in their order) and their frequency axes to a new file."""
    axis_of: dict[int, int] = {}  # id(shared axis array) -> axis id in the new file
    rows, chunks = [], []
    for seq, m in enumerate(measurements, start=1):
        axis_id = None
        if m.frequency_hz is not None:
            key = id(m.frequency_hz)
            if key not in axis_of:
                axis_of[key] = store.axis_id_for(conn, store.encode_array(m.frequency_hz))
            axis_id = axis_of[key]
        row, ch = _measurement_row(seq, m, axis_id)
        rows.append(row)
        chunks.extend(ch)
        if len(rows) >= _ROWS_PER_INSERT:
            _insert(conn, rows, chunks)
            rows, chunks = [], []
    _insert(conn, rows, chunks)


def check_bulk(pts, values, frequency_hz, sample_rate_hz, inputs, reference):
    """The arrays of a bulk append, checked and converted: (values, frequency, rate, inputs, reference)."""
    n = len(pts)
    try:
        vals = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise InputError(f"values must be numeric ({exc})") from None
    if vals.dtype.kind not in "iufc":
        raise InputError(f"values must be numeric; got dtype {vals.dtype}")
    if vals.ndim != 2 or vals.shape[0] != n or vals.shape[1] == 0:
        raise ShapeMismatchError(f"values must have shape (n_points, n_lines) = ({n}, n_lines); got {vals.shape}")
    vals = vals.astype(complex if vals.dtype.kind == "c" else float, copy=False)
    bad = ~np.isfinite(vals).all(axis=1)
    if bad.any():
        raise InputError(f"values of point {pts[int(np.argmax(bad))]!r} contain NaN or infinity")
    if (frequency_hz is None) == (sample_rate_hz is None):
        raise InputError("give exactly one of frequency_hz (spectra) or sample_rate_hz (time series)")
    freq = rate = None
    if frequency_hz is not None:
        freq = v.as_array(np.array(frequency_hz, dtype=float, ndmin=1), "frequency_hz")
        if freq.shape != vals.shape[1:]:
            raise ShapeMismatchError(f"frequency_hz has shape {freq.shape}; values have {vals.shape[1]} lines")
        freq.flags.writeable = False
    else:
        rate = v.positive(sample_rate_hz, "sample_rate_hz")
        if vals.dtype.kind == "c":
            raise InputError("time series must be real; complex amplitudes need frequency_hz")
    inp = None
    if inputs is not None:
        inp = v.as_array(inputs, "inputs")
        if inp.shape != (n, 2):
            raise ShapeMismatchError(f"inputs must have shape ({n}, 2); got {inp.shape}")
    ref = None
    if reference is not None:
        ref = np.asarray(reference)
        if ref.shape != vals.shape or ref.dtype.kind not in "iufc":
            raise ShapeMismatchError(f"reference must be numeric with the shape of values {vals.shape}")
        ref = ref.astype(complex if ref.dtype.kind == "c" else float)
    return vals, freq, rate, inp, ref


def duplicate(pid: str, pts) -> DuplicateMeasurementError:
    """The error for measurements of ``pts`` that placement ``pid`` already has."""
    more = f" (and {len(pts) - 1} more)" if len(pts) > 1 else ""
    return DuplicateMeasurementError(
        f"placement {pid!r} already has a measurement of point {pts[0]!r}{more}; pass replace=True to overwrite it"
    )


class Measurements:
    """The measurements of one campaign: in memory (``store`` None) or in the store's file.

    Parameters
    ----------
    store : CampaignStore or None
        The file they are written to and read from; None keeps them in :attr:`memory`.

    Attributes
    ----------
    memory : dict of (str, str) to Measurement
        An unbound campaign's measurements, in the order they were appended (empty when bound).
    """

    def __init__(self, store: CampaignStore | None = None):
        self.store = store
        self.memory: dict[tuple[str, str], Measurement] = {}
        # in memory, the append count of each measurement (for since()); those read from a file count as 0
        self._appended, self._order = 1, {}
        self._axes: dict[bytes, tuple[int, np.ndarray]] = {}  # encoded axis -> (axis id, shared array)
        self._axis_by_id: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ appending
    def append(self, pid: str, pt: str, m: Measurement, *, replace: bool) -> None:
        """Store one checked measurement of point ``pt`` from placement ``pid``."""
        key = (pid, pt)
        if self.store is None:
            if key in self.memory and not replace:
                raise duplicate(pid, [pt])
            if m.frequency_hz is not None:
                m.frequency_hz = self.share_axis(m.frequency_hz)
            self.memory.pop(key, None)  # keep append order: a replaced one moves to the end
            self.memory[key] = m
            self._appended += 1
            self._order[key] = self._appended
            return
        blob = None if m.frequency_hz is None else store.encode_array(m.frequency_hz)

        def action(conn):
            old = conn.execute("SELECT seq FROM measurements WHERE placement_id = ? AND point_id = ?", key).fetchone()
            if old is not None:
                if not replace:
                    raise duplicate(pid, [pt])
                store.delete_measurement(conn, old[0])
            axis_id = None if blob is None else self._axis_id(conn, blob)
            row, chunks = _measurement_row(store.next_seq(conn, "measurements"), m, axis_id)
            _insert(conn, [row], chunks)
            return axis_id

        axis_id = self.store.write(action)
        if blob is not None:
            self._remember_axis(blob, axis_id, m.frequency_hz)

    def append_many(
        self, pid: str, pts: list, checked: tuple, meta: dict, *, replace: bool, row_meta: list | None = None
    ) -> None:
        """Store the measurements of ``pts`` from ``pid`` in one transaction; ``checked`` from :func:`check_bulk`.

        ``row_meta``: per point, entries added to ``meta`` for that point's measurement alone.
        """
        vals, freq, rate, inp, ref = checked
        kind = "spectrum" if freq is not None else "time"
        time_utc = now_utc()
        if self.store is None:
            have = [p for p in pts if (pid, p) in self.memory]
            if have and not replace:
                raise duplicate(pid, have)
            if freq is not None:
                freq = self.share_axis(freq)
            for i, p in enumerate(pts):
                self._appended += 1
                self._order[(pid, p)] = self._appended
                self.memory.pop((pid, p), None)
                self.memory[(pid, p)] = Measurement(
                    pid,
                    p,
                    vals[i].copy(),
                    freq,
                    rate,
                    None if ref is None else ref[i].copy(),
                    None if inp is None else inp[i].copy(),
                    dict(meta) if row_meta is None else {**meta, **row_meta[i]},
                    time_utc,
                )
            return
        blob = None if freq is None else store.encode_array(freq)
        code = store.dtype_code(vals)
        raw = np.ascontiguousarray(vals, dtype=store.DTYPES[code]).tobytes()
        ib = None if inp is None else np.ascontiguousarray(inp, dtype="<f8").tobytes()
        doc = _doc(rate, meta, time_utc)
        docs = None if row_meta is None else [_doc(rate, {**meta, **extra}, time_utc) for extra in row_meta]
        n_lines = vals.shape[1]

        def action(conn):
            have = dict(conn.execute("SELECT point_id, seq FROM measurements WHERE placement_id = ?", (pid,)))
            dup = [p for p in pts if p in have]
            if dup and not replace:
                raise duplicate(pid, dup)
            for p in dup:
                store.delete_measurement(conn, have[p])
            axis_id = None if blob is None else self._axis_id(conn, blob)
            batch = store.RowBatch(
                seq0=store.next_seq(conn, "measurements"),
                pid=pid,
                pts=pts,
                kind=kind,
                code=code,
                n=n_lines,
                axis_id=axis_id,
                ib=ib,
                doc=doc,
                raw=raw,
                docs=docs,
            )
            for a in range(0, len(pts), _ROWS_PER_INSERT):
                b = min(a + _ROWS_PER_INSERT, len(pts))
                if ref is not None:  # encoded a slice at a time: bounds the memory of a big append
                    batch = dataclasses.replace(batch, refs=[store.encode_array(ref[i]) for i in range(a, b)])
                _insert(conn, *store.bulk_measurement_rows(batch, a, b))
            return axis_id

        axis_id = self.store.write(action)
        if blob is not None:
            self._remember_axis(blob, axis_id, freq)

    def drop_placement(self, conn: sqlite3.Connection | None, pid: str) -> int:
        """Delete every measurement of placement ``pid``; returns how many there were.

        ``conn``: the connection of the write transaction that removes the placement (None in memory).
        Their frequency axes stay: other measurements may share them, and an unused one costs a row.
        """
        if conn is None:
            keys = [k for k in self.memory if k[0] == pid]
            for k in keys:
                del self.memory[k]
            return len(keys)
        (n,) = conn.execute("SELECT COUNT(*) FROM measurements WHERE placement_id = ?", (pid,)).fetchone()
        conn.execute(
            "DELETE FROM measurement_chunks WHERE seq IN (SELECT seq FROM measurements WHERE placement_id = ?)", (pid,)
        )
        conn.execute("DELETE FROM measurements WHERE placement_id = ?", (pid,))
        return int(n)

    # ------------------------------------------------------------------ frequency axes
    def share_axis(self, freq: np.ndarray) -> np.ndarray:
        """The one array kept for this axis in memory (measurements on it share it)."""
        blob = store.encode_array(freq)
        if blob not in self._axes:
            freq.flags.writeable = False
            self._remember_axis(blob, max(self._axis_by_id, default=0) + 1, freq)
        return self._axes[blob][1]

    def take_axes(self, axes: dict) -> None:
        """Know the axes of a version-1 file: axis id -> (encoded axis, array)."""
        self._axes = {blob: (axis_id, arr) for axis_id, (blob, arr) in axes.items()}
        self._axis_by_id = {axis_id: arr for axis_id, (_, arr) in axes.items()}

    def _remember_axis(self, blob: bytes, axis_id: int, arr: np.ndarray) -> None:
        if blob not in self._axes:
            arr.flags.writeable = False
            self._axes[blob] = (axis_id, arr)
            self._axis_by_id[axis_id] = arr

    def _axis_id(self, conn, blob: bytes) -> int:
        known = self._axes.get(blob)
        return known[0] if known is not None else store.axis_id_for(conn, blob)

    def axis(self, conn: sqlite3.Connection, axis_id: int, source: str) -> np.ndarray:
        """Frequency axis ``axis_id`` of the file ``conn`` reads (read once, then shared)."""
        if axis_id not in self._axis_by_id:
            blob, arr = store.read_axis(conn, axis_id, source)
            self._remember_axis(blob, axis_id, arr)
        return self._axis_by_id[axis_id]

    # ------------------------------------------------------------------ reading
    def read_rows(self, conn: sqlite3.Connection, source: str, where: str, params):
        """The measurements of the rows ``where`` selects, in append order (checked and decoded a batch at a time)."""
        rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements {where} ORDER BY seq", params)
        docs, crcs = {}, store.RowCrcs()  # what the rows of a bulk append share, decoded and formatted once
        while True:
            batch = rows.fetchmany(_ROWS_PER_READ)
            if not batch:
                return
            yield from self._decode(conn, batch, source, docs, crcs)

    def _decode(self, conn, rows: list, source: str, docs: dict, crcs) -> list:
        return rowread.decode_rows(conn, rows, source, lambda axis_id: self.axis(conn, axis_id, source), docs, crcs)

    def _query(self, where: str, params) -> list:
        with self.store.reading() as conn:
            return list(self.read_rows(conn, self.store.source, where, params))

    def measured_points(self, pid: str) -> set:
        """Ids of the points placement ``pid`` has measured."""
        if self.store is None:
            return {pt for (p, pt) in self.memory if p == pid}
        with self.store.reading() as conn:
            return {r[0] for r in conn.execute("SELECT point_id FROM measurements WHERE placement_id = ?", (pid,))}

    def get(self, pid: str, pt: str) -> Measurement:
        """The measurement of ``pt`` from ``pid`` (KeyError if there is none)."""
        key = (pid, pt)
        if self.store is None:
            if key not in self.memory:
                raise KeyError(f"no measurement of point {pt!r} from placement {pid!r}")
            return self.memory[key]
        found = self._query("WHERE placement_id = ? AND point_id = ?", key)
        if not found:
            raise KeyError(f"no measurement of point {pt!r} from placement {pid!r}")
        return found[0]

    def all(self) -> list:
        """Every measurement, in append order."""
        if self.store is None:
            return list(self.memory.values())
        return self._query("", ())

    def iterate(self, batch: int):
        """Every measurement in append order, read ``batch`` at a time (each batch a short read of its own)."""
        if self.store is None:
            return iter(list(self.memory.values()))
        return self._batches(int(batch))

    def _batches(self, size: int):
        last, docs, crcs, source = -1, {}, store.RowCrcs(), self.store.source
        while True:
            with self.store.reading() as conn:  # the read ends before anything is handed out
                rows = conn.execute(
                    f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements WHERE seq > ? ORDER BY seq LIMIT ?",
                    (last, size),
                ).fetchall()
                found = self._decode(conn, rows, source, docs, crcs)
            if not rows:
                return
            last = rows[-1][0]
            del rows
            yield from found
            del found

    def since(self, mark: int) -> tuple[list, int]:
        """The measurements appended (or replaced) after ``mark`` and the new mark; short reads of their own.

        ``mark`` is a row sequence number (0: from the start); in memory, an append count.
        """
        if self.store is None:
            if not mark:
                return list(self.memory.values()), self._appended
            return [m for k, m in self.memory.items() if self._order.get(k, 0) > mark], self._appended
        out, last, docs, crcs, source = [], int(mark), {}, store.RowCrcs(), self.store.source
        while True:
            with self.store.reading() as conn:  # one short read per batch: a scan appending is never kept waiting
                rows = conn.execute(
                    f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements WHERE seq > ? ORDER BY seq LIMIT ?",
                    (last, _ROWS_PER_READ),
                ).fetchall()
                out.extend(self._decode(conn, rows, source, docs, crcs))
            if len(rows) < _ROWS_PER_READ:
                return out, (rows[-1][0] if rows else last)
            last = rows[-1][0]

    def inputs_stamp(self, pids: list) -> dict | None:
        """The CRC sums and count of what fusing ``pids`` reads (None in memory)."""
        if self.store is None:
            return None
        marks = ",".join("?" * len(pids))
        with self.store.reading() as conn:
            n, m = conn.execute(
                f"SELECT COUNT(*), COALESCE(SUM(crc), 0) FROM measurements WHERE placement_id IN ({marks})", pids
            ).fetchone()
            (p,) = conn.execute(
                f"SELECT COALESCE(SUM(crc), 0) FROM placements WHERE placement_id IN ({marks})", pids
            ).fetchone()
        return {"n_measurements": int(n), "measurements_crc_sum": int(m), "placements_crc_sum": int(p)}

    def count(self) -> int:
        """How many measurements there are (without reading them)."""
        if self.store is None:
            return len(self.memory)
        with self.store.reading() as conn:
            return conn.execute("SELECT COUNT(*) FROM measurements").fetchone()[0]
