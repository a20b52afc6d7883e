"""Per-point scan status records: what a scan in progress has still to measure, what failed and why.

A measurement row says that a point was measured; nothing else in the file said
which points a scan means to measure, which it left out (hidden, out of range)
or which gave an unusable reading, and why. ``sldv scan`` writes these records
into the optional table ``scan_status`` (created by the first record, inside
the same transaction), so that a viewer following the file from another
process can show them. Files without the table read as before (no records);
an sldv that does not know the table ignores it: the format version stays 2.

Each row carries a CRC-32 over all its fields, as every other row does; ``seq``
grows with each write, so a follower reads only the records written since its
last look.
"""

from __future__ import annotations

import sqlite3
import zlib

from ..exceptions import FileFormatError, InputError

__all__ = ["STATUSES", "TABLE", "put_statuses", "read_statuses"]

#: What a status record may say (a measured point needs none: its measurement row says it).
STATUSES = ("to measure", "failed", "hidden", "out of range")

TABLE = """
CREATE TABLE IF NOT EXISTS scan_status (placement_id TEXT NOT NULL, point_id TEXT NOT NULL, status TEXT NOT NULL,
                                        reason TEXT NOT NULL, seq INTEGER NOT NULL, crc INTEGER NOT NULL,
                                        PRIMARY KEY (placement_id, point_id))
"""


def _crc(pid: str, pt: str, status: str, reason: str, seq: int) -> int:
    text = f"{len(pid)}:{pid}|{len(pt)}:{pt}|{status}|{len(reason)}:{reason}|{seq}"
    return zlib.crc32(text.encode("utf-8", "surrogatepass"))


def put_statuses(conn: sqlite3.Connection, pid: str, statuses: dict) -> None:
    """Write ``{point_id: (status, reason)}`` of placement ``pid`` (inside the caller's write transaction)."""
    rows = []
    for pt, (status, reason) in statuses.items():
        if status not in STATUSES:
            raise InputError(f"point {pt!r}: scan status must be one of {', '.join(STATUSES)}; got {status!r}")
        rows.append((str(pt), str(status), str(reason or "")))
    if not rows:
        return
    conn.execute(TABLE)
    (last,) = conn.execute("SELECT COALESCE(MAX(seq), 0) FROM scan_status").fetchone()
    conn.executemany(
        "INSERT OR REPLACE INTO scan_status (placement_id, point_id, status, reason, seq, crc) VALUES (?,?,?,?,?,?)",
        [(pid, pt, s, r, last + 1, _crc(pid, pt, s, r, last + 1)) for pt, s, r in rows],
    )


def read_statuses(conn: sqlite3.Connection, source: str, *, after: int = 0) -> tuple[dict, int]:
    """``({(placement_id, point_id): (status, reason)}, last seq)`` of the records written after ``after``."""
    try:
        rows = conn.execute(
            "SELECT placement_id, point_id, status, reason, seq, crc FROM scan_status WHERE seq > ? ORDER BY seq",
            (int(after),),
        ).fetchall()
    except sqlite3.OperationalError as exc:
        if "no such table" in str(exc):
            return {}, int(after)  # no scan has recorded a status in this file
        raise
    out, last = {}, int(after)
    for pid, pt, status, reason, seq, crc in rows:
        if crc != _crc(pid, pt, status, reason, seq) or status not in STATUSES:
            raise FileFormatError(
                f"{source}: damaged campaign file (the scan status of point {pt!r} from placement {pid!r} "
                "fails its checksum)"
            )
        out[(pid, pt)] = (status, reason)
        last = max(last, seq)
    return out, last
