"""The file of a bound campaign: the one owner of its SQLite connection.

:class:`CampaignStore` holds what binding a campaign to a file means: the open
connection, the path, whether this process may write (and why not), the write
lock and its durable transactions, and the ``data_version`` that tells when
another process committed something. :class:`~sldv_core.campaign.Campaign` and
the parts it is made of (its measurements, stack and fusion storage) are given
the store and use only what it offers here; nothing else opens, closes or reads
the attributes of that connection.

The rules it keeps (``docs/campaign-format.md``): every write is one
``BEGIN IMMEDIATE`` transaction committed with ``synchronous=FULL`` before the
call returns, retried while another writer holds the lock and then
:class:`~sldv_core.exceptions.CampaignLockedError`; a read-only store refuses
writes with :class:`~sldv_core.exceptions.ReadOnlyCampaignError` before it
touches the file; every SQLite error leaves as an :class:`~sldv_core.exceptions.SLDVError`.
"""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..exceptions import FileFormatError, InputError, ReadOnlyCampaignError
from . import _open as opening
from . import _store as store
from ._fusion_worker import BlockWorker

__all__ = ["CampaignStore"]


class CampaignStore:
    """The open SQLite file of a bound campaign, with its path, read-only state, lock and transactions.

    Made by :meth:`open`; a campaign holds one for as long as it is bound.

    Parameters
    ----------
    conn : sqlite3.Connection
        The connection :func:`open_checked` returned (autocommit: the store opens every transaction).
    path : pathlib.Path
        The campaign file.
    readonly_reason : str or None
        Why this store may not write (the message of the error a write raises), or None.
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, *, readonly_reason: str | None = None):
        self._conn: sqlite3.Connection | None = conn
        self._path = Path(path)
        self._readonly = readonly_reason
        self._data_version = None
        #: ``on_change(conn)`` runs inside a write's transaction (and :meth:`refresh`) when another
        #: connection committed since the store last looked: the campaign catches up there.
        self.on_change: Callable[[sqlite3.Connection], None] | None = None

    @classmethod
    def open(cls, path: str | Path, *, readonly: bool = False) -> tuple[CampaignStore, int]:
        """Open a campaign file after checking what it is (header, application id, version, size).

        Parameters
        ----------
        path : str or pathlib.Path
        readonly : bool
            Open without write access. A file this user may not write opens read-only whatever is asked.

        Returns
        -------
        store : CampaignStore
        version : int
            The file's format version.
        """
        p = Path(path)
        conn, version, writable = opening.open_checked(p, readonly=readonly)
        reason = None
        if not writable:
            reason = (
                f"{p}: campaign opened read-only"
                if readonly
                else f"{p}: read-only: this user may not write the campaign file (or its folder)"
            )
        return cls(conn, p, readonly_reason=reason), version

    # ------------------------------------------------------------------ state
    @property
    def path(self) -> Path:
        """The campaign file."""
        return self._path

    @property
    def source(self) -> str:
        """The file's name as error messages give it."""
        return str(self._path)

    @property
    def readonly(self) -> bool:
        """Whether writes are refused."""
        return self._readonly is not None

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` released the connection."""
        return self._conn is None

    def connection(self) -> sqlite3.Connection:
        """The open connection, for a read that spans several calls (a stream, a stored fusion's rows).

        Raises
        ------
        InputError
            The store was closed.
        """
        if self._conn is None:
            raise InputError(f"campaign {self._path} is closed; Campaign.open() it again")
        return self._conn

    def close(self) -> None:
        """Release the connection (nothing to flush: every write was committed)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    # ------------------------------------------------------------------ reading
    @contextlib.contextmanager
    def reading(self) -> Iterator[sqlite3.Connection]:
        """The connection to read from; a closed store reads through a short-lived read-only one.

        SQLite errors of the read leave as :class:`~sldv_core.exceptions.FileFormatError`.
        """
        source = self.source
        if self._conn is not None:
            conn, temporary = self._conn, False
        else:
            try:
                conn = sqlite3.connect(
                    f"file:{self._path.resolve().as_posix()}?mode=ro",
                    uri=True,
                    isolation_level=None,
                    timeout=store.BUSY_TIMEOUT_S,
                )
            except sqlite3.Error as exc:
                raise FileFormatError(f"{source}: cannot open campaign file ({exc})") from None
            temporary = True
        try:
            yield conn
        except sqlite3.DatabaseError as exc:  # never a raw sqlite3 error out of a read
            raise store.sqlite_error(source, exc) from None
        finally:
            if temporary:
                conn.close()

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[sqlite3.Connection]:
        """One read transaction on the open connection: everything read inside sees one state of the file.

        Opening reads the head and checks the references on one snapshot, not across a commit
        another process makes in between; the store then counts what it read as seen.
        """
        conn = self.connection()
        conn.execute("BEGIN")
        try:
            self._data_version = conn.execute("PRAGMA data_version").fetchone()[0]
            yield conn
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    def integrity_check(self) -> None:
        """SQLite's integrity check of the B-trees (a whole-file read; the CRCs check the payloads)."""
        opening.integrity_check(self.connection(), self.source)

    # ------------------------------------------------------------------ writing
    def refuse_if_readonly(self) -> None:
        """Raise :class:`~sldv_core.exceptions.ReadOnlyCampaignError` (with the reason) if the store is read-only.

        Raises
        ------
        ReadOnlyCampaignError
            The store is read-only; the file was not touched.
        """
        if self._readonly is not None:
            raise ReadOnlyCampaignError(self._readonly)

    def _catch_up(self, conn: sqlite3.Connection) -> None:
        version = conn.execute("PRAGMA data_version").fetchone()[0]
        if version == self._data_version:
            return
        if self.on_change is not None:
            self.on_change(conn)
        self._data_version = version

    def write(self, action: Callable[[sqlite3.Connection], Any]) -> Any:
        """Run ``action(conn)`` in one durable transaction and return what it returns.

        Inside the transaction, before ``action``, :attr:`on_change` catches up with what other
        connections committed. The transaction takes the write lock (``BEGIN IMMEDIATE``), is
        retried while another writer holds it, and commits with a sync before this returns.

        Raises
        ------
        ReadOnlyCampaignError
            The store is read-only (nothing was tried).
        CampaignLockedError, CampaignWriteError
            The write failed; it was rolled back and the store stays usable.
        """
        conn = self.connection()
        self.refuse_if_readonly()

        def caught_up(c):
            self._catch_up(c)
            return action(c)

        return store.run_write(conn, self.source, caught_up)

    def check_writable(self) -> None:
        """Raise now if a write would be refused: read-only, no permission, or locked for too long.

        Raises
        ------
        ReadOnlyCampaignError
            Opened read-only, or this user may not write the file (or its folder).
        CampaignLockedError
            Another writer kept the lock for longer than the retries wait.
        """
        conn = self.connection()
        if self._readonly is not None:
            raise ReadOnlyCampaignError(self._readonly)
        if not opening.may_write(self._path):
            raise ReadOnlyCampaignError(
                f"{self._path}: read-only: this user may not write the campaign file (or its folder)"
            )
        store.run_write(conn, self.source, lambda c: None)

    def refresh(self) -> None:
        """Catch up (:attr:`on_change`) with what other connections committed, in one read transaction."""
        conn = self.connection()
        try:
            conn.execute("BEGIN")
            try:
                self._catch_up(conn)
            finally:
                conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(self.source, exc) from None

    def background_writer(self) -> BlockWorker:
        """A worker that runs write transactions on a thread and connection of its own (a fusion's blocks).

        Raises
        ------
        ReadOnlyCampaignError
            The store is read-only.
        """
        self.connection()
        self.refuse_if_readonly()
        return BlockWorker(self._path)

    def copy_to(self, path: Path) -> None:
        """Write a copy of the whole file to ``path`` atomically (SQLite's online backup)."""
        store.copy_file(self.connection(), path)
