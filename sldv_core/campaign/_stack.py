"""Spectra arranged for fusion, one block of frequency lines at a time.

:func:`iter_file_blocks` streams from a campaign file: it first reads the
measurements' index columns (no values), then for each block only the stored
chunks of lines that the block overlaps (``docs/campaign-format.md``), so its
memory is about one block whatever the campaign's size. :func:`iter_memory_blocks`
does the same from measurements held in memory.
"""

from __future__ import annotations

import itertools
import operator
import zlib
from dataclasses import dataclass

import numpy as np

from ..exceptions import FileFormatError, InputError
from . import _rowread as rowread
from . import _store as store

__all__ = ["StackBlock", "iter_memory_blocks", "iter_file_blocks"]

_FETCH_ROWS = 1024  # rows decoded together: bounds the transient bytes to a few MB per chunk
_SHARED = operator.itemgetter(1, 3, 4, 5, 6)  # placement, kind, type, length, axis: what one append's rows share


@dataclass(frozen=True)
class StackBlock:
    """One block of frequency lines of a campaign's spectra, arranged for fusion.

    Given by :meth:`~sldv_core.campaign.Campaign.iter_stack`; its fields are its attributes.

    Parameters
    ----------
    lines : slice
        The block's frequency lines (indices into the campaign's frequency axis).
    frequency_hz : ndarray, shape (b,)
        Their frequencies.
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


def _n_buffers(reuse) -> int:
    """How many arrays the blocks go into in turn (0: a new one each block)."""
    if isinstance(reuse, (bool, np.bool_)):
        return int(reuse)
    if not isinstance(reuse, (int, np.integer)) or reuse < 1:
        raise InputError(f"reuse must be True, False or a positive number of arrays; got {reuse!r}")
    return int(reuse)


class _Buffers:
    """The values arrays of ``reuse``: ``n`` of them used in turn (a new array each block with 0)."""

    def __init__(self, reuse):
        self.n = _n_buffers(reuse)
        self.pool: list = []

    def get(self, shape) -> np.ndarray:
        self.pool = [b for b in self.pool if b.shape == shape]
        arr = self.pool.pop(0) if self.n and len(self.pool) == self.n else np.empty(shape, complex)
        if self.n:
            self.pool.append(arr)
        return arr


def iter_memory_blocks(measurements, pids, pts, lines_per_block, reuse=False):
    """Blocks from in-memory :class:`~sldv_core.campaign.Measurement` objects."""
    row = {p: i for i, p in enumerate(pts)}
    col = {p: j for j, p in enumerate(pids)}
    ms = [m for m in measurements if m.placement_id in col and m.point_id in row]
    if not ms:
        raise InputError("no measurements to stack")
    if any(m.kind != "spectrum" for m in ms):
        raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
    freq = ms[0].frequency_hz
    for m in ms:
        if m.frequency_hz is not freq and (
            m.frequency_hz.shape != freq.shape or not np.array_equal(m.frequency_hz, freq)
        ):
            raise InputError(
                f"measurements have different frequency axes (point {m.point_id!r}, placement {m.placement_id!r})"
            )
    inputs = np.full((len(pts), len(pids), 2), np.nan)
    for m in ms:
        if m.inputs is not None:
            inputs[row[m.point_id], col[m.placement_id]] = m.inputs
    inputs.flags.writeable = False
    buffers = _Buffers(reuse)
    for a, z in _blocks(len(freq), lines_per_block):
        values = buffers.get((len(pts), len(pids), z - a))
        values[...] = np.nan
        for m in ms:
            values[row[m.point_id], col[m.placement_id]] = m.value[a:z]
        yield StackBlock(slice(a, z), np.array(freq[a:z], dtype=float), values, inputs)


class _FileStack:
    """State of one streamed pass over a file: which rows go where, and the checks on them."""

    def __init__(self, conn, source: str, pids, pts, known_points):
        self.conn, self.source = conn, source
        self.pids, self.marks = list(pids), ",".join("?" * len(pids))
        self.row = {p: i for i, p in enumerate(pts)}
        self.col = {p: j for j, p in enumerate(pids)}
        self.known_points = known_points
        self.where: dict[int, tuple[int, int]] = {}  # seq -> (row, column), filled by the first head pass
        self.inputs = np.full((len(pts), len(pids), 2), np.nan)
        self.axis_id = None
        self.crcs = store.RowCrcs()  # the CRC text the rows of a bulk append share, formatted once

    def first_axis(self):
        """(kind, axis id) of one measurement in the stack, or None when there is none."""
        for ptid, kind, axis_id in self.conn.execute(
            f"SELECT point_id, kind, axis_id FROM measurements WHERE placement_id IN ({self.marks})", self.pids
        ):
            if ptid in self.row:
                return kind, axis_id
        return None

    def head_pass(self, values, a: int, lo: int, hi: int, width: int, *, first: bool) -> None:
        """Fill ``values[..., lo-a:hi-a]`` from the rows' heads (chunk 0); the first pass also indexes and checks."""
        rows = self.conn.execute(
            f"SELECT {store.STREAM_COLUMNS} FROM measurements WHERE placement_id IN ({self.marks})",
            self.pids,
        )
        row, col, where, value_crc = self.row, self.col, self.where, self.crcs.value_crc
        placed = 0
        while True:
            batch = rows.fetchmany(_FETCH_ROWS)
            if not batch:
                return placed
            ii, jj, heads, with_inputs, ibs = [], [], [], [], []
            lists = (ii, jj, heads, with_inputs, ibs)
            if self._one_append(batch, first, lists):
                batch = ()  # checked and indexed whole
            else:  # each run of one append checked whole when it can be (they never raise), the rest below
                runs = rowread.runs_of(batch, _SHARED)
                if len(runs) > 1:
                    batch = [r for run in runs if len(run) < 8 or not self._one_append(run, first, lists) for r in run]
            for seq, pid, ptid, kind, code, n, axis_id, ib, head, c in batch:
                # The row's value CRC (store.value_crc; every field streaming uses is checked)
                if c != value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head):
                    raise store.bad_crc(self.source, f"measurement of point {ptid!r} from placement {pid!r}")
                i = row.get(ptid)
                if i is None:
                    if ptid not in self.known_points:
                        raise store.missing(
                            self.source, f"measurements refer to measurement point {ptid!r}, which is not in the file"
                        )
                    continue
                if first:
                    if kind != "spectrum":
                        raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
                    if axis_id != self.axis_id:
                        raise InputError(
                            f"measurements have different frequency axes (point {ptid!r}, placement {pid!r})"
                        )
                    if code != "c16":
                        raise FileFormatError(
                            f"{self.source}: damaged campaign file: measurement of point "
                            f"{ptid!r} from placement {pid!r} is a spectrum of type {code!r}"
                        )
                    where[seq] = (i, col[pid])
                    if ib is not None:
                        with_inputs.append(len(ii))
                        ibs.append(ib)
                elif seq not in where:
                    continue  # appended since the first pass
                ii.append(i)
                jj.append(col[pid])
                heads.append(head)
            self._place(values, ii, jj, heads, width, a, lo, hi, 0)
            placed += len(heads)
            if ibs:
                got = np.frombuffer(b"".join(ibs), "<f8")
                if got.size != 2 * len(ibs):
                    raise FileFormatError(f"{self.source}: damaged campaign file: malformed scanner inputs")
                sel = np.array(with_inputs, dtype=np.intp)
                self.inputs[np.array(ii, dtype=np.intp)[sel], np.array(jj, dtype=np.intp)[sel]] = got.reshape(-1, 2)

    def _one_append(self, batch: list, first: bool, lists: tuple) -> bool:
        """Add a run of rows of one bulk append to ``head_pass``'s lists, checked whole; False when it is not one.

        The checks of the row loop, made on the whole run: False also when any row
        fails one, or is not in the stack (nothing is added), and the row loop then
        names the first.
        """
        seqs, pids, ptids, kinds, codes, ns, axis_ids, ibs, heads, cs = zip(*batch)
        for col in (pids, kinds, codes, ns, axis_ids):
            if len(set(col)) != 1 or len(set(map(type, col))) != 1:
                return False
        pid = pids[0]
        got = store.batch_value_crcs(seqs, pid, ptids, kinds[0], codes[0], ns[0], axis_ids[0], ibs, heads)
        if got is None or got != list(cs):
            return False
        at = list(map(self.row.get, ptids))
        if None in at or pid not in self.col:
            return False
        ii, jj, heads_out, with_inputs, ibs_out = lists
        k, j = len(batch), self.col[pid]
        if first:
            if kinds[0] != "spectrum" or axis_ids[0] != self.axis_id or codes[0] != "c16":
                return False
            self.where.update(zip(seqs, zip(at, itertools.repeat(j, k))))
            if ibs[0] is not None:
                with_inputs.extend(range(len(ii), len(ii) + k))
                ibs_out.extend(ibs)
        elif not all(map(self.where.__contains__, seqs)):
            return False
        ii.extend(at)
        jj.extend([j] * k)
        heads_out.extend(heads)
        return True

    def chunk_pass(self, values, k: int, a: int, lo: int, hi: int, width: int) -> int:
        """Fill ``values[..., lo-a:hi-a]`` from stored chunk ``k``; returns how many rows it placed."""
        rows = self.conn.execute(
            f"SELECT seq, data, crc, {store.CHUNK_CRC_TEXT} FROM measurement_chunks WHERE chunk = ?", (k,)
        )
        where, placed, crc32 = self.where, 0, zlib.crc32
        while True:
            batch = rows.fetchmany(_FETCH_ROWS)
            if not batch:
                return placed
            ii, jj, blobs = [], [], []
            for seq, data, c, text in batch:
                ij = where.get(seq)
                if ij is None:
                    continue  # another placement's chunk, or a row appended since the first pass
                # store.record_crc(f"{seq}|{k}", data), its prefix formatted by SQLite
                if c != crc32(data, crc32(text.encode())) and c != store.record_crc(f"{seq}|{k}", data):
                    raise store.bad_crc(
                        self.source, f"a value chunk of measurement {seq} (lines from {k * store.CHUNK_LINES})"
                    )
                ii.append(ij[0])
                jj.append(ij[1])
                blobs.append(data)
            self._place(values, ii, jj, blobs, width, a, lo, hi, k * store.CHUNK_LINES)
            placed += len(blobs)

    def check_placed(self, placed: int, c0: int) -> None:
        """Every indexed measurement gave its values for the chunk at line ``c0``, else say why not."""
        if placed == len(self.where):
            return
        seqs = list(self.where)
        present = 0
        for a in range(0, len(seqs), 500):
            part = seqs[a : a + 500]
            present += self.conn.execute(
                f"SELECT COUNT(*) FROM measurements WHERE seq IN ({','.join('?' * len(part))})", part
            ).fetchone()[0]
        if present < len(seqs):
            raise InputError(
                f"{self.source}: measurements were replaced while the campaign was streamed; stream it again"
            )
        raise FileFormatError(
            f"{self.source}: damaged campaign file: some of the measurements lack their values for lines from {c0}"
        )

    def _place(self, values, ii, jj, blobs, width, a, lo, hi, c0) -> None:
        if not blobs:
            return
        data = b"".join(blobs)
        if len(data) != len(blobs) * width * 16:
            raise FileFormatError(
                f"{self.source}: damaged campaign file: a value chunk (lines from {c0}) has the wrong length"
            )
        chunk = np.frombuffer(data, "<c16").reshape(len(blobs), width)
        # One flat row index (point * n_placements + placement): numpy's fastest advanced assignment.
        flat = values.reshape(-1, values.shape[2])
        rows = np.array(ii, dtype=np.intp) * values.shape[1] + np.array(jj, dtype=np.intp)
        flat[rows, lo - a : hi - a] = chunk[:, lo - c0 : hi - c0]


def iter_file_blocks(conn, source: str, pids, pts, lines_per_block, axis, known_points, reuse=False):
    """Blocks streamed from an open campaign file; ``axis(axis_id)`` gives a frequency axis.

    The first block's pass over the rows' heads also indexes them (which row and
    column each goes to), reads the inputs and checks every row, before anything
    is yielded; later chunks are read by their index only. With ``reuse``, every
    block of the same width is read into the same array.
    """
    st = _FileStack(conn, source, pids, pts, known_points)
    first = st.first_axis()
    if first is None:
        raise InputError("no measurements to stack")
    if first[0] != "spectrum":
        raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
    st.axis_id = first[1]
    freq = axis(st.axis_id)
    n, size = len(freq), store.CHUNK_LINES
    missing = None
    buffers = _Buffers(reuse)
    for number, (a, z) in enumerate(_blocks(n, lines_per_block)):
        # Not np.full: every present value is written once below, and only the missing ones get NaN.
        # A reused buffer also saves the kernel's page faults on a fresh array (about a third of a
        # streamed pass at 10 000 x 3 x 256 lines).
        values = buffers.get((len(pts), len(pids), z - a))
        for k in range(a // size, (z - 1) // size + 1):
            c0 = k * size
            lo, hi, width = max(a, c0), min(z, c0 + size), min(n, c0 + size) - c0
            if k == 0:
                placed = st.head_pass(values, a, lo, hi, width, first=number == 0)
            else:
                placed = st.chunk_pass(values, k, a, lo, hi, width)
            st.check_placed(placed, c0)
        if missing is None:
            present = np.zeros((len(pts), len(pids)), bool)
            if st.where:
                ij = np.array(list(st.where.values()), dtype=np.intp)
                present[ij[:, 0], ij[:, 1]] = True
            missing = np.nonzero(~present)
            st.inputs.flags.writeable = False
        values[missing] = np.nan
        block, values = StackBlock(slice(a, z), np.array(freq[a:z], dtype=float), values, st.inputs), None
        # Hold no reference while suspended: once the caller drops the block, its values are freed
        # before the next block is allocated (one block alive, not two).
        yield block
        del block
