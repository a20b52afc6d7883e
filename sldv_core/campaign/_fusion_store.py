"""The fused result stored in a campaign: written block by block, replaced atomically.

:class:`FusionWriter` takes the arrays a fusion produces one block of frequency
lines at a time (each array's last axis is the block's lines) and per-point
arrays once; nothing it wrote is visible until :meth:`FusionWriter.commit`, which
replaces any earlier result in one transaction. In a file, each result is a
*generation* (``fusion_runs``) and its arrays are rows of ``fusion_arrays``; a
crash before the commit leaves an uncommitted generation that readers ignore and
the next commit deletes. :class:`StoredFusion` reads a committed result back.

What the arrays mean is the fusion's business (:func:`sldv_core.fuse_campaign`
names them); this layer only keeps them exactly (``.npy`` blobs, CRC-checked).
"""

from __future__ import annotations

import contextlib
import sqlite3
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import FileFormatError, InputError
from . import _store as store
from ._filestore import CampaignStore

__all__ = [
    "FusionWriter",
    "StoredFusion",
    "MemoryFusionBackend",
    "FileFusionBackend",
    "put_memory_fusion",
    "read_file_fusion",
]

PIECE_BYTES = 8 << 20  # a stored row of a fused array holds at most this many bytes (whole lines)


def _array(value, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a numeric array ({exc})") from None
    if arr.dtype.kind not in "biufc":
        raise InputError(f"{what} must be a numeric (bool, integer, float or complex) array; got dtype {arr.dtype}")
    return arr


def _lines(lines, n_lines: int) -> slice:
    if not isinstance(lines, slice):
        raise InputError(f"lines must be a slice of frequency lines; got {type(lines).__name__}")
    start, stop, step = lines.indices(n_lines)
    if step != 1 or stop <= start:
        raise InputError(f"lines must be a non-empty slice with step 1 within 0..{n_lines}; got {lines}")
    return slice(start, stop)


def _check_alive(conn, gen: int) -> None:
    """Generation ``gen`` still has its run row (a later fusion's commit deletes every other one)."""
    if conn.execute("SELECT 1 FROM fusion_runs WHERE gen = ?", (gen,)).fetchone() is None:
        raise InputError("this fusion was deleted by a later fusion committed meanwhile; run it again")


def _array_crc(gen: int, name: str, line0: int, line1: int, blob: bytes) -> int:
    return store.record_crc(f"{gen}|{len(name)}:{name}|{line0}|{line1}", blob)


@dataclass(frozen=True)
class StoredFusion:
    """A fused result as stored in a campaign (see :meth:`sldv_core.Campaign.fusion`).

    Given by the campaign; its fields are its attributes.

    Parameters
    ----------
    placement_ids : list of str
        The placements that were fused.
    point_ids : list of str
        The points of the result, in the order of its arrays' first axis.
    frequency_hz : ndarray, shape (n_lines,)
        The frequency of each line.
    info : dict
        What the fusion recorded about itself (options, diagnostics summary...).
    point_arrays : dict of str to ndarray
        Arrays given once for the whole result (not by frequency line).
    names : tuple of str
        Names of the arrays written by blocks of lines; read them with :meth:`read`.

    Other Parameters
    ----------------
    _fetch : callable
        ``_fetch(name, start, stop)``: the stored rows of an array over lines start..stop.
    """

    placement_ids: list
    point_ids: list
    frequency_hz: np.ndarray
    info: dict
    point_arrays: dict
    names: tuple
    _fetch: object = field(repr=False, compare=False)

    @property
    def n_lines(self) -> int:
        """How many frequency lines the result covers."""
        return len(self.frequency_hz)

    def read(self, name: str, lines: slice = slice(None)) -> np.ndarray:
        """Read array ``name`` over ``lines``: its stored blocks joined on the last axis.

        Parameters
        ----------
        name : str
            One of :attr:`names`.
        lines : slice
            Frequency lines (default: all).

        Returns
        -------
        ndarray
            The array, its last axis the lines asked for.

        Raises
        ------
        InputError
            No array of that name.
        FileFormatError
            Rows of the array are missing or damaged.
        """
        if name not in self.names:
            raise InputError(f"the stored fusion has no array {name!r} (arrays: {', '.join(self.names) or 'none'})")
        want = _lines(lines, self.n_lines)
        out, at = None, want.start
        # Row by row into one array: a list of pieces joined at the end held the result twice (and
        # joining 100 pieces on their last axis took longer than reading them).
        with contextlib.closing(self._fetch(name, want.start, want.stop)) as rows:
            for line0, line1, arr in rows:
                if line0 > at:
                    break
                if out is None:
                    out = np.empty(arr.shape[:-1] + (want.stop - want.start,), arr.dtype)
                elif arr.shape[:-1] != out.shape[:-1] or arr.dtype != out.dtype:
                    raise FileFormatError(
                        f"damaged campaign file: the rows of fused array {name!r} differ in "
                        f"shape or type ({arr.shape[:-1]}, {arr.dtype} after "
                        f"{out.shape[:-1]}, {out.dtype})"
                    )
                stop = min(want.stop, line1)
                out[..., at - want.start : stop - want.start] = arr[..., at - line0 : stop - line0]
                at = stop
                del arr
        if at < want.stop:
            raise FileFormatError(
                f"damaged campaign file: lines {at}..{want.stop - 1} of fused array {name!r} are missing"
            )
        return out

    def summary(self) -> str:
        """Describe the stored result in one line.

        Returns
        -------
        str
            Points, placements, lines and array names.
        """
        f = self.frequency_hz
        band = f"{f[0]:.6g} Hz" if len(f) == 1 else f"{f[0]:.6g}..{f[-1]:.6g} Hz"
        return (
            f"stored fusion: {len(self.point_ids)} points from placements {', '.join(self.placement_ids)}, "
            f"{len(f)} frequency lines ({band}); arrays by line: {', '.join(self.names) or 'none'}; "
            f"point arrays: {', '.join(self.point_arrays) or 'none'}"
        )


class FusionWriter:
    """Writes one fused result block by block; see :meth:`sldv_core.Campaign.fusion_writer`.

    Made by :meth:`~sldv_core.campaign.Campaign.fusion_writer` (which chooses the backend:
    memory or the campaign's file).

    Parameters
    ----------
    backend : MemoryFusionBackend or FileFusionBackend
        Where the blocks go.
    placement_ids, point_ids : list of str
        What was fused.
    frequency_hz : array_like, shape (n_lines,)
        The frequency of each line.
    point_arrays : dict of str to ndarray
        Arrays stored once.
    info : dict
        JSON-serialisable description of the fusion.

    Examples
    --------
    >>> import numpy as np
    >>> from sldv_core import Campaign, Scanner
    >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [1, 0, 0]])
    >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    >>> w = c.fusion_writer(placement_ids=[pid], point_ids=["a", "b"], frequency_hz=[10.0, 20.0, 30.0],
    ...                     point_arrays={"n_heads": np.array([1, 1])}, info={"method": "test"})
    >>> w.write_block(slice(0, 2), {"ods": np.zeros((2, 3, 2), complex)})
    >>> w.write_block(slice(2, 3), {"ods": np.ones((2, 3, 1), complex)})
    >>> w.commit()
    >>> c.fusion().read("ods").shape, c.fusion().read("ods", slice(2, 3))[0, 0].tolist()
    ((2, 3, 3), [(1+0j)])

    A writer made with ``background=True`` stores each block on its own thread
    (and connection) while the caller computes the next one: ``write_block``
    returns once the block is handed over, and the arrays it was given must not
    change until :meth:`flush` (or the next ``write_block``, or :meth:`commit`)
    returns. An error of a background write is raised by that next call.
    """

    def __init__(
        self,
        backend: MemoryFusionBackend | FileFusionBackend,
        *,
        placement_ids: list,
        point_ids: list,
        frequency_hz: np.ndarray,
        point_arrays: dict,
        info: dict,
    ):
        self._backend = backend
        self.placement_ids = [str(p) for p in placement_ids]
        self.point_ids = [str(p) for p in point_ids]
        freq = np.array(frequency_hz, dtype=float, ndmin=1)
        if freq.ndim != 1 or len(freq) == 0 or not np.all(np.isfinite(freq)):
            raise InputError(f"frequency_hz must be a non-empty 1-D array of finite numbers; got shape {freq.shape}")
        self.frequency_hz = freq
        if not isinstance(point_arrays, dict) or not all(isinstance(k, str) for k in point_arrays):
            raise InputError("point_arrays must be a dict of str to arrays")
        self.point_arrays = {k: _array(a, f"point array {k!r}") for k, a in point_arrays.items()}
        self.info = info
        self._shapes: dict[str, tuple] = {}
        self._covered: dict[str, list] = {}
        self._done = False
        self._backend.begin(self)

    @property
    def n_lines(self) -> int:
        """How many frequency lines the result covers."""
        return len(self.frequency_hz)

    def write_block(self, lines: slice, arrays: dict) -> None:
        """Store one block of lines of each array.

        Parameters
        ----------
        lines : slice
            The block's frequency lines.
        arrays : dict of str to ndarray
            Each array's last axis holds the block's lines.
        """
        self._check_open()
        sl = _lines(lines, self.n_lines)
        if not isinstance(arrays, dict) or not arrays:
            raise InputError("arrays must be a non-empty dict of str to arrays")
        checked = {}
        for name, value in arrays.items():
            if not isinstance(name, str) or not name:
                raise InputError(f"array names must be non-empty strings; got {name!r}")
            arr = _array(value, f"array {name!r}")
            if arr.ndim == 0 or arr.shape[-1] != sl.stop - sl.start:
                raise InputError(
                    f"array {name!r}: its last axis must hold the block's {sl.stop - sl.start} lines; "
                    f"got shape {arr.shape}"
                )
            if name in self._shapes and self._shapes[name] != (arr.shape[:-1], arr.dtype):
                raise InputError(
                    f"array {name!r}: shape {arr.shape[:-1]} + lines, dtype {arr.dtype} differs from "
                    f"its earlier blocks ({self._shapes[name][0]}, {self._shapes[name][1]})"
                )
            if any(a < sl.stop and sl.start < b for a, b in self._covered.get(name, [])):
                raise InputError(f"array {name!r}: lines {sl.start}..{sl.stop - 1} overlap a block already written")
            checked[name] = arr
        self._backend.write(self, sl, checked)
        for name, arr in checked.items():
            self._shapes[name] = (arr.shape[:-1], arr.dtype)
            self._covered.setdefault(name, []).append((sl.start, sl.stop))

    def commit(self) -> None:
        """Make this the campaign's fused result (replacing any earlier one in one transaction)."""
        self._check_open()
        for name, spans in self._covered.items():
            at = 0
            for a, b in sorted(spans):
                if a > at:
                    break
                at = b
            if at < self.n_lines:
                raise InputError(
                    f"array {name!r}: lines {at}..{self.n_lines - 1} were not written; "
                    "write every block before commit()"
                )
        self._backend.commit(self, tuple(self._covered))
        self._done = True

    def flush(self) -> None:
        """Return once every block given to :meth:`write_block` is stored (a background write's error is raised)."""
        self._check_open()
        self._backend.flush()

    def abort(self) -> None:
        """Stop without committing: any earlier result stays; what this writer stored is deleted by the next commit.

        Waits for a background write in progress (its error, if any, is dropped: nothing of it will be used).
        """
        if not self._done:
            self._done = True
            self._backend.abort()

    def _check_open(self) -> None:
        if self._done:
            raise InputError("this fusion writer has committed or aborted; start another with Campaign.fusion_writer()")

    def doc(self, names: tuple = ()) -> dict:
        """Give the JSON document of the result's run (what was fused, its info, its array names).

        Parameters
        ----------
        names : tuple of str
            The arrays written by blocks.

        Returns
        -------
        dict
            JSON-serialisable.
        """
        return {
            "placement_ids": self.placement_ids,
            "point_ids": self.point_ids,
            "info": self.info,
            "names": list(names),
        }


class MemoryFusionBackend:
    """Keeps the blocks in memory (a campaign not bound to a file); ``done(fusion)`` receives the result."""

    def __init__(self, done):
        self._done = done
        self._blocks: dict[str, list] = {}

    def begin(self, writer) -> None:
        store.check_json_doc(writer.doc(), "fusion info")

    def write(self, writer, sl: slice, arrays: dict) -> None:
        for name, arr in arrays.items():
            self._blocks.setdefault(name, []).append((sl.start, sl.stop, np.array(arr)))

    def flush(self) -> None:
        pass

    def abort(self) -> None:
        self._blocks.clear()

    def commit(self, writer, names) -> None:
        blocks = {k: sorted(v, key=lambda b: b[0]) for k, v in self._blocks.items()}
        self._done(
            memory_fusion(
                writer.placement_ids,
                writer.point_ids,
                writer.frequency_hz,
                writer.info,
                {k: np.array(a) for k, a in writer.point_arrays.items()},
                blocks,
            )
        )


def memory_fusion(placement_ids, point_ids, frequency_hz, info, point_arrays, blocks) -> StoredFusion:
    def fetch(name, start, stop):  # a generator, as a file's: StoredFusion.read closes it
        return (b for b in blocks[name] if b[1] > start and b[0] < stop)

    freq = np.array(frequency_hz, dtype=float)
    freq.flags.writeable = False
    return StoredFusion(list(placement_ids), list(point_ids), freq, info, point_arrays, tuple(blocks), fetch)


def _rows(gen: int, sl: slice, arrays: dict):
    """The ``fusion_arrays`` rows of one block, each encoded (and its CRC taken) when asked for."""
    for name, arr in arrays.items():
        per_line = max(1, arr.nbytes // max(1, arr.shape[-1]))
        step = max(1, PIECE_BYTES // per_line)
        for a in range(0, arr.shape[-1], step):
            line0, line1 = sl.start + a, sl.start + min(a + step, arr.shape[-1])
            blob = store.encode_array_buffer(arr[..., a : line1 - sl.start])
            yield gen, name, line0, line1, blob, _array_crc(gen, name, line0, line1, blob)
            del blob


class FileFusionBackend:
    """Writes a generation of ``fusion_runs``/``fusion_arrays`` rows, each write one of ``store``'s transactions.

    With ``background=True`` the blocks are stored by the store's
    :meth:`~sldv_core.campaign._filestore.CampaignStore.background_writer` (its thread starts with
    the first block).
    """

    def __init__(self, store: CampaignStore, *, background: bool = False):
        self._store = store
        self._write = store.write
        self._background = background
        self._worker = None
        self.gen = None

    def begin(self, writer) -> None:
        doc = store.check_json_doc(writer.doc(), "fusion info")
        fb = store.encode_array(writer.frequency_hz)

        def action(conn):
            # Past every generation with rows, committed or not: a fusion still writing whose run a
            # later commit deleted keeps its number to itself.
            gen = conn.execute(
                "SELECT COALESCE(MAX(g), 0) + 1 FROM (SELECT MAX(gen) AS g FROM fusion_runs "
                "UNION ALL SELECT MAX(gen) FROM fusion_arrays)"
            ).fetchone()[0]
            conn.execute(
                "INSERT INTO fusion_runs (gen, committed, doc, frequency, crc) VALUES (?, 0, ?, ?, ?)",
                (gen, doc, fb, store.crc(gen, 0, doc, fb)),
            )
            rows = []
            for name, arr in writer.point_arrays.items():
                blob = store.encode_array(arr)
                rows.append((gen, name, -1, -1, blob, _array_crc(gen, name, -1, -1, blob)))
            conn.executemany("INSERT INTO fusion_arrays VALUES (?, ?, ?, ?, ?, ?)", rows)
            return gen

        self.gen = self._write(action)
        if self._background:
            self._worker = self._store.background_writer()

    def write(self, writer, sl: slice, arrays: dict) -> None:
        """One transaction per block (a durable commit is an fsync), stored as rows of at most
        PIECE_BYTES each, encoded one at a time (in the background, one row ahead of the inserts):
        the transient copies stay small whatever the block."""
        gen, worker = self.gen, self._worker

        def action(conn):
            _check_alive(conn, gen)  # else its rows would outlive the run a later commit deleted
            rows = _rows(gen, sl, arrays)
            with contextlib.closing(rows if worker is None else worker.ahead(rows)) as rows:
                for row in rows:
                    conn.execute("INSERT INTO fusion_arrays VALUES (?, ?, ?, ?, ?, ?)", row)
                    del row

        if worker is None:
            self._write(action)
        else:
            worker.submit(action)

    def flush(self) -> None:
        if self._worker is not None:
            self._worker.wait()

    def abort(self) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.close(quiet=True)

    def commit(self, writer, names) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            worker.close()  # every block stored (or its error raised) before the run is marked committed
        gen = self.gen
        doc = store.check_json_doc(writer.doc(names), "fusion info")
        fb = store.encode_array(writer.frequency_hz)

        def action(conn):
            _check_alive(conn, gen)
            conn.execute(
                "UPDATE fusion_runs SET committed = 1, doc = ?, crc = ? WHERE gen = ?",
                (doc, store.crc(gen, 1, doc, fb), gen),
            )
            conn.execute("DELETE FROM fusion_arrays WHERE gen != ?", (gen,))
            conn.execute("DELETE FROM fusion_runs WHERE gen != ?", (gen,))

        self._write(action)


def put_memory_fusion(conn, fusion: StoredFusion, gen: int = 1) -> None:
    """Write a whole in-memory result as committed generation ``gen`` (Campaign.save)."""
    doc = store.encode_json(
        {
            "placement_ids": fusion.placement_ids,
            "point_ids": fusion.point_ids,
            "info": fusion.info,
            "names": list(fusion.names),
        }
    )
    fb = store.encode_array(fusion.frequency_hz)
    conn.execute(
        "INSERT INTO fusion_runs (gen, committed, doc, frequency, crc) VALUES (?, 1, ?, ?, ?)",
        (gen, doc, fb, store.crc(gen, 1, doc, fb)),
    )
    rows = []
    for name, arr in fusion.point_arrays.items():
        blob = store.encode_array(arr)
        rows.append((gen, name, -1, -1, blob, _array_crc(gen, name, -1, -1, blob)))
    for name in fusion.names:
        for line0, line1, arr in fusion._fetch(name, 0, fusion.n_lines):
            blob = store.encode_array(arr)
            rows.append((gen, name, line0, line1, blob, _array_crc(gen, name, line0, line1, blob)))
    conn.executemany("INSERT INTO fusion_arrays VALUES (?, ?, ?, ?, ?, ?)", rows)


def drop_fusions_using(conn, source: str, placement_id: str) -> bool:
    """Delete every fused result (committed or still being written) that used ``placement_id``.

    Inside the write transaction that removes the placement: a fusion naming a placement the file
    no longer has would make the file fail its reference checks. Returns whether a committed one went.
    """
    gone = False
    for gen, committed, text in conn.execute("SELECT gen, committed, doc FROM fusion_runs").fetchall():
        doc = store.decode_json(text, "the stored fusion", source)
        if placement_id in (doc.get("placement_ids") or ()):
            conn.execute("DELETE FROM fusion_arrays WHERE gen = ?", (gen,))
            conn.execute("DELETE FROM fusion_runs WHERE gen = ?", (gen,))
            gone = gone or bool(committed)
    return gone


def read_file_fusion(conn, source: str, *, in_memory: bool = False):
    """The committed fused result of an open file, or None; ``in_memory`` reads every block now."""
    row = conn.execute(
        "SELECT gen, doc, frequency, crc FROM fusion_runs WHERE committed = 1 ORDER BY gen DESC LIMIT 1"
    ).fetchone()
    if row is None:
        return None
    gen, text, fb, c = row
    if c != store.crc(gen, 1, text, fb):
        raise store.bad_crc(source, "the stored fusion")
    doc = store.decode_json(text, "the stored fusion", source)
    freq = store.decode_array(fb, "the stored fusion's frequencies", source)
    point_arrays = {}
    for name, blob, c in conn.execute("SELECT name, data, crc FROM fusion_arrays WHERE gen = ? AND line0 = -1", (gen,)):
        if c != _array_crc(gen, name, -1, -1, blob):
            raise store.bad_crc(source, f"fused point array {name!r}")
        point_arrays[name] = store.decode_array(blob, f"fused point array {name!r}", source)

    def fetch(name, start, stop):
        """The rows over lines start..stop, one at a time (each a read-only view of its blob)."""
        try:
            rows = conn.execute(
                "SELECT line0, line1, data, crc FROM fusion_arrays WHERE gen = ? AND name = ? AND "
                "line0 >= 0 AND line1 > ? AND line0 < ? ORDER BY line0",
                (gen, name, start, stop),
            )
            while True:
                row = rows.fetchone()
                if row is None:
                    return
                line0, line1, blob, c = row
                if c != _array_crc(gen, name, line0, line1, blob):
                    raise store.bad_crc(source, f"fused array {name!r} (lines {line0}..{line1 - 1})")
                yield line0, line1, store.decode_array_view(blob, f"fused array {name!r}", source)
                del row, blob
        except sqlite3.ProgrammingError:
            raise InputError(f"{source}: the campaign was closed; open it again to read its stored fusion") from None
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None

    try:
        names = tuple(doc["names"])
        if in_memory:
            blocks = {n: list(fetch(n, 0, len(freq))) for n in names}
            return memory_fusion(doc["placement_ids"], doc["point_ids"], freq, doc["info"], point_arrays, blocks)
        freq.flags.writeable = False
        return StoredFusion(
            list(doc["placement_ids"]), list(doc["point_ids"]), freq, doc["info"], point_arrays, names, fetch
        )
    except (KeyError, TypeError) as exc:
        raise FileFormatError(f"{source}: damaged campaign file: the stored fusion is malformed ({exc!r})") from None
