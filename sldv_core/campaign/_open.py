"""Opening a campaign file: its header checked before SQLite sees it, journal recovery, the integrity check.

Split from :mod:`sldv_core.campaign._store` (the schema, the rows and the writes); the
messages are the ones ``docs/errors.md`` lists for damaged, foreign, newer and
half-written files.
"""

from __future__ import annotations

import os
import sqlite3
import struct
from pathlib import Path

from ..exceptions import FileFormatError, ReadOnlyCampaignError
from . import _store as store

__all__ = ["open_checked", "integrity_check", "may_write"]

_MAGIC = b"SQLite format 3\x00"


def _check_header(path: Path, source: str) -> bytes:
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(100)
    except FileNotFoundError:
        raise FileFormatError(f"{source}: no such campaign file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{source}: is a directory, not a campaign file") from None
    except PermissionError:
        raise ReadOnlyCampaignError(f"{source}: this user may not read the campaign file") from None
    if size == 0:
        raise FileFormatError(f"{source}: empty file (0 bytes), not a campaign file")
    if not (head.startswith(_MAGIC) or (len(head) < 16 and _MAGIC.startswith(head))):
        raise FileFormatError(
            f"{source}: not an sldv campaign file (not an SQLite database; starts with {head[:16]!r})"
        )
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
    counter, n_pages, valid_for = (struct.unpack(">I", head[o : o + 4])[0] for o in (24, 28, 92))
    if size % page:
        raise FileFormatError(
            f"{source}: truncated or damaged campaign file ({size} bytes is not a whole number of {page}-byte pages)"
        )
    if valid_for == counter and n_pages and size < n_pages * page:
        raise FileFormatError(
            f"{source}: truncated campaign file ({size} bytes; its header says "
            f"{n_pages} pages of {page} bytes = {n_pages * page} bytes)"
        )


def may_write(path: Path) -> bool:
    """Whether this user may write the file and create the journal beside it."""
    return os.access(path, os.W_OK) and os.access(path.parent if str(path.parent) else ".", os.W_OK | os.X_OK)


def _needs_recovery(source: str, journal: Path) -> ReadOnlyCampaignError:
    return ReadOnlyCampaignError(
        f"{source}: an interrupted write left its journal ({journal.name}) to be rolled back; this needs recovery "
        f"by someone who can write the file (open it once with write access); the file is not damaged"
    )


def open_checked(path, *, readonly: bool) -> tuple[sqlite3.Connection, int, bool]:
    """Open a campaign file after checking what it is; returns (connection, format version, writable).

    ``readonly`` opens without write access. A file this user may not write is
    opened read-only whatever was asked (writes then raise ReadOnlyCampaignError).
    """
    path = Path(path)
    source = str(path)
    _check_header(path, source)
    journal = Path(source + "-journal")
    writable = may_write(path)
    try:
        hot = journal.stat().st_size > 0
    except OSError:  # no journal (or it went away just now)
        hot = False
    # A crash may have left a hot journal: only a read-write connection can roll the torn transaction back.
    ro = (readonly and not hot) or not writable
    try:
        conn = (
            store.connect(path, readonly=ro)
            if not ro
            else sqlite3.connect(
                f"file:{path.resolve().as_posix()}?mode=ro",
                uri=True,
                isolation_level=None,
                timeout=store.BUSY_TIMEOUT_S,
            )
        )
    except sqlite3.Error as exc:
        if hot and not writable:
            raise _needs_recovery(source, journal) from None
        raise FileFormatError(f"{source}: cannot open campaign file ({exc})") from None
    try:
        try:
            conn.execute("PRAGMA schema_version").fetchone()  # forces header read and journal recovery
            app_id = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            if hot and not writable:
                raise _needs_recovery(source, journal) from None
            raise store.sqlite_error(source, exc) from None
        if app_id != store.APPLICATION_ID:
            raise FileFormatError(
                f"{source}: not an sldv campaign file (SQLite application_id "
                f"{app_id:#x}, expected {store.APPLICATION_ID:#x} 'SLDV')"
            )
        if version > store.FORMAT_VERSION:
            raise FileFormatError(
                f"{source}: campaign file format version {version} is newer than this sldv "
                f"understands ({store.FORMAT_VERSION}); upgrade sldv to read it"
            )
        if version < 1:
            raise FileFormatError(f"{source}: damaged campaign file (format version {version} is not valid)")
        _check_size(path, source)
    except BaseException:
        conn.close()
        raise
    return conn, version, writable and not readonly


def integrity_check(conn, source: str) -> None:
    try:
        problems = [r[0] for r in conn.execute("PRAGMA integrity_check(5)").fetchall()]
    except sqlite3.DatabaseError as exc:
        raise store.sqlite_error(source, exc) from None
    if problems != ["ok"]:
        raise FileFormatError(f"{source}: damaged campaign file (SQLite integrity check: {problems[0]})")
