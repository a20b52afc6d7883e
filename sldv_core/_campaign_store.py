"""The campaign file: an SQLite database with a fixed schema (see docs/campaign-format.md).

Layout: ``PRAGMA application_id`` = 'SLDV', ``PRAGMA user_version`` = the
format version; tables ``meta``, ``geometry``, ``point_batches``,
``placements``, ``axes`` (each distinct frequency axis once) and ``measurements``. Arrays are ``.npy`` blobs (exact, dtype
and shape included); structured data is JSON (floats round-trip exactly).
Every row carries a CRC-32 of all its fields, because SQLite's own integrity
check covers the B-tree structure but not the bytes of a payload.
"""

from __future__ import annotations

import io
import json
import os
import sqlite3
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

from ._atomic import fsync_dir, fsync_file, remove_quietly
from .exceptions import FileFormatError

FORMAT_NAME = "sldv-campaign"
FORMAT_VERSION = 1
APPLICATION_ID = 0x534C4456  # "SLDV"
_MAGIC = b"SQLite format 3\x00"

SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE geometry (id INTEGER PRIMARY KEY CHECK (id = 1), path TEXT, vertices BLOB, faces BLOB,
                       crc INTEGER NOT NULL);
CREATE TABLE point_batches (batch INTEGER PRIMARY KEY, ids TEXT NOT NULL, xyz BLOB NOT NULL, normals BLOB,
                            crc INTEGER NOT NULL);
CREATE TABLE placements (seq INTEGER PRIMARY KEY, placement_id TEXT NOT NULL UNIQUE, doc TEXT NOT NULL,
                         crc INTEGER NOT NULL);
CREATE TABLE axes (axis_id INTEGER PRIMARY KEY, data BLOB NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE measurements (seq INTEGER PRIMARY KEY, placement_id TEXT NOT NULL, point_id TEXT NOT NULL,
                           value BLOB NOT NULL, axis_id INTEGER, reference BLOB, doc TEXT NOT NULL,
                           crc INTEGER NOT NULL, UNIQUE (placement_id, point_id));
"""


# ---------------------------------------------------------------------------- encoding
def crc(*parts) -> int:
    """CRC-32 over length-prefixed fields (None, str, int and bytes are distinguished)."""
    c = 0
    for p in parts:
        if p is None:
            b = b"N"
        elif isinstance(p, str):
            b = b"S" + p.encode("utf-8")
        elif isinstance(p, int):
            b = b"I" + str(p).encode()
        else:
            b = b"B" + bytes(p)
        c = zlib.crc32(struct.pack("<Q", len(b)), c)
        c = zlib.crc32(b, c)
    return c


def encode_array(a) -> bytes | None:
    if a is None:
        return None
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def decode_array(blob, what: str, source: str):
    if blob is None:
        return None
    try:
        return np.load(io.BytesIO(blob), allow_pickle=False)
    except Exception as exc:  # numpy raises ValueError, OSError, EOFError... on bad bytes
        raise FileFormatError(f"{source}: damaged campaign file: {what} is not a readable array ({exc})") from None


def encode_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def decode_json(text, what: str, source: str):
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{source}: damaged campaign file: {what} is not valid JSON ({exc})") from None


# ---------------------------------------------------------------------------- connections
def connect(path: Path) -> sqlite3.Connection:
    """Read-write connection for appends: each transaction durable on COMMIT."""
    conn = sqlite3.connect(str(path), isolation_level=None, timeout=10.0)
    # Rollback journal (not WAL) keeps everything in the one file; FULL syncs the journal and the
    # database on every commit, so a commit that returned survives a crash or power loss.
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.execute("PRAGMA synchronous=FULL")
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
        else:
            self.conn.execute("ROLLBACK")
        return False


def init_schema(conn: sqlite3.Connection) -> None:
    conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
    conn.execute(f"PRAGMA user_version={FORMAT_VERSION}")
    conn.executescript(SCHEMA)


def put_meta(conn, key: str, value) -> None:
    text = encode_json(value)
    conn.execute("INSERT OR REPLACE INTO meta (key, value, crc) VALUES (?, ?, ?)", (key, text, crc(key, text)))


def put_geometry(conn, path, vertices, faces) -> None:
    vb, fb = encode_array(vertices), encode_array(faces)
    conn.execute("INSERT OR REPLACE INTO geometry (id, path, vertices, faces, crc) VALUES (1, ?, ?, ?, ?)",
                 (path, vb, fb, crc(1, path, vb, fb)))


def put_points(conn, batch: int, ids, xyz, normals) -> None:
    it, xb, nb = encode_json(list(ids)), encode_array(xyz), encode_array(normals)
    conn.execute("INSERT INTO point_batches (batch, ids, xyz, normals, crc) VALUES (?, ?, ?, ?, ?)",
                 (batch, it, xb, nb, crc(batch, it, xb, nb)))


def put_placement(conn, seq: int, placement_id: str, doc: dict, *, replace: bool = False) -> None:
    text = encode_json(doc)
    verb = "INSERT OR REPLACE" if replace else "INSERT"
    conn.execute(f"{verb} INTO placements (seq, placement_id, doc, crc) VALUES (?, ?, ?, ?)",
                 (seq, placement_id, text, crc(seq, placement_id, text)))


def put_axis(conn, axis_id: int, blob: bytes) -> None:
    """A frequency axis (an encoded array), stored once and referred to by the measurements."""
    conn.execute("INSERT INTO axes (axis_id, data, crc) VALUES (?, ?, ?)", (axis_id, blob, crc(axis_id, blob)))


def put_measurement(conn, seq: int, placement_id: str, point_id: str, value, axis_id, reference, doc: dict,
                    *, replace: bool = False) -> None:
    vb, rb, text = encode_array(value), encode_array(reference), encode_json(doc)
    if replace:
        conn.execute("DELETE FROM measurements WHERE placement_id = ? AND point_id = ?", (placement_id, point_id))
    conn.execute(
        "INSERT INTO measurements (seq, placement_id, point_id, value, axis_id, reference, doc, crc) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        (seq, placement_id, point_id, vb, axis_id, rb, text, crc(seq, placement_id, point_id, vb, axis_id, rb, text)),
    )


def write_new_file(path: Path, fill) -> None:
    """Create a complete campaign file atomically: build it under a temporary name, then rename.

    ``fill(conn)`` writes the rows inside one transaction.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        conn = connect(Path(tmp))
        try:
            init_schema(conn)
            with transaction(conn):
                fill(conn)
        finally:
            conn.close()
        fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp, tmp + "-journal")
        raise
    fsync_dir(path.parent)


# ---------------------------------------------------------------------------- reading
def _check_header(path: Path, source: str) -> bytes:
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(100)
    except FileNotFoundError:
        raise FileFormatError(f"{source}: no such campaign file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{source}: is a directory, not a campaign file") from None
    if size == 0:
        raise FileFormatError(f"{source}: empty file (0 bytes), not a campaign file")
    if not (head.startswith(_MAGIC) or (len(head) < 16 and _MAGIC.startswith(head))):
        raise FileFormatError(f"{source}: not an sldv campaign file (not an SQLite database; "
                              f"starts with {head[:16]!r})")
    if len(head) < 100:
        raise FileFormatError(f"{source}: truncated campaign file ({size} bytes, shorter than its 100-byte header)")
    return head


def _check_size(path: Path, source: str) -> None:
    with open(path, "rb") as fh:
        head = fh.read(100)
    size = path.stat().st_size
    page = struct.unpack(">H", head[16:18])[0]
    page = 65536 if page == 1 else page
    if page < 512 or page & (page - 1):
        raise FileFormatError(f"{source}: damaged campaign file (invalid page size {page} in the header)")
    counter, n_pages, valid_for = (struct.unpack(">I", head[o:o + 4])[0] for o in (24, 28, 92))
    if size % page:
        raise FileFormatError(f"{source}: truncated or damaged campaign file ({size} bytes is not a whole "
                              f"number of {page}-byte pages)")
    if valid_for == counter and n_pages and size < n_pages * page:
        raise FileFormatError(f"{source}: truncated campaign file ({size} bytes; its header says "
                              f"{n_pages} pages of {page} bytes = {n_pages * page} bytes)")


def read_file(path) -> dict:
    """All rows of a campaign file, checked; raises FileFormatError naming the problem."""
    path = Path(path)
    source = str(path)
    _check_header(path, source)
    hot_journal = Path(source + "-journal").exists()
    # Read-only unless a crash left a hot journal: then SQLite must roll the torn transaction back.
    uri = f"file:{path.resolve().as_posix()}?mode={'rw' if hot_journal else 'ro'}"
    try:
        conn = sqlite3.connect(uri, uri=True, isolation_level=None)
    except sqlite3.Error as exc:
        raise FileFormatError(f"{source}: cannot open campaign file ({exc})") from None
    try:
        try:
            conn.execute("PRAGMA schema_version").fetchone()  # forces header read and journal recovery
            app_id = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise _sqlite_error(source, exc) from None
        if app_id != APPLICATION_ID:
            raise FileFormatError(f"{source}: not an sldv campaign file (SQLite application_id "
                                  f"{app_id:#x}, expected {APPLICATION_ID:#x} 'SLDV')")
        if version > FORMAT_VERSION:
            raise FileFormatError(f"{source}: campaign file format version {version} is newer than this sldv "
                                  f"understands ({FORMAT_VERSION}); upgrade sldv to read it")
        if version < 1:
            raise FileFormatError(f"{source}: damaged campaign file (format version {version} is not valid)")
        _check_size(path, source)
        try:
            problems = [r[0] for r in conn.execute("PRAGMA integrity_check(5)").fetchall()]
        except sqlite3.DatabaseError as exc:
            raise _sqlite_error(source, exc) from None
        if problems != ["ok"]:
            raise FileFormatError(f"{source}: damaged campaign file (SQLite integrity check: {problems[0]})")
        try:
            return _read_rows(conn, source)
        except sqlite3.DatabaseError as exc:
            raise _sqlite_error(source, exc) from None
    finally:
        conn.close()


def _sqlite_error(source: str, exc: Exception) -> FileFormatError:
    if "locked" in str(exc):
        return FileFormatError(f"{source}: campaign file is locked by another process (SQLite: {exc}); try again")
    return FileFormatError(f"{source}: damaged campaign file (SQLite: {exc})")


def _bad_crc(source: str, what: str):
    return FileFormatError(f"{source}: damaged campaign file: checksum mismatch in {what}")


def _read_rows(conn, source: str) -> dict:
    out: dict = {"meta": {}, "geometry": None, "points": [], "placements": [], "axes": {}, "measurements": []}
    for key, text, c in conn.execute("SELECT key, value, crc FROM meta"):
        if c != crc(key, text):
            raise _bad_crc(source, f"meta entry {key!r}")
        out["meta"][key] = decode_json(text, f"meta entry {key!r}", source)
    if out["meta"].get("format") != FORMAT_NAME:
        raise FileFormatError(f"{source}: not an sldv campaign file (format {out['meta'].get('format')!r}, "
                              f"expected {FORMAT_NAME!r})")
    for gid, gpath, vb, fb, c in conn.execute("SELECT id, path, vertices, faces, crc FROM geometry"):
        if c != crc(gid, gpath, vb, fb):
            raise _bad_crc(source, "the geometry")
        out["geometry"] = (gpath, decode_array(vb, "mesh vertices", source), decode_array(fb, "mesh faces", source))
    for batch, ids, xb, nb, c in conn.execute("SELECT batch, ids, xyz, normals, crc FROM point_batches "
                                              "ORDER BY batch"):
        if c != crc(batch, ids, xb, nb):
            raise _bad_crc(source, f"measurement points (batch {batch})")
        out["points"].append((decode_json(ids, "point ids", source), decode_array(xb, "point coordinates", source),
                              decode_array(nb, "point normals", source)))
    for seq, pid, text, c in conn.execute("SELECT seq, placement_id, doc, crc FROM placements ORDER BY seq"):
        if c != crc(seq, pid, text):
            raise _bad_crc(source, f"placement {pid!r}")
        out["placements"].append((seq, pid, decode_json(text, f"placement {pid!r}", source)))
    for axis_id, blob, c in conn.execute("SELECT axis_id, data, crc FROM axes"):
        if c != crc(axis_id, blob):
            raise _bad_crc(source, f"frequency axis {axis_id}")
        axis = decode_array(blob, f"frequency axis {axis_id}", source)
        axis.flags.writeable = False  # shared by every measurement on this axis
        out["axes"][axis_id] = (bytes(blob), axis)
    rows = conn.execute("SELECT seq, placement_id, point_id, value, axis_id, reference, doc, crc "
                        "FROM measurements ORDER BY seq")
    for seq, pid, ptid, vb, axis_id, rb, text, c in rows:
        what = f"measurement of point {ptid!r} from placement {pid!r}"
        if c != crc(seq, pid, ptid, vb, axis_id, rb, text):
            raise _bad_crc(source, what)
        if axis_id is not None and axis_id not in out["axes"]:
            raise FileFormatError(f"{source}: damaged campaign file: {what} refers to a missing frequency axis")
        out["measurements"].append((seq, pid, ptid, decode_array(vb, what, source), axis_id,
                                    decode_array(rb, what, source), decode_json(text, what, source)))
    return out
