"""Spectra arranged for fusion, one block of frequency lines at a time.

:func:`iter_file_blocks` streams from a campaign file: it first reads the
measurements' index columns (no values), then for each block only the stored
chunks of lines that the block overlaps (``docs/campaign-format.md``), so its
memory is about one block whatever the campaign's size. :func:`iter_memory_blocks`
does the same from measurements held in memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _campaign_store as store
from .exceptions import FileFormatError, InputError

__all__ = ["StackBlock"]

_FETCH_ROWS = 4096  # rows decoded together: bounds the transient bytes to a few MB per chunk


@dataclass(frozen=True)
class StackBlock:
    """One block of frequency lines of a campaign's spectra, arranged for fusion.

    Attributes
    ----------
    lines : slice
        The block's frequency lines (indices into the campaign's frequency axis).
    frequency_hz : ndarray, shape (b,)
    values : complex ndarray, shape (n_points, n_placements, b)
        Line-of-sight velocity (mm/s); NaN where a placement did not measure a point.
    inputs : ndarray, shape (n_points, n_placements, 2)
        Scanner inputs of each measurement (NaN where missing or not recorded);
        the same (read-only) array in every block.
    """

    lines: slice
    frequency_hz: np.ndarray
    values: np.ndarray
    inputs: np.ndarray


def _blocks(n: int, lines_per_block):
    if lines_per_block is None:
        return [(0, n)]
    if isinstance(lines_per_block, bool) or not isinstance(lines_per_block, (int, np.integer)) or lines_per_block < 1:
        raise InputError(f"lines_per_block must be a positive integer; got {lines_per_block!r}")
    step = int(lines_per_block)
    return [(a, min(a + step, n)) for a in range(0, n, step)]


def iter_memory_blocks(measurements, pids, pts, lines_per_block):
    """Blocks from in-memory :class:`~sldv_core.campaign.Measurement` objects."""
    ms = [m for m in measurements if m.placement_id in pids]
    if not ms:
        raise InputError("no measurements to stack")
    if any(m.kind != "spectrum" for m in ms):
        raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
    freq = ms[0].frequency_hz
    for m in ms:
        if m.frequency_hz is not freq and (m.frequency_hz.shape != freq.shape or
                                           not np.array_equal(m.frequency_hz, freq)):
            raise InputError(f"measurements have different frequency axes (point {m.point_id!r}, "
                             f"placement {m.placement_id!r})")
    row = {p: i for i, p in enumerate(pts)}
    col = {p: j for j, p in enumerate(pids)}
    inputs = np.full((len(pts), len(pids), 2), np.nan)
    ms = [m for m in ms if m.point_id in row]
    for m in ms:
        if m.inputs is not None:
            inputs[row[m.point_id], col[m.placement_id]] = m.inputs
    inputs.flags.writeable = False
    for a, z in _blocks(len(freq), lines_per_block):
        values = np.full((len(pts), len(pids), z - a), np.nan + 0j)
        for m in ms:
            values[row[m.point_id], col[m.placement_id]] = m.value[a:z]
        yield StackBlock(slice(a, z), np.array(freq[a:z], dtype=float), values, inputs)


def iter_file_blocks(conn, source: str, pids, pts, lines_per_block, axis):
    """Blocks streamed from an open campaign file; ``axis(axis_id)`` gives a frequency axis."""
    marks = ",".join("?" * len(pids))
    row = {p: i for i, p in enumerate(pts)}
    col = {p: j for j, p in enumerate(pids)}
    where = {}  # seq -> (row, column) of the measurements in the stack
    axis_ids, n_measured = set(), 0
    inputs = np.full((len(pts), len(pids), 2), np.nan)
    index = conn.execute(f"SELECT seq, placement_id, point_id, kind, axis_id, inputs FROM measurements "
                         f"WHERE placement_id IN ({marks})", pids)
    for seq, pid, ptid, kind, axis_id, ib in index:
        n_measured += 1
        if kind != "spectrum":
            raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
        axis_ids.add(axis_id)
        if len(axis_ids) > 1:
            raise InputError(f"measurements have different frequency axes (point {ptid!r}, placement {pid!r})")
        if ptid in row:
            ij = where[seq] = (row[ptid], col[pid])
            if ib is not None:
                inputs[ij] = np.frombuffer(ib, "<f8")
    if not n_measured:
        raise InputError("no measurements to stack")
    freq = axis(axis_ids.pop())
    inputs.flags.writeable = False
    for a, z in _blocks(len(freq), lines_per_block):
        values = np.full((len(pts), len(pids), z - a), np.nan + 0j)
        for k in range(a // store.CHUNK_LINES, (z - 1) // store.CHUNK_LINES + 1):
            c0 = k * store.CHUNK_LINES
            lo, hi = max(a, c0), min(z, c0 + store.CHUNK_LINES)
            if k == 0:
                rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements "
                                    f"WHERE placement_id IN ({marks})", pids)
            else:
                rows = conn.execute("SELECT seq, data, crc FROM measurement_chunks WHERE chunk = ?", (k,))
            got = 0
            while True:
                batch = rows.fetchmany(_FETCH_ROWS)
                if not batch:
                    break
                ij, blobs = [], []
                for r in batch:
                    if r[0] not in where:
                        continue  # another placement's chunk, or a row appended since the index was read
                    if k == 0:
                        what = store.check_measurement_row(r, source)
                        if r[4] != "c16":
                            raise FileFormatError(f"{source}: damaged campaign file: {what} is a spectrum of "
                                                  f"type {r[4]!r}, not complex")
                        blob = r[9]
                    else:
                        blob = r[1]
                        if r[2] != store.record_crc(f"{r[0]}|{k}", blob):
                            raise store.bad_crc(source, f"a value chunk of measurement {r[0]} (lines from {c0})")
                    ij.append(where[r[0]])
                    blobs.append(blob)
                if not blobs:
                    continue
                width = min(len(freq), c0 + store.CHUNK_LINES) - c0
                data = b"".join(blobs)
                if len(data) != len(blobs) * width * 16:
                    raise FileFormatError(f"{source}: damaged campaign file: a value chunk (lines from {c0}) has "
                                          "the wrong length")
                chunk = np.frombuffer(data, "<c16").reshape(len(blobs), width)
                ii, jj = np.array(ij, dtype=np.intp).reshape(-1, 2).T
                values[ii, jj, lo - a:hi - a] = chunk[:, lo - c0:hi - c0]
                got += len(blobs)
            if got != len(where):
                raise FileFormatError(f"{source}: damaged campaign file: {len(where) - got} of the measurements "
                                      f"lack their values for lines from {c0}")
        yield StackBlock(slice(a, z), np.array(freq[a:z], dtype=float), values, inputs)
