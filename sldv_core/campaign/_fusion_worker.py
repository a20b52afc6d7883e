"""The background writer of a stored fusion: blocks encoded and inserted by a thread of their own.

The worker has an SQLite connection of its own, opened by the file's name and checked to be the same file.
"""

from __future__ import annotations

import os
import sqlite3
from concurrent.futures import ThreadPoolExecutor

from ..exceptions import CampaignWriteError
from . import _store as store

__all__ = ["BlockWorker", "file_identity"]

_END = object()


def file_identity(path) -> tuple | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


class BlockWorker:
    """One thread, with its own connection to ``path``, storing a fusion's blocks one transaction at a time.

    Its own connection, not the caller's: SQLite keeps one error code per connection, so two
    threads sharing one could each read the other's (a busy seen as "another row available" and
    not retried), and a connection serialises its calls, so the caller could not read the next
    block meanwhile. The connection lives and dies on the worker thread (sqlite3's rule).
    """

    def __init__(self, path):
        self._path, self._source = path, str(path)
        self._file = file_identity(path)  # (device, inode): made just after the caller's connection began the run
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sldv-fusion-writer")
        # Encodes the next row while the writer inserts this one: copying a block into its rows and
        # taking their CRCs was a tenth of the writer's time, spent holding the file's write lock.
        self._encoder = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sldv-fusion-encoder")
        self._conn = None
        self._pending = None

    def _run(self, action):
        if self._conn is None:
            try:
                self._conn = store.connect(self._path)
            except sqlite3.Error as exc:
                raise store.write_error(self._source, exc) from None
            if file_identity(self._path) != self._file:  # opened by name: it must still be the same file
                raise CampaignWriteError(
                    f"{self._source}: the campaign file was moved or replaced during the fusion; run it again"
                )
        return store.run_write(self._conn, self._source, action)

    def _close_conn(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def ahead(self, items):
        """Iterate ``items`` (an iterator) with its next item computed on the encoder thread meanwhile.

        At most two items are alive at once; closing the iteration waits for the one in progress.
        """
        nxt = self._encoder.submit(next, items, _END)
        try:
            while True:
                item = nxt.result()
                if item is _END:
                    return
                nxt = self._encoder.submit(next, items, _END)
                yield item
                del item
        finally:
            if not nxt.cancel():
                try:
                    nxt.result()
                except Exception:  # the iteration already stopped for a reason of its own
                    pass

    def submit(self, action) -> None:
        """Run ``action(conn)`` in one durable transaction on the worker, after the previous one ended."""
        self.wait()
        self._pending = self._pool.submit(self._run, action)

    def wait(self) -> None:
        """Wait for the transaction in progress; raise its error."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self, *, quiet: bool = False) -> None:
        """Wait for the transaction in progress (its error raised unless ``quiet``) and stop the thread."""
        try:
            self.wait()
        except Exception:
            if not quiet:
                raise
        finally:
            self._pool.submit(self._close_conn).result()
            self._pool.shutdown()
            self._encoder.shutdown()
