"""The campaign file: an SQLite database with a fixed schema (see docs/campaign-format.md).

Layout: ``PRAGMA application_id`` = 'SLDV', ``PRAGMA user_version`` = the
format version; tables ``meta``, ``geometry``, ``point_batches``,
``placements``, ``axes`` (each distinct frequency axis once), ``measurements``
and ``measurement_chunks`` (values cut into chunks of frequency lines, so that a
block of lines is read without decoding whole spectra), and the stored fused
result (``fusion_runs``, ``fusion_arrays``). Every row carries a CRC-32 of all
its fields, because SQLite's own integrity check covers the B-tree structure
but not the bytes of a payload.

Version 1 files (whole ``.npy`` spectra in one column) are still read by
:func:`read_v1_rows`; they are upgraded by saving them again.
"""

from __future__ import annotations

import sqlite3
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_file
from ..exceptions import CampaignLockedError, CampaignWriteError, FileFormatError, ReadOnlyCampaignError

# The payload codec, re-exported: the storage layer's callers write store.crc, store.encode_array...
from ._codec import (  # noqa: F401
    DTYPES,
    RowCrcs,
    batch_row_crcs,
    batch_value_crcs,
    check_json_doc,
    crc,
    decode_array,
    decode_array_view,
    decode_json,
    dtype_code,
    encode_array,
    encode_array_buffer,
    encode_json,
    record_crc,
    row_crc,
    value_crc,
    value_dtype,
)

FORMAT_NAME = "sldv-campaign"
FORMAT_VERSION = 2
APPLICATION_ID = 0x534C4456  # "SLDV"
CHUNK_LINES = 256  # frequency lines (or samples) per stored chunk of a measurement
BUSY_TIMEOUT_S = 10.0  # SQLite waits this long for another writer's lock...
WRITE_ATTEMPTS = 3  # ...this many times, before CampaignLockedError
PAGE_SIZE = 65536  # bytes per SQLite page of a new file (see init_schema)

SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE geometry (id INTEGER PRIMARY KEY CHECK (id = 1), path TEXT, vertices BLOB, faces BLOB,
                       crc INTEGER NOT NULL);
CREATE TABLE structure (id INTEGER PRIMARY KEY CHECK (id = 1), node_ids BLOB NOT NULL, nodes BLOB,
                        lines BLOB NOT NULL, doc TEXT NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE point_batches (batch INTEGER PRIMARY KEY, ids TEXT NOT NULL, xyz BLOB NOT NULL, normals BLOB,
                            crc INTEGER NOT NULL);
CREATE TABLE placements (seq INTEGER PRIMARY KEY, placement_id TEXT NOT NULL UNIQUE, doc TEXT NOT NULL,
                         crc INTEGER NOT NULL);
CREATE TABLE axes (axis_id INTEGER PRIMARY KEY, data BLOB NOT NULL UNIQUE, crc INTEGER NOT NULL);
CREATE TABLE measurements (seq INTEGER PRIMARY KEY, placement_id TEXT NOT NULL, point_id TEXT NOT NULL,
                           kind TEXT NOT NULL, dtype TEXT NOT NULL, n_lines INTEGER NOT NULL, axis_id INTEGER,
                           inputs BLOB, doc TEXT NOT NULL, head BLOB NOT NULL, reference BLOB,
                           value_crc INTEGER NOT NULL, crc INTEGER NOT NULL, UNIQUE (placement_id, point_id));
CREATE TABLE measurement_chunks (seq INTEGER NOT NULL, chunk INTEGER NOT NULL, data BLOB NOT NULL,
                                 crc INTEGER NOT NULL, PRIMARY KEY (seq, chunk));
CREATE INDEX chunks_by_chunk ON measurement_chunks (chunk, seq);
CREATE TABLE fusion_runs (gen INTEGER PRIMARY KEY, committed INTEGER NOT NULL, doc TEXT NOT NULL,
                          frequency BLOB NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE fusion_arrays (gen INTEGER NOT NULL, name TEXT NOT NULL, line0 INTEGER NOT NULL,
                            line1 INTEGER NOT NULL, data BLOB NOT NULL, crc INTEGER NOT NULL,
                            PRIMARY KEY (gen, name, line0));
"""


# ---------------------------------------------------------------------------- encoding


# ---------------------------------------------------------------------------- connections
def connect(path: Path, *, readonly: bool = False) -> sqlite3.Connection:
    """A connection waiting up to BUSY_TIMEOUT_S for locks; read-write ones commit durably."""
    uri = f"file:{Path(path).resolve().as_posix()}?mode={'ro' if readonly else 'rw'}"
    conn = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=BUSY_TIMEOUT_S)
    if not readonly:
        # Rollback journal (not WAL) keeps everything in the one file; FULL syncs the journal and the
        # database on every commit, so a commit that returned survives a crash or power loss.
        conn.execute("PRAGMA journal_mode=DELETE")
        conn.execute("PRAGMA synchronous=FULL")
        # Debian builds SQLite with SECURE_DELETE on: freeing a page then journals and zeroes it, so
        # replacing a 768 MB fused result cost 2.2 s of writes (0.1 s with FAST, which zeroes only
        # what costs no extra I/O). Nothing in a campaign is secret; everything deleted is replaced.
        conn.execute("PRAGMA secure_delete=FAST")
    return conn


class transaction:
    """``with transaction(conn):`` BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error."""

    def __init__(self, conn: sqlite3.Connection):
        self.conn = conn

    def __enter__(self):
        self.conn.execute("BEGIN IMMEDIATE")
        return self.conn

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.conn.execute("COMMIT")
        elif self.conn.in_transaction:
            try:
                self.conn.execute("ROLLBACK")
            except sqlite3.Error:
                pass  # SQLite already rolled back (e.g. after a disk-full error)
        return False


def write_error(source: str, exc: sqlite3.Error) -> CampaignWriteError:
    """The SLDVError for an SQLite error met while writing."""
    text = str(exc)
    if "readonly" in text or "read-only" in text:
        return ReadOnlyCampaignError(f"{source}: campaign file is read-only for this user ({text})")
    if "locked" in text or "busy" in text:
        return CampaignLockedError(
            f"{source}: another process kept the campaign file locked for "
            f"{WRITE_ATTEMPTS} x {BUSY_TIMEOUT_S:g} s ({text}); try again"
        )
    return CampaignWriteError(f"{source}: cannot write the campaign file ({text})")


def run_write(conn: sqlite3.Connection, source: str, action):
    """``action(conn)`` in one durable BEGIN IMMEDIATE transaction, retried while another writer holds the lock.

    Every SQLite error becomes a :class:`CampaignWriteError`; the connection is
    left usable (rolled back).
    """
    for attempt in range(WRITE_ATTEMPTS):
        try:
            with transaction(conn):
                return action(conn)
        except sqlite3.OperationalError as exc:
            if ("locked" in str(exc) or "busy" in str(exc)) and attempt + 1 < WRITE_ATTEMPTS:
                time.sleep(0.05 * (attempt + 1))
                continue
            raise write_error(source, exc) from None
        except sqlite3.Error as exc:
            raise write_error(source, exc) from None
    raise AssertionError("unreachable")  # pragma: no cover


def init_schema(conn: sqlite3.Connection) -> None:
    # 64 KiB pages (the largest SQLite has): a stored chunk (256 complex lines, 4 KiB) then fits in a page
    # with others instead of spilling into an overflow page, and a big fused block is a chain of 16x fewer
    # pages, so streaming, writing and deleting the old result touch 16x fewer pages. Set before the first
    # table; any SQLite reads any page size, so the format is unchanged.
    conn.execute(f"PRAGMA page_size={PAGE_SIZE}")
    conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
    conn.execute(f"PRAGMA user_version={FORMAT_VERSION}")
    conn.executescript(SCHEMA)


def put_meta(conn, key: str, value) -> None:
    text = encode_json(value)
    conn.execute("INSERT OR REPLACE INTO meta (key, value, crc) VALUES (?, ?, ?)", (key, text, crc(key, text)))


def put_geometry(conn, path, vertices, faces) -> None:
    vb, fb = encode_array(vertices), encode_array(faces)
    conn.execute(
        "INSERT OR REPLACE INTO geometry (id, path, vertices, faces, crc) VALUES (1, ?, ?, ?, ?)",
        (path, vb, fb, crc(1, path, vb, fb)),
    )


def put_structure(conn, node_ids, nodes, lines, doc: dict) -> None:
    """The structure's node ids, its nodes (None: the mesh's vertices), line segments and declared units."""
    ib, nb, lb, text = encode_array(node_ids), encode_array(nodes), encode_array(lines), encode_json(doc)
    conn.execute(
        "INSERT OR REPLACE INTO structure (id, node_ids, nodes, lines, doc, crc) VALUES (1, ?, ?, ?, ?, ?)",
        (ib, nb, lb, text, crc(1, ib, nb, lb, text)),
    )


def put_points(conn, batch: int, ids, xyz, normals) -> None:
    it, xb, nb = encode_json(list(ids)), encode_array(xyz), encode_array(normals)
    conn.execute(
        "INSERT INTO point_batches (batch, ids, xyz, normals, crc) VALUES (?, ?, ?, ?, ?)",
        (batch, it, xb, nb, crc(batch, it, xb, nb)),
    )


def put_placement(conn, seq: int, placement_id: str, doc: dict, *, replace: bool = False) -> None:
    text = encode_json(doc)
    verb = "INSERT OR REPLACE" if replace else "INSERT"
    conn.execute(
        f"{verb} INTO placements (seq, placement_id, doc, crc) VALUES (?, ?, ?, ?)",
        (seq, placement_id, text, crc(seq, placement_id, text)),
    )


def delete_placement(conn, placement_id: str) -> None:
    conn.execute("DELETE FROM placements WHERE placement_id = ?", (placement_id,))


def axis_id_for(conn, blob: bytes) -> int:
    """The id of this encoded frequency axis, stored now if the file does not have it (inside a transaction)."""
    row = conn.execute("SELECT axis_id FROM axes WHERE data = ?", (blob,)).fetchone()
    if row is not None:
        return row[0]
    axis_id = conn.execute("SELECT COALESCE(MAX(axis_id), 0) + 1 FROM axes").fetchone()[0]
    conn.execute("INSERT INTO axes (axis_id, data, crc) VALUES (?, ?, ?)", (axis_id, blob, crc(axis_id, blob)))
    return axis_id


def next_seq(conn, table: str) -> int:
    return conn.execute(f"SELECT COALESCE(MAX(seq), 0) + 1 FROM {table}").fetchone()[0]


@dataclass(frozen=True)
class MeasurementRow:
    """One measurement as :func:`measurement_rows` stores it.

    Parameters
    ----------
    seq : int
        Its row number (append order).
    pid, ptid : str
        Its placement and point ids.
    kind : str
        ``"spectrum"`` or ``"time"``.
    code : str
        The values' type (a key of ``DTYPES``).
    n : int
        How many values.
    axis_id : int or None
        Its frequency axis (None for a time series).
    ib : bytes or None
        Its inputs (two little-endian float64).
    doc : str
        Its JSON document.
    raw : bytes
        Its ``n`` values as little-endian bytes of type ``code``.
    rb : bytes or None
        Its encoded reference.
    """

    seq: int
    pid: str
    ptid: str
    kind: str
    code: str
    n: int
    axis_id: int | None
    ib: bytes | None
    doc: str
    raw: bytes
    rb: bytes | None


@dataclass(frozen=True)
class RowBatch:
    """The measurements of one bulk append, as :func:`bulk_measurement_rows` stores them.

    Parameters
    ----------
    seq0 : int
        The row number of point 0 (point ``i`` gets ``seq0 + i``).
    pid : str
        The placement, shared by all.
    pts : list of str
        The point ids.
    kind, code, n, axis_id, doc
        As in :class:`MeasurementRow`, shared by all.
    ib : bytes or None
        Every point's inputs (16 bytes each).
    raw : bytes
        Every point's values (``n`` each).
    refs : list of bytes or None
        The encoded references of the points a call writes (``start..stop-1``), or None.
    docs : list of str or None
        Each point's own JSON document instead of the shared ``doc`` (measurements whose ``meta``
        differs per point, such as the coherence of imported readings), or None.
    """

    seq0: int
    pid: str
    pts: list
    kind: str
    code: str
    n: int
    axis_id: int | None
    ib: bytes | None
    doc: str
    raw: bytes
    refs: list | None = None
    docs: list | None = None


def measurement_rows(m: MeasurementRow):
    """The ``measurements`` row and the ``measurement_chunks`` rows of one measurement."""
    seq, pid, ptid, kind, code, n, axis_id, ib, doc = m.seq, m.pid, m.ptid, m.kind, m.code, m.n, m.axis_id, m.ib, m.doc
    raw, rb = m.raw, m.rb
    step = CHUNK_LINES * DTYPES[code].itemsize
    head = raw[:step]
    vc = value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head)
    row = (seq, pid, ptid, kind, code, n, axis_id, ib, doc, head, rb, vc, row_crc(seq, vc, doc, rb))
    if n <= CHUNK_LINES:
        return row, ()
    chunks = []
    for k in range(1, -(-n // CHUNK_LINES)):
        data = raw[k * step : (k + 1) * step]
        chunks.append((seq, k, data, record_crc(f"{seq}|{k}", data)))
    return row, chunks


def bulk_measurement_rows(b: RowBatch, start: int, stop: int):
    """:func:`measurement_rows` of points ``b.pts[start:stop]`` of one bulk append, with the same CRCs.

    ``b.refs`` holds the encoded references of ``start..stop-1`` (or is None). The fields
    shared by all the rows are formatted (and their CRC text encoded) once,
    not once per row: a bulk append of 100 000 single-line spectra is
    dominated by this loop.
    """
    seq0, pid, pts, kind, code, n, axis_id, ib, doc = b.seq0, b.pid, b.pts, b.kind, b.code, b.n, b.axis_id, b.ib, b.doc
    raw, refs, docs = b.raw, b.refs, b.docs
    width = n * DTYPES[code].itemsize
    step = CHUNK_LINES * DTYPES[code].itemsize
    hlen = min(width, step)
    # value_crc's text is f"{seq}|{len(pid)}:{pid}|{len(ptid)}:{ptid}|{kind}|{code}|{n}|{axis_id}|{ilen}|{hlen}"
    mid = f"|{len(pid)}:{pid}|"
    tail = f"|{kind}|{code}|{n}|{axis_id}|{-1 if ib is None else 16}|{hlen}"
    doc_crc_text = f"|{len(doc)}:{doc}|".encode("utf-8", "surrogatepass")
    crc32 = zlib.crc32
    rows, chunks = [], []
    for i in range(start, stop):
        seq, ptid = seq0 + i, pts[i]
        at = width * i
        head = raw[at : at + hlen]
        c = crc32(f"{seq}{mid}{len(ptid)}:{ptid}{tail}".encode("utf-8", "surrogatepass"))
        b_in = None
        if ib is not None:
            b_in = ib[16 * i : 16 * i + 16]
            c = crc32(b_in, c)
        vc = crc32(head, c)
        rb = None if refs is None else refs[i - start]
        if docs is not None:  # a document of its own: its CRC text too
            doc = docs[i]
            doc_crc_text = f"|{len(doc)}:{doc}|".encode("utf-8", "surrogatepass")
        # row_crc(seq, vc, doc, rb), its shared middle encoded once
        rc = crc32(b"-1" if rb is None else str(len(rb)).encode(), crc32(doc_crc_text, crc32(f"{seq}|{vc}".encode())))
        if rb is not None:
            rc = crc32(rb, rc)
        rows.append((seq, pid, ptid, kind, code, n, axis_id, b_in, doc, head, rb, vc, rc))
        for k in range(1, -(-n // CHUNK_LINES)):
            data = raw[at + k * step : at + min(width, (k + 1) * step)]
            chunks.append((seq, k, data, record_crc(f"{seq}|{k}", data)))
    # Inserted chunk by chunk (all the rows' chunk 1, then chunk 2...): SQLite lays rows out in insertion
    # order, so a streamed pass, which reads one chunk number of every measurement, reads adjacent pages
    # instead of every page of the file once per chunk number.
    chunks.sort(key=lambda ch: ch[1])
    return rows, chunks


INSERT_MEASUREMENT = (
    "INSERT INTO measurements (seq, placement_id, point_id, kind, dtype, n_lines, axis_id, inputs, "
    "doc, head, reference, value_crc, crc) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
INSERT_CHUNK = "INSERT INTO measurement_chunks (seq, chunk, data, crc) VALUES (?, ?, ?, ?)"
MEASUREMENT_COLUMNS = (
    "seq, placement_id, point_id, kind, dtype, n_lines, axis_id, inputs, doc, head, reference, value_crc, crc"
)
STREAM_COLUMNS = "seq, placement_id, point_id, kind, dtype, n_lines, axis_id, inputs, head, value_crc"
# What :func:`record_crc` hashes before a value chunk's data, formatted by SQLite (in C) from the stored
# fields, so that a streamed pass hashes each chunk with two zlib calls and no Python formatting; a
# mismatch is re-checked with the Python definition before the chunk is called damaged. (A row's value
# CRC text is formatted in Python, by RowCrcs, its shared parts once: faster than SQLite's printf.)
CHUNK_CRC_TEXT = "printf('%d|%d|B%d:', seq, chunk, length(data))"


def delete_measurement(conn, seq: int) -> None:
    conn.execute("DELETE FROM measurements WHERE seq = ?", (seq,))
    conn.execute("DELETE FROM measurement_chunks WHERE seq = ?", (seq,))


def check_measurement_row(row, source: str) -> str:
    """Verify one ``measurements`` row's CRC; returns its description for messages."""
    seq, pid, ptid, kind, code, n, axis_id, ib, doc, head, rb, vc, c = row
    what = f"measurement of point {ptid!r} from placement {pid!r}"
    if vc != value_crc(seq, pid, ptid, kind, code, n, axis_id, ib, head) or c != row_crc(seq, vc, doc, rb):
        raise bad_crc(source, what)
    return what


# ---------------------------------------------------------------------------- whole-file writes
def write_new_file(path: Path, fill) -> None:
    """Create a complete campaign file atomically: build it under a temporary name, then rename.

    ``fill(conn)`` writes the rows inside one transaction.
    """
    with atomic_file(path) as tmp:
        conn = sqlite3.connect(str(tmp), isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=DELETE")
            init_schema(conn)
            with transaction(conn):
                put_meta(conn, "chunk_lines", CHUNK_LINES)
                fill(conn)
        finally:
            conn.close()


def copy_file(conn: sqlite3.Connection, path: Path) -> None:
    """Write a copy of an open campaign database to ``path`` atomically (SQLite's online backup)."""
    with atomic_file(path) as tmp:
        dest = sqlite3.connect(str(tmp), isolation_level=None)
        try:
            conn.backup(dest)
        finally:
            dest.close()


def sqlite_error(source: str, exc: Exception) -> FileFormatError:
    if "locked" in str(exc):
        return FileFormatError(f"{source}: campaign file is locked by another process (SQLite: {exc}); try again")
    if "disk I/O error" in str(exc):  # the disk failed, or a write on the same connection did: not damage
        return FileFormatError(f"{source}: cannot read the campaign file (SQLite: {exc})")
    return FileFormatError(f"{source}: damaged campaign file (SQLite: {exc})")


def bad_crc(source: str, what: str):
    return FileFormatError(f"{source}: damaged campaign file: checksum mismatch in {what}")


def missing(source: str, what: str) -> FileFormatError:
    return FileFormatError(f"{source}: damaged campaign file: {what}")


# ---------------------------------------------------------------------------- reading
def read_head(conn, source: str, *, batches_after: int = 0, placements: bool = True) -> dict:
    """Meta, geometry, point batches (after ``batches_after``) and placements: what opening reads."""
    out: dict = {"meta": {}, "geometry": None, "points": [], "placements": []}
    for key, text, c in conn.execute("SELECT key, value, crc FROM meta"):
        if c != crc(key, text):
            raise bad_crc(source, f"meta entry {key!r}")
        out["meta"][key] = decode_json(text, f"meta entry {key!r}", source)
    if out["meta"].get("format") != FORMAT_NAME:
        raise FileFormatError(
            f"{source}: not an sldv campaign file (format {out['meta'].get('format')!r}, expected {FORMAT_NAME!r})"
        )
    for gid, gpath, vb, fb, c in conn.execute("SELECT id, path, vertices, faces, crc FROM geometry"):
        if c != crc(gid, gpath, vb, fb):
            raise bad_crc(source, "the geometry")
        out["geometry"] = (gpath, decode_array(vb, "mesh vertices", source), decode_array(fb, "mesh faces", source))
    out["structure"] = read_structure(conn, source)
    out["points"] = read_point_batches(conn, source, after=batches_after)
    if placements:
        out["placements"] = read_placements(conn, source)
    return out


def read_structure(conn, source: str):
    """(node ids, nodes or None, lines, doc) of the ``structure`` row, or None.

    Files written before the table existed (same format version: the table is optional and
    older sldv ignores it) have none.
    """
    if conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'structure'").fetchone() is None:
        return None
    for sid, ib, nb, lb, text, c in conn.execute("SELECT id, node_ids, nodes, lines, doc, crc FROM structure"):
        if c != crc(sid, ib, nb, lb, text):
            raise bad_crc(source, "the structure's nodes and lines")
        return (
            decode_array(ib, "structure node ids", source),
            decode_array(nb, "structure nodes", source),
            decode_array(lb, "structure lines", source),
            decode_json(text, "structure description", source),
        )
    return None


def read_point_batches(conn, source: str, *, after: int = 0) -> list:
    out = []
    for batch, ids, xb, nb, c in conn.execute(
        "SELECT batch, ids, xyz, normals, crc FROM point_batches WHERE batch > ? ORDER BY batch", (after,)
    ):
        if c != crc(batch, ids, xb, nb):
            raise bad_crc(source, f"measurement points (batch {batch})")
        out.append(
            (
                batch,
                decode_json(ids, "point ids", source),
                decode_array(xb, "point coordinates", source),
                decode_array(nb, "point normals", source),
            )
        )
    return out


def read_placements(conn, source: str) -> list:
    out = []
    for seq, pid, text, c in conn.execute("SELECT seq, placement_id, doc, crc FROM placements ORDER BY seq"):
        if c != crc(seq, pid, text):
            raise bad_crc(source, f"placement {pid!r}")
        out.append((seq, pid, decode_json(text, f"placement {pid!r}", source)))
    return out


def read_axis(conn, axis_id: int, source: str) -> tuple[bytes, np.ndarray]:
    row = conn.execute("SELECT data, crc FROM axes WHERE axis_id = ?", (axis_id,)).fetchone()
    if row is None:
        raise missing(source, f"frequency axis {axis_id} is missing")
    if row[1] != crc(axis_id, row[0]):
        raise bad_crc(source, f"frequency axis {axis_id}")
    axis = decode_array(row[0], f"frequency axis {axis_id}", source)
    axis.flags.writeable = False  # shared by every measurement on this axis
    return bytes(row[0]), axis


def check_references(conn, source: str, point_ids, placement_ids) -> None:
    """Every reference between rows resolves: raises FileFormatError naming the first that does not.

    Uses the indexes only (no measurement payload is read), so it stays fast on big files.
    """
    points, placements = set(point_ids), set(placement_ids)
    for (pid,) in conn.execute("SELECT DISTINCT placement_id FROM measurements"):
        if pid not in placements:
            raise missing(source, f"measurements refer to placement {pid!r}, which is not in the file")
    for (ptid,) in conn.execute("SELECT DISTINCT point_id FROM measurements"):
        if ptid not in points:
            raise missing(source, f"measurements refer to measurement point {ptid!r}, which is not in the file")
    row = conn.execute(
        "SELECT DISTINCT axis_id FROM measurements WHERE axis_id IS NOT NULL AND axis_id NOT IN "
        "(SELECT axis_id FROM axes) LIMIT 1"
    ).fetchone()
    if row is not None:
        raise missing(source, f"measurements refer to frequency axis {row[0]}, which is not in the file")
    row = conn.execute(
        "SELECT seq, chunk FROM measurement_chunks WHERE seq NOT IN (SELECT seq FROM measurements) LIMIT 1"
    ).fetchone()
    if row is not None:
        raise missing(source, f"value chunk {row[1]} belongs to measurement {row[0]}, which is not in the file")
    row = conn.execute(
        "SELECT gen, name FROM fusion_arrays WHERE gen NOT IN (SELECT gen FROM fusion_runs) LIMIT 1"
    ).fetchone()
    if row is not None:
        raise missing(source, f"fused array {row[1]!r} belongs to fused result {row[0]}, which is not in the file")


# ---------------------------------------------------------------------------- version 1
def read_v1_rows(conn, source: str) -> dict:
    """All rows of a version-1 file (whole ``.npy`` spectra), checked."""
    out = read_head(conn, source)
    out["points"] = [(ids, xyz, nrm) for _, ids, xyz, nrm in out["points"]]
    out["axes"], out["measurements"] = {}, []
    for axis_id, blob, c in conn.execute("SELECT axis_id, data, crc FROM axes"):
        if c != crc(axis_id, blob):
            raise bad_crc(source, f"frequency axis {axis_id}")
        axis = decode_array(blob, f"frequency axis {axis_id}", source)
        axis.flags.writeable = False
        out["axes"][axis_id] = (bytes(blob), axis)
    rows = conn.execute(
        "SELECT seq, placement_id, point_id, value, axis_id, reference, doc, crc FROM measurements ORDER BY seq"
    )
    for seq, pid, ptid, vb, axis_id, rb, text, c in rows:
        what = f"measurement of point {ptid!r} from placement {pid!r}"
        if c != crc(seq, pid, ptid, vb, axis_id, rb, text):
            raise bad_crc(source, what)
        if axis_id is not None and axis_id not in out["axes"]:
            raise missing(source, f"{what} refers to a missing frequency axis")
        out["measurements"].append(
            (
                seq,
                pid,
                ptid,
                decode_array(vb, what, source),
                axis_id,
                decode_array(rb, what, source),
                decode_json(text, what, source),
            )
        )
    return out
