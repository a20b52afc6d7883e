"""A measurement campaign: geometry, points, head placements and measurements, in one file.

:class:`Campaign` is the data model; its file is an SQLite database (format,
reasons and the concurrency it supports in ``docs/campaign-format.md``). A
campaign made with :meth:`Campaign.create` or :meth:`Campaign.open` is *bound*
to its file: every change is written through in its own transaction before the
call returns, so a measurement that :meth:`Campaign.append_measurement` accepted
survives a crash, and measurements are read from the file when asked for (opening
reads the metadata, points and placements only). :meth:`Campaign.load` reads a
whole file into an unbound campaign; :meth:`Campaign.save` writes a whole
campaign to a new file atomically (temporary file + rename).

Point ids and placement ids are strings (integers are converted with ``str``).
"""

from __future__ import annotations

import contextlib
import sqlite3
from pathlib import Path

import numpy as np

from .. import validation as v
from ..exceptions import CampaignWriteError, FileFormatError, InputError, ReadOnlyCampaignError, SLDVError
from ..geometry import TriangleMesh
from ..pose import Pose, Scanner, TargetSet
from ..version import __version__
from . import _bulk as bulk
from . import _fusion_store as fstore
from . import _open as opening
from . import _store as store
from ._fusion_store import FusionWriter, StoredFusion
from ._records import Measurement, Placement, check_json, now_utc, split_pose
from ._stack import StackAccess, StackBlock

__all__ = ["Campaign", "Placement", "Measurement", "StackBlock", "StoredFusion", "FusionWriter", "FORMAT_VERSION"]

FORMAT_VERSION = store.FORMAT_VERSION


class Campaign(bulk.MeasurementAccess, StackAccess, fstore.FusionAccess):
    """Everything about one test: geometry, measurement points, placements, measurements.

    Parameters
    ----------
    name, description : str
    mesh : TriangleMesh, optional
        Embedded structure geometry (mm).
    geometry_path : str, optional
        Or a path to the geometry file, kept as given.
    point_ids, points, normals : optional
        Measurement points (ids, (n, 3) mm, (n, 3) unit normals); see :meth:`add_points`.
    meta : dict, optional
        Free JSON-serialisable data.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from sldv_core.pose import Scanner
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "test.sldv"
    >>> c = Campaign.create(path, name="demo", point_ids=["1", "2"], points=[[0, 0, 0], [10, 0, 0]])
    >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    >>> c.append_measurement(pid, "1", [1 + 2j], frequency_hz=[45.0])
    >>> c.measured_points(pid)
    {'1'}
    >>> c.close()
    >>> Campaign.load(path).measurement(pid, "1").value.tolist()
    [(1+2j)]
    """

    def __init__(
        self,
        *,
        name: str = "",
        description: str = "",
        mesh: TriangleMesh | None = None,
        geometry_path: str | None = None,
        point_ids=None,
        points=None,
        normals=None,
        meta: dict | None = None,
    ):
        self.name = str(name)
        self.description = str(description)
        if mesh is not None and not isinstance(mesh, TriangleMesh):
            raise InputError(f"mesh must be a TriangleMesh; got {type(mesh).__name__}")
        self.mesh = mesh
        self.geometry_path = None if geometry_path is None else str(geometry_path)
        self.meta = check_json(dict(meta or {}), "meta")
        self.created_utc = now_utc()
        self.point_ids: list[str] = []
        self.points = np.zeros((0, 3))
        self.normals: np.ndarray | None = None
        self.placements: dict[str, Placement] = {}
        self._placement_seq: dict[str, int] = {}
        self._measurements: dict[tuple[str, str], Measurement] = {}  # unbound campaigns only
        self._axes: dict[bytes, tuple[int, np.ndarray]] = {}  # encoded axis -> (axis id, shared array)
        self._axis_by_id: dict[int, np.ndarray] = {}
        self._fusion: StoredFusion | None = None  # unbound campaigns only
        self._n_batches = 0
        self._point_index: dict[str, int] = {}
        self._conn: sqlite3.Connection | None = None
        self._path: Path | None = None
        self._readonly: str | None = None  # why this bound campaign may not write, or None
        self._data_version = None
        if point_ids is not None or points is not None:
            self.add_points(point_ids, points, normals)

    # ------------------------------------------------------------------ files
    @property
    def path(self) -> Path | None:
        """The file this campaign writes through to, or None."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether this bound campaign refuses writes (opened read-only, or the user may not write the file)."""
        return self._readonly is not None

    def identity(self) -> str:
        """The campaign as a scan list names it: its name and when it was created (UTC).

        Two campaigns of the same name differ by their creation time, so a list aimed in one is
        refused by ``sldv scan`` into the other.
        """
        return f"{self.name or '(unnamed)'} (created {self.created_utc})"

    @classmethod
    def create(cls, path, *, overwrite: bool = False, **fields) -> Campaign:
        """A new campaign file at ``path``, bound for appends (``fields`` as in the constructor)."""
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        if p.exists() and not overwrite:
            raise InputError(f"{p}: file exists; pass overwrite=True to replace it")
        cls(**fields).save(p)
        return cls.open(p)

    @classmethod
    def open(cls, path, *, readonly: bool = False) -> Campaign:
        """Bind to an existing campaign file, to append more (resume a scan) or, ``readonly``, to read it.

        Reads the metadata, points and placements and checks the references between
        rows; measurements are read when asked for. A file this user may not write
        opens read-only: writes then raise :class:`~sldv_core.exceptions.ReadOnlyCampaignError`
        (call :meth:`check_writable` to find out before measuring).

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign, newer- or version-1 file; the message says which.
        ReadOnlyCampaignError
            A crash left a journal that only a user who may write the file can roll back.
        """
        c = cls()
        c._attach(Path(path), readonly=readonly)
        return c

    def _attach(self, path: Path, *, readonly: bool) -> None:
        conn, version, writable = opening.open_checked(path, readonly=readonly)
        source = str(path)
        try:
            if version == 1:
                raise FileFormatError(
                    f"{source}: campaign file format version 1 can only be loaded; upgrade it to version "
                    f"{FORMAT_VERSION} with Campaign.load(path).save(path) to open it for appending or streaming"
                )
            # One read transaction: the head and the references are checked on the same snapshot, not
            # across a commit another process makes in between (a placement read as absent, then its rows).
            conn.execute("BEGIN")
            try:
                self._fill_head(conn, source)
                store.check_references(conn, source, self._point_index, self.placements)
                self._check_fusion(fstore.read_file_fusion(conn, source), source)
            finally:
                if conn.in_transaction:
                    conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise store.sqlite_error(source, exc) from None
        except BaseException:
            conn.close()
            raise
        self._conn, self._path = conn, Path(path)
        if not writable:
            self._readonly = (
                f"{source}: campaign opened read-only"
                if readonly
                else f"{source}: read-only: this user may not write the campaign file (or its folder)"
            )

    def _fill_head(self, conn, source: str) -> None:
        own = not conn.in_transaction  # opening holds one read transaction over this and its checks
        if own:
            conn.execute("BEGIN")  # one consistent snapshot of what opening reads
        try:
            self._data_version = conn.execute("PRAGMA data_version").fetchone()[0]
            raw = store.read_head(conn, source)
        finally:
            if own:
                conn.execute("COMMIT")
        try:
            m = raw["meta"]
            self.name, self.description = m.get("name", ""), m.get("description", "")
            self.meta, self.created_utc = m.get("meta", {}), m.get("created_utc", "")
            if m.get("chunk_lines", store.CHUNK_LINES) != store.CHUNK_LINES:
                raise FileFormatError(
                    f"{source}: campaign file stores {m['chunk_lines']} lines per chunk; this "
                    f"sldv reads {store.CHUNK_LINES}"
                )
            self._set_geometry(raw["geometry"])
            self._take_batches(raw["points"])
            self._take_placements(raw["placements"], source)
        except FileFormatError:
            raise
        except (InputError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"{source}: damaged campaign file: inconsistent contents ({exc})") from None

    def _set_geometry(self, geometry) -> None:
        if geometry is not None:
            gpath, verts, faces = geometry
            self.geometry_path = gpath
            self.mesh = None if verts is None else TriangleMesh(verts, faces)

    def _take_batches(self, batches) -> None:
        for batch, ids, xyz, normals in batches:
            self._add_points_memory([str(p) for p in ids], xyz, normals)
            self._n_batches = batch

    def _take_placements(self, rows, source: str) -> None:
        self.placements = {pid: Placement.from_doc(doc, source) for _, pid, doc in rows}
        self._placement_seq = {pid: seq for seq, pid, _ in rows}

    @classmethod
    def load(cls, path) -> Campaign:
        """Read a whole campaign file into memory (not bound: changes stay in memory until :meth:`save`).

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign or newer-version file, or rows whose
            references do not resolve; the message says which.
        """
        source = str(path)
        conn, version, _ = opening.open_checked(path, readonly=True)
        try:
            opening.integrity_check(conn, source)
            if version == 1:
                return cls._from_v1(store.read_v1_rows(conn, source), source)
            c = cls()
            c._fill_head(conn, source)
            store.check_references(conn, source, c._point_index, c.placements)
            for m in c._read_measurements(conn, source, "", ()):
                c._measurements[(m.placement_id, m.point_id)] = m
            c._fusion = fstore.read_file_fusion(conn, source, in_memory=True)
            c._check_fusion(c._fusion, source)
            return c
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None
        except FileFormatError:
            raise
        except (InputError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"{source}: damaged campaign file: inconsistent contents ({exc})") from None
        finally:
            conn.close()

    @classmethod
    def _from_v1(cls, raw: dict, source: str) -> Campaign:
        m = raw["meta"]
        c = cls(name=m.get("name", ""), description=m.get("description", ""), meta=m.get("meta", {}))
        c.created_utc = m.get("created_utc", "")
        c._set_geometry(raw["geometry"])
        for ids, xyz, normals in raw["points"]:
            c.add_points(ids, xyz, normals)
        c._take_placements(raw["placements"], source)
        c._axes = {blob: (axis_id, arr) for axis_id, (blob, arr) in raw["axes"].items()}
        by_id = {axis_id: arr for axis_id, (_, arr) in raw["axes"].items()}
        for seq, pid, ptid, value, axis_id, ref, doc in raw["measurements"]:
            if pid not in c.placements or ptid not in c._point_index:
                raise store.missing(
                    source,
                    f"a measurement refers to {'placement' if pid not in c.placements else 'measurement point'} "
                    f"{pid if pid not in c.placements else ptid!r}, which is not in the file",
                )
            inputs = doc.get("inputs")
            c._measurements[(pid, ptid)] = Measurement(
                placement_id=pid,
                point_id=ptid,
                value=value,
                frequency_hz=None if axis_id is None else by_id[axis_id],
                sample_rate_hz=doc.get("sample_rate_hz"),
                reference=ref,
                inputs=None if inputs is None else np.array(inputs, dtype=float),
                meta=doc.get("meta", {}),
                time_utc=doc.get("time_utc", ""),
            )
        return c

    def save(self, path) -> None:
        """Write the whole campaign to ``path`` atomically (a temporary file, then rename).

        A bound campaign is copied from its file (SQLite's backup); saving it onto
        its own file does nothing, since everything is already committed there.
        """
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        try:
            self._save(p)
        except (SLDVError, MemoryError):
            raise
        except (OSError, sqlite3.Error) as exc:
            raise CampaignWriteError(
                f"{p}: cannot write the campaign file ({getattr(exc, 'strerror', None) or exc})"
            ) from None

    def _save(self, p: Path) -> None:
        if self._path is not None:
            if p.exists() and p.resolve() == self._path.resolve():
                return
            store.copy_file(self._require_conn(), p)
            return

        def fill(conn):
            self._write_meta(conn)
            if self.mesh is not None or self.geometry_path is not None:
                store.put_geometry(
                    conn,
                    self.geometry_path,
                    None if self.mesh is None else self.mesh.vertices,
                    None if self.mesh is None else self.mesh.faces,
                )
            if self.point_ids:
                store.put_points(conn, 1, self.point_ids, self.points, self.normals)
            for seq, pl in enumerate(self.placements.values(), start=1):
                store.put_placement(conn, seq, pl.placement_id, pl.to_doc())
            bulk.put_memory_measurements(conn, self._measurements.values())
            if self._fusion is not None:
                fstore.put_memory_fusion(conn, self._fusion)

        store.write_new_file(p, fill)

    def _write_meta(self, conn) -> None:

        for key, value in (
            ("format", store.FORMAT_NAME),
            ("name", self.name),
            ("description", self.description),
            ("created_utc", self.created_utc),
            ("sldv_version", __version__),
            ("meta", self.meta),
        ):
            store.put_meta(conn, key, value)

    def close(self) -> None:
        """Release the file (nothing to flush: every change is already committed)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _require_conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise InputError(f"campaign {self._path} is closed; Campaign.open() it again")
        return self._conn

    @contextlib.contextmanager
    def _reading(self):
        """The connection to read from; a closed campaign reads through a short-lived read-only one."""
        source = str(self._path)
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

    def check_writable(self) -> None:
        """Raise :class:`~sldv_core.exceptions.ReadOnlyCampaignError` now if writes would fail.

        Call it before anything irreversible (``sldv scan`` does, before it moves the
        mirrors). It also takes and releases the write lock once, so a file locked by
        another writer for too long raises :class:`~sldv_core.exceptions.CampaignLockedError`.
        """
        if self._path is None:
            return
        conn = self._require_conn()
        if self._readonly is not None:
            raise ReadOnlyCampaignError(self._readonly)
        if not opening.may_write(self._path):
            raise ReadOnlyCampaignError(
                f"{self._path}: read-only: this user may not write the campaign file (or its folder)"
            )
        store.run_write(conn, str(self._path), lambda c: None)

    def _write(self, action):
        """Run ``action(conn)`` in one durable transaction, after catching up with other writers (bound only)."""
        if self._path is None:
            return None
        conn = self._require_conn()
        if self._readonly is not None:
            raise ReadOnlyCampaignError(self._readonly)

        def synced(c):
            self._sync(c)
            return action(c)

        return store.run_write(conn, str(self._path), synced)

    def _sync(self, conn) -> None:
        """Take in the points and placements that other connections committed since we last looked."""
        version = conn.execute("PRAGMA data_version").fetchone()[0]
        if version == self._data_version:
            return
        source = str(self._path)
        self._take_batches(store.read_point_batches(conn, source, after=self._n_batches))
        self._take_placements(store.read_placements(conn, source), source)
        self._data_version = version

    def refresh(self) -> None:
        """Catch up with points and placements that other processes added to the file (bound only)."""
        if self._path is not None:
            conn = self._require_conn()
            try:
                conn.execute("BEGIN")
                try:
                    self._sync(conn)
                finally:
                    conn.execute("COMMIT")
            except sqlite3.DatabaseError as exc:
                raise store.sqlite_error(str(self._path), exc) from None

    # ------------------------------------------------------------------ points and geometry
    def add_points(self, point_ids, points, normals=None) -> None:
        """Add measurement points: ids (str), coordinates (n, 3) mm, optional unit normals (n, 3)."""
        xyz = v.as_points(points, "points")
        ids = [
            str(p)
            for p in (
                point_ids if point_ids is not None else range(len(self.point_ids), len(self.point_ids) + len(xyz))
            )
        ]
        nrm = None if normals is None else v.as_points(normals, "normals")
        v.same_length(point_ids=np.empty(len(ids)), points=xyz, **({} if nrm is None else {"normals": nrm}))

        def check():
            seen: set = set()
            dup = sorted({p for p in ids if p in self._point_index or p in seen or seen.add(p)})
            if dup:
                raise InputError(f"point ids already used: {', '.join(dup[:5])}")
            if self.point_ids and (nrm is None) != (self.normals is None):
                raise InputError("give normals for all measurement points or for none")

        def action(conn):
            check()  # after catching up: ids another process added count too
            batch = conn.execute("SELECT COALESCE(MAX(batch), 0) + 1 FROM point_batches").fetchone()[0]
            store.put_points(conn, batch, ids, xyz, nrm)
            return batch

        if self._path is None:
            check()
            self._add_points_memory(ids, xyz, nrm)
        else:
            batch = self._write(action)
            self._add_points_memory(ids, xyz, nrm)
            self._n_batches = batch

    def _add_points_memory(self, ids, xyz, nrm) -> None:
        start = len(self._point_index)
        self._point_index.update(zip(ids, range(start, start + len(ids))))
        self.point_ids = self.point_ids + ids
        self.points = np.concatenate([self.points, xyz]) if len(self.points) else xyz
        if nrm is not None:
            self.normals = nrm if self.normals is None else np.concatenate([self.normals, nrm])

    # ------------------------------------------------------------------ placements
    def add_placement(
        self,
        scanner: Scanner,
        *,
        targets: TargetSet | None = None,
        pose=None,
        true_pose=None,
        placement_id: str | None = None,
        ldv_sign: int = 1,
        meta: dict | None = None,
    ) -> str:
        """Record a head placement; returns its id (``"P1"``, ``"P2"``... unless given).

        ``pose`` is a :class:`~sldv_core.pose.PoseResult` (its pose, covariance and
        diagnostics are kept) or a :class:`~sldv_core.pose.Pose`.
        """
        if not isinstance(scanner, Scanner):
            raise InputError(f"scanner must be a Scanner; got {type(scanner).__name__}")
        if ldv_sign not in (1, -1):
            raise InputError(f"ldv_sign must be +1 or -1; got {ldv_sign!r}")
        est, diag = split_pose(pose)
        if true_pose is not None and not isinstance(true_pose, Pose):
            raise InputError("true_pose must be a Pose")
        if targets is not None and not isinstance(targets, TargetSet):
            raise InputError("targets must be a TargetSet")
        meta = check_json(dict(meta or {}), "meta")

        def choose():
            # Chosen after catching up with the file, so two processes never pick the same id.
            pid = (
                v.check_id(placement_id)
                if placement_id is not None
                else next(
                    f"P{k}"
                    for k in range(len(self.placements) + 1, len(self.placements) + 2 + len(self.placements))
                    if f"P{k}" not in self.placements
                )
            )
            if pid in self.placements:
                raise InputError(f"placement id {pid!r} already exists")
            return pid, Placement(pid, scanner, targets, est, diag, true_pose, int(ldv_sign), meta)

        def action(conn):
            pid, pl = choose()
            seq = store.next_seq(conn, "placements")
            store.put_placement(conn, seq, pid, pl.to_doc())
            return pid, pl, seq

        if self._path is None:
            pid, pl = choose()
            seq = len(self.placements) + 1
        else:
            pid, pl, seq = self._write(action)
        self.placements[pid] = pl
        self._placement_seq[pid] = seq
        return pid

    def set_pose(self, placement_id: str, pose) -> None:
        """Replace a placement's estimated pose (a PoseResult or Pose), e.g. after re-registration."""
        pid = self._placement(placement_id).placement_id
        est, diag = split_pose(pose)

        def updated():
            p = self.placements[pid]
            return Placement(p.placement_id, p.scanner, p.targets, est, diag, p.true_pose, p.ldv_sign, p.meta)

        def action(conn):
            new = updated()
            store.put_placement(conn, self._placement_seq[pid], pid, new.to_doc(), replace=True)
            return new

        self.placements[pid] = updated() if self._path is None else self._write(action)

    def _placement(self, placement_id) -> Placement:
        pid = str(placement_id)
        if pid not in self.placements and self._conn is not None:
            self.refresh()  # another process may have added it
        if pid not in self.placements:
            known = ", ".join(self.placements) or "none"
            raise InputError(f"no placement {pid!r} in this campaign (placements: {known})")
        return self.placements[pid]

    def _check_point(self, point_id) -> str:
        pt = str(point_id)
        if pt not in self._point_index and self._conn is not None:
            self.refresh()
        if pt not in self._point_index:
            raise InputError(f"no measurement point {pt!r} in this campaign; add it with add_points() first")
        return pt

    def __repr__(self) -> str:
        where = f" file={str(self._path)!r}" if self._path else ""
        n = len(self._measurements) if self._path is None else self.n_measurements
        return (
            f"<Campaign {self.name!r}: {len(self.point_ids)} points, {len(self.placements)} placements, "
            f"{n} measurements{where}>"
        )
