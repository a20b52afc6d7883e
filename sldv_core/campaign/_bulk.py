"""The measurements of a campaign: appending one or many, and reading them back.

:class:`MeasurementAccess` is the part of :class:`sldv_core.campaign.Campaign`
that deals with measurements (split out by concept). An unbound campaign keeps
them in memory; a bound one writes each append through in one transaction and
reads measurements from its file when asked, so that opening stays fast and
memory stays small at any size.
"""

from __future__ import annotations

import copy

import numpy as np

from .. import validation as v
from ..exceptions import DuplicateMeasurementError, FileFormatError, InputError, ShapeMismatchError
from . import _store as store
from ._records import Measurement, check_json, now_utc

__all__ = ["MeasurementAccess", "put_memory_measurements"]

_ROWS_PER_INSERT = 4096  # measurements encoded per executemany: bounds the memory of a big save or bulk append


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
        seq,
        m.placement_id,
        m.point_id,
        m.kind,
        code,
        len(m.value),
        axis_id,
        _inputs_bytes(m.inputs),
        _doc(m.sample_rate_hz, m.meta, m.time_utc),
        raw,
        store.encode_array(m.reference),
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


class MeasurementAccess:
    """Appending and reading measurements (mixed into :class:`~sldv_core.campaign.Campaign`)."""

    # ------------------------------------------------------------------ appending
    def append_measurement(
        self,
        placement_id,
        point_id,
        value,
        *,
        frequency_hz=None,
        sample_rate_hz=None,
        reference=None,
        inputs=None,
        meta: dict | None = None,
        replace: bool = False,
    ) -> None:
        """Store one measurement; durable (committed to the file) when this returns.

        Parameters
        ----------
        placement_id, point_id : str
        value : array_like
            Complex amplitudes per frequency line (mm/s; give ``frequency_hz``) or a
            real time series (mm/s; give ``sample_rate_hz``).
        frequency_hz : array_like, optional
            Frequency axis, same length as ``value``.
        sample_rate_hz : float, optional
        reference : array_like, optional
            Reference channel, same shape as ``value``.
        inputs : (float, float), optional
            Scanner inputs the beam was at (needed to fuse: they give the line of sight).
        meta : dict, optional
        replace : bool
            A second measurement of the same (placement, point) is an error
            unless ``replace=True``, which overwrites it.

        Raises
        ------
        InputError
            Unknown placement or point, duplicate, or malformed arrays.
        ReadOnlyCampaignError, CampaignLockedError, CampaignWriteError
            The file cannot be written; nothing was stored and the campaign stays usable.
        """
        pid = self._placement(placement_id).placement_id
        pt = self._check_point(point_id)
        key = (pid, pt)
        if self._path is None and key in self._measurements and not replace:
            raise self._duplicate(pid, [pt])
        m = Measurement.build(pid, pt, value, frequency_hz, sample_rate_hz, reference, inputs, meta)
        if self._path is None:
            if m.frequency_hz is not None:
                m.frequency_hz = self._share_axis(m.frequency_hz)
            self._measurements.pop(key, None)  # keep append order: a replaced one moves to the end
            self._measurements[key] = m
            return
        blob = None if m.frequency_hz is None else store.encode_array(m.frequency_hz)

        def action(conn):
            old = conn.execute("SELECT seq FROM measurements WHERE placement_id = ? AND point_id = ?", key).fetchone()
            if old is not None:
                if not replace:
                    raise self._duplicate(pid, [pt])
                store.delete_measurement(conn, old[0])
            axis_id = None if blob is None else self._axis_id(conn, blob)
            row, chunks = _measurement_row(store.next_seq(conn, "measurements"), m, axis_id)
            _insert(conn, [row], chunks)
            return axis_id

        axis_id = self._write(action)
        if blob is not None:
            self._remember_axis(blob, axis_id, m.frequency_hz)

    def append_measurements(
        self,
        placement_id,
        point_ids,
        values,
        *,
        frequency_hz=None,
        sample_rate_hz=None,
        inputs=None,
        reference=None,
        meta: dict | None = None,
        replace: bool = False,
    ) -> None:
        """Store many measurements of one placement in ONE transaction (imports, tests, simulations).

        Parameters
        ----------
        placement_id : str
        point_ids : sequence of str, length n
        values : array_like, shape (n, n_lines)
            Complex spectra (give ``frequency_hz``, shape (n_lines,), shared by all) or
            real time series (give ``sample_rate_hz``).
        inputs : array_like, shape (n, 2), optional
        reference : array_like, shape (n, n_lines), optional
        meta : dict, optional
            Stored with every one of them.
        replace : bool
            Overwrite measurements these points already have (else DuplicateMeasurementError, nothing stored).

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b", "c"], points=np.zeros((3, 3)))
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurements(pid, ["a", "c"], [[1j], [2j]], frequency_hz=[45.0], inputs=[[0, 0], [1, 1]])
        >>> sorted(c.measured_points(pid)), c.measurement(pid, "c").value.tolist()
        (['a', 'c'], [2j])
        """
        pid = self._placement(placement_id).placement_id
        pts = [str(p) for p in point_ids]
        if any(p not in self._point_index for p in pts) and self._conn is not None:
            self.refresh()
        unknown = [p for p in pts if p not in self._point_index]
        if unknown:
            raise InputError(
                f"no measurement point {unknown[0]!r} in this campaign ({len(unknown)} unknown); "
                "add them with add_points() first"
            )
        if len(set(pts)) != len(pts):
            seen: set = set()
            rep = next(p for p in pts if p in seen or seen.add(p))
            raise InputError(f"point {rep!r} is given twice in one bulk append")
        vals, freq, rate, inp, ref = self._check_bulk(pts, values, frequency_hz, sample_rate_hz, inputs, reference)
        meta = check_json(dict(meta or {}), "meta")
        kind = "spectrum" if freq is not None else "time"
        time_utc = now_utc()
        if self._path is None:
            have = [p for p in pts if (pid, p) in self._measurements]
            if have and not replace:
                raise self._duplicate(pid, have)
            if freq is not None:
                freq = self._share_axis(freq)
            for i, p in enumerate(pts):
                self._measurements.pop((pid, p), None)
                self._measurements[(pid, p)] = Measurement(
                    pid,
                    p,
                    vals[i].copy(),
                    freq,
                    rate,
                    None if ref is None else ref[i].copy(),
                    None if inp is None else inp[i].copy(),
                    dict(meta),
                    time_utc,
                )
            return
        blob = None if freq is None else store.encode_array(freq)
        code = store.dtype_code(vals)
        raw = np.ascontiguousarray(vals, dtype=store.DTYPES[code]).tobytes()
        ib = None if inp is None else np.ascontiguousarray(inp, dtype="<f8").tobytes()
        doc = _doc(rate, meta, time_utc)
        n_lines = vals.shape[1]

        def action(conn):
            have = dict(conn.execute("SELECT point_id, seq FROM measurements WHERE placement_id = ?", (pid,)))
            dup = [p for p in pts if p in have]
            if dup and not replace:
                raise self._duplicate(pid, dup)
            for p in dup:
                store.delete_measurement(conn, have[p])
            axis_id = None if blob is None else self._axis_id(conn, blob)
            seq0 = store.next_seq(conn, "measurements")
            for a in range(0, len(pts), _ROWS_PER_INSERT):
                b = min(a + _ROWS_PER_INSERT, len(pts))
                refs = None if ref is None else [store.encode_array(ref[i]) for i in range(a, b)]
                _insert(
                    conn,
                    *store.bulk_measurement_rows(
                        seq0, pid, pts, kind, code, n_lines, axis_id, ib, doc, raw, refs, a, b
                    ),
                )
            return axis_id

        axis_id = self._write(action)
        if blob is not None:
            self._remember_axis(blob, axis_id, freq)

    @staticmethod
    def _check_bulk(pts, values, frequency_hz, sample_rate_hz, inputs, reference):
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

    @staticmethod
    def _duplicate(pid: str, pts) -> DuplicateMeasurementError:
        more = f" (and {len(pts) - 1} more)" if len(pts) > 1 else ""
        return DuplicateMeasurementError(
            f"placement {pid!r} already has a measurement of point {pts[0]!r}{more}; pass replace=True to overwrite it"
        )

    # ------------------------------------------------------------------ frequency axes
    def _share_axis(self, freq: np.ndarray) -> np.ndarray:
        """The one array an unbound campaign keeps for this axis (measurements on it share it)."""
        blob = store.encode_array(freq)
        if blob not in self._axes:
            freq.flags.writeable = False
            self._remember_axis(blob, max(self._axis_by_id, default=0) + 1, freq)
        return self._axes[blob][1]

    def _remember_axis(self, blob: bytes, axis_id: int, arr: np.ndarray) -> None:
        if blob not in self._axes:
            arr.flags.writeable = False
            self._axes[blob] = (axis_id, arr)
            self._axis_by_id[axis_id] = arr

    def _axis_id(self, conn, blob: bytes) -> int:
        known = self._axes.get(blob)
        return known[0] if known is not None else store.axis_id_for(conn, blob)

    def _axis(self, conn, axis_id: int) -> np.ndarray:
        if axis_id not in self._axis_by_id:
            blob, arr = store.read_axis(conn, axis_id, str(self._path))
            self._remember_axis(blob, axis_id, arr)
        return self._axis_by_id[axis_id]

    # ------------------------------------------------------------------ reading
    def _read_measurements(self, conn, source: str, where: str, params):
        rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements {where} ORDER BY seq", params)
        docs: dict = {}  # a bulk append gives many rows the same JSON: decode it once
        for row in rows:
            yield self._row_measurement(conn, row, source, docs)

    def _row_measurement(self, conn, row, source: str, docs: dict) -> Measurement:
        seq, pid, ptid, kind, code, n, axis_id, ib, doc, head, rb, _, _ = row
        what = store.check_measurement_row(row, source)
        dt = store.value_dtype(code, what, source)
        raw = store.chunk_bytes(conn, seq, n, dt.itemsize, head, what, source)
        d = docs.get(doc)
        if d is None:
            if len(docs) > 4096:
                docs.clear()
            d = docs[doc] = store.decode_json(doc, what, source)
            if not isinstance(d, dict) or not isinstance(d.get("meta", {}), dict):
                raise FileFormatError(f"{source}: damaged campaign file: {what} has a malformed record")
        if kind == "spectrum" and axis_id is not None:
            freq = self._axis(conn, axis_id)
        elif kind == "time" and axis_id is None and code == "f8":
            freq = None
        else:
            raise FileFormatError(f"{source}: damaged campaign file: {what} is of kind {kind!r} with axis {axis_id}")
        if ib is not None and len(ib) != 16:
            raise FileFormatError(f"{source}: damaged campaign file: {what} has malformed scanner inputs")
        return Measurement(
            pid,
            ptid,
            np.frombuffer(raw, dt).astype(complex if code == "c16" else float),
            freq,
            d.get("sample_rate_hz"),
            store.decode_array(rb, what, source),
            None if ib is None else np.frombuffer(ib, "<f8").astype(float),
            copy.deepcopy(d["meta"]) if d.get("meta") else {},
            d.get("time_utc", ""),
        )

    def _query(self, where: str, params) -> list:
        with self._reading() as conn:
            return list(self._read_measurements(conn, str(self._path), where, params))

    def measured_points(self, placement_id) -> set:
        """Ids of the points this placement has measured (for resuming a scan)."""
        pid = self._placement(placement_id).placement_id
        if self._path is None:
            return {pt for (p, pt) in self._measurements if p == pid}
        with self._reading() as conn:
            return {r[0] for r in conn.execute("SELECT point_id FROM measurements WHERE placement_id = ?", (pid,))}

    def measurement(self, placement_id, point_id) -> Measurement:
        """The measurement of ``point_id`` from ``placement_id`` (KeyError if there is none)."""
        key = (str(placement_id), str(point_id))
        if self._path is None:
            if key not in self._measurements:
                raise KeyError(f"no measurement of point {key[1]!r} from placement {key[0]!r}")
            return self._measurements[key]
        found = self._query("WHERE placement_id = ? AND point_id = ?", key)
        if not found:
            raise KeyError(f"no measurement of point {key[1]!r} from placement {key[0]!r}")
        return found[0]

    @property
    def measurements(self) -> list:
        """All measurements, in the order they were appended (a bound campaign reads them from its file)."""
        if self._path is None:
            return list(self._measurements.values())
        return self._query("", ())

    def iter_measurements(self, *, batch: int = 256):
        """All measurements, in the order they were appended, read ``batch`` at a time.

        For a long pass over a big campaign (an export): memory stays at one batch,
        and each batch is a short read of its own, so a scan appending meanwhile is
        never kept waiting for the file (measurements it appends are included).

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b", "c"], points=[[0, 0, 0], [1, 0, 0], [2, 0, 0]])
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurements(pid, ["a", "b", "c"], [[1j], [2j], [3j]], frequency_hz=[10.0])
        >>> [m.point_id for m in c.iter_measurements(batch=2)]
        ['a', 'b', 'c']
        """
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise InputError(f"batch must be a positive whole number; got {batch!r}")
        if self._path is None:
            return iter(list(self._measurements.values()))
        return self._batches(int(batch))

    def _batches(self, size: int):
        last, docs, source = -1, {}, str(self._path)
        while True:
            with self._reading() as conn:  # the read ends before anything is handed out
                rows = conn.execute(
                    f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements WHERE seq > ? ORDER BY seq LIMIT ?",
                    (last, size),
                ).fetchall()
                found = [self._row_measurement(conn, row, source, docs) for row in rows]
            if not rows:
                return
            last = rows[-1][0]
            del rows
            yield from found
            del found

    def inputs_stamp(self, placement_ids) -> dict | None:
        """A fingerprint of what fusing these placements reads: their measurements and poses (None in memory).

        It changes when a measurement of theirs is added or replaced and when a
        pose is set again: the sums of the stored rows' CRCs, and the count.
        ``fuse_campaign(..., store=True)`` keeps it with the result, so that a
        result older than its inputs can say so (:func:`sldv_core.campaign.stale_fusion`).
        """
        if self._path is None:
            return None
        pids = [self._placement(p).placement_id for p in placement_ids]
        marks = ",".join("?" * len(pids))
        with self._reading() as conn:
            n, m = conn.execute(
                f"SELECT COUNT(*), COALESCE(SUM(crc), 0) FROM measurements WHERE placement_id IN ({marks})", pids
            ).fetchone()
            (p,) = conn.execute(
                f"SELECT COALESCE(SUM(crc), 0) FROM placements WHERE placement_id IN ({marks})", pids
            ).fetchone()
        return {"n_measurements": int(n), "measurements_crc_sum": int(m), "placements_crc_sum": int(p)}

    @property
    def n_measurements(self) -> int:
        """How many measurements the campaign holds (without reading them)."""
        if self._path is None:
            return len(self._measurements)
        with self._reading() as conn:
            return conn.execute("SELECT COUNT(*) FROM measurements").fetchone()[0]
