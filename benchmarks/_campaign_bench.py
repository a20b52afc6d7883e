"""What the campaign benchmarks share: the command line, the scratch folder, SQLite's insert bound."""

from __future__ import annotations

import argparse
import contextlib
import shutil
import sqlite3
import tempfile
import time
from pathlib import Path


def parser(doc: str) -> argparse.ArgumentParser:
    """An argument parser described by the first line of ``doc``, with ``--dir``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--dir", type=Path, help="keep the files in this folder (default: a temporary one, removed)")
    return ap


@contextlib.contextmanager
def bench_folder(keep: Path | None, prefix: str):
    """``keep`` (created if needed, left in place), or a new temporary folder removed at the end."""
    folder = keep or Path(tempfile.mkdtemp(prefix=prefix))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        yield folder
    finally:
        if keep is None:
            shutil.rmtree(folder)


def raw_insert_bound(folder: Path, rows, chunk_rows=()) -> float:
    """SQLite alone: the same measurement rows (and value chunks), already encoded, in one transaction."""
    from sldv_core.campaign import _store as store

    path = folder / "raw.sqlite"
    if path.exists():
        path.unlink()
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.execute("PRAGMA synchronous=FULL")
    conn.executescript(store.SCHEMA)
    t0 = time.perf_counter()
    conn.execute("BEGIN IMMEDIATE")
    conn.executemany(store.INSERT_MEASUREMENT, rows)
    if chunk_rows:
        conn.executemany(store.INSERT_CHUNK, chunk_rows)
    conn.execute("COMMIT")
    t = time.perf_counter() - t0
    conn.close()
    path.unlink()
    return t
