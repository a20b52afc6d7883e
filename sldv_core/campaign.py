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

from . import _campaign_bulk as bulk
from . import _campaign_fusion_store as fstore
from . import _campaign_store as store
from . import _validation as v
from ._campaign_fusion_store import FusionWriter, StoredFusion
from ._campaign_records import Measurement, Placement, check_json, now_utc, split_pose
from ._campaign_stack import StackBlock, iter_file_blocks, iter_memory_blocks
from .exceptions import DuplicateMeasurementError, FileFormatError, InputError, ReadOnlyCampaignError
from .mesh import TriangleMesh
from .pose import Pose
from .scanner import Scanner
from .targets import TargetSet

__all__ = ["Campaign", "Placement", "Measurement", "StackBlock", "StoredFusion", "FusionWriter", "FORMAT_VERSION"]

FORMAT_VERSION = store.FORMAT_VERSION


class Campaign(bulk.MeasurementAccess):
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
    >>> from sldv_core.scanner import Scanner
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

    def __init__(self, *, name: str = "", description: str = "", mesh: TriangleMesh | None = None,
                 geometry_path: str | None = None, point_ids=None, points=None, normals=None,
                 meta: dict | None = None):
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

    @classmethod
    def create(cls, path, *, overwrite: bool = False, **fields) -> "Campaign":
        """A new campaign file at ``path``, bound for appends (``fields`` as in the constructor)."""
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        if p.exists() and not overwrite:
            raise InputError(f"{p}: file exists; pass overwrite=True to replace it")
        cls(**fields).save(p)
        return cls.open(p)

    @classmethod
    def open(cls, path, *, readonly: bool = False) -> "Campaign":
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
        conn, version, writable = store.open_checked(path, readonly=readonly)
        source = str(path)
        try:
            if version == 1:
                raise FileFormatError(
                    f"{source}: campaign file format version 1 can only be loaded; upgrade it to version "
                    f"{FORMAT_VERSION} with Campaign.load(path).save(path) to open it for appending or streaming")
            self._fill_head(conn, source)
            store.check_references(conn, source, self._point_index, self.placements)
            self._check_fusion(fstore.read_file_fusion(conn, source), source)
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise store.sqlite_error(source, exc) from None
        except BaseException:
            conn.close()
            raise
        self._conn, self._path = conn, Path(path)
        if not writable:
            self._readonly = (f"{source}: campaign opened read-only" if readonly else
                              f"{source}: read-only: this user may not write the campaign file (or its folder)")

    def _fill_head(self, conn, source: str) -> None:
        conn.execute("BEGIN")  # one consistent snapshot of what opening reads
        try:
            self._data_version = conn.execute("PRAGMA data_version").fetchone()[0]
            raw = store.read_head(conn, source)
        finally:
            conn.execute("COMMIT")
        try:
            m = raw["meta"]
            self.name, self.description = m.get("name", ""), m.get("description", "")
            self.meta, self.created_utc = m.get("meta", {}), m.get("created_utc", "")
            if m.get("chunk_lines", store.CHUNK_LINES) != store.CHUNK_LINES:
                raise FileFormatError(f"{source}: campaign file stores {m['chunk_lines']} lines per chunk; this "
                                      f"sldv reads {store.CHUNK_LINES}")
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
    def load(cls, path) -> "Campaign":
        """Read a whole campaign file into memory (not bound: changes stay in memory until :meth:`save`).

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign or newer-version file, or rows whose
            references do not resolve; the message says which.
        """
        source = str(path)
        conn, version, _ = store.open_checked(path, readonly=True)
        try:
            store.integrity_check(conn, source)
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
    def _from_v1(cls, raw: dict, source: str) -> "Campaign":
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
                raise store.missing(source, f"a measurement refers to {'placement' if pid not in c.placements else 'measurement point'} "
                                            f"{pid if pid not in c.placements else ptid!r}, which is not in the file")
            inputs = doc.get("inputs")
            c._measurements[(pid, ptid)] = Measurement(
                placement_id=pid, point_id=ptid, value=value, frequency_hz=None if axis_id is None else by_id[axis_id],
                sample_rate_hz=doc.get("sample_rate_hz"), reference=ref,
                inputs=None if inputs is None else np.array(inputs, dtype=float), meta=doc.get("meta", {}),
                time_utc=doc.get("time_utc", ""))
        return c

    def save(self, path) -> None:
        """Write the whole campaign to ``path`` atomically (a temporary file, then rename).

        A bound campaign is copied from its file (SQLite's backup); saving it onto
        its own file does nothing, since everything is already committed there.
        """
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        if self._path is not None:
            if p.exists() and p.resolve() == self._path.resolve():
                return
            store.copy_file(self._require_conn(), p)
            return

        def fill(conn):
            self._write_meta(conn)
            if self.mesh is not None or self.geometry_path is not None:
                store.put_geometry(conn, self.geometry_path, None if self.mesh is None else self.mesh.vertices,
                                   None if self.mesh is None else self.mesh.faces)
            if self.point_ids:
                store.put_points(conn, 1, self.point_ids, self.points, self.normals)
            for seq, pl in enumerate(self.placements.values(), start=1):
                store.put_placement(conn, seq, pl.placement_id, pl.to_doc())
            bulk.put_memory_measurements(conn, self._measurements.values())
            if self._fusion is not None:
                fstore.put_memory_fusion(conn, self._fusion)

        store.write_new_file(p, fill)

    def _write_meta(self, conn) -> None:
        from . import __version__

        for key, value in (("format", store.FORMAT_NAME), ("name", self.name), ("description", self.description),
                           ("created_utc", self.created_utc), ("sldv_version", __version__), ("meta", self.meta)):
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
        if self._conn is not None:
            yield self._conn
            return
        try:
            conn = sqlite3.connect(f"file:{self._path.resolve().as_posix()}?mode=ro", uri=True,
                                   isolation_level=None, timeout=store.BUSY_TIMEOUT_S)
        except sqlite3.Error as exc:
            raise FileFormatError(f"{self._path}: cannot open campaign file ({exc})") from None
        try:
            yield conn
        finally:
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
        if not store.may_write(self._path):
            raise ReadOnlyCampaignError(f"{self._path}: read-only: this user may not write the campaign file "
                                        "(or its folder)")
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
        ids = [str(p) for p in (point_ids if point_ids is not None else range(len(self.point_ids),
                                                                           len(self.point_ids) + len(xyz)))]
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
    def add_placement(self, scanner: Scanner, *, targets: TargetSet | None = None, pose=None, true_pose=None,
                      placement_id: str | None = None, ldv_sign: int = 1, meta: dict | None = None) -> str:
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
            pid = str(placement_id) if placement_id is not None else next(
                f"P{k}" for k in range(len(self.placements) + 1, len(self.placements) + 2 + len(self.placements))
                if f"P{k}" not in self.placements)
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

    # ------------------------------------------------------------------ stacks and the stored fusion
    def iter_stack(self, *, placement_ids=None, point_ids=None, lines_per_block: int = 256):
        """Spectra arranged for fusion, one :class:`StackBlock` of frequency lines at a time.

        A bound campaign streams from its file: peak memory is about one block
        (``n_points * n_placements * lines_per_block`` complex values), whatever the
        campaign's size.

        Parameters
        ----------
        placement_ids : list of str, optional
            Columns of the stack (default: every placement, in order).
        point_ids : list of str, optional
            Rows (default: every point, in order).
        lines_per_block : int

        Yields
        ------
        StackBlock
            ``values`` (n_points, n_placements, b) complex, NaN where missing;
            ``inputs`` (n_points, n_placements, 2); ``frequency_hz`` (b,); ``lines``.

        Raises
        ------
        InputError
            No measurements, time series, or measurements on different frequency axes.

        Examples
        --------
        >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [1, 0, 0]])
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurement(pid, "a", [1j, 2j, 3j], frequency_hz=[10.0, 20.0, 30.0])
        >>> [(b.lines, b.values.shape) for b in c.iter_stack(lines_per_block=2)]
        [(slice(0, 2, None), (2, 1, 2)), (slice(2, 3, None), (2, 1, 1))]
        """
        pids = list(self.placements) if placement_ids is None else [self._placement(p).placement_id
                                                                    for p in placement_ids]
        pts = self.point_ids if point_ids is None else [self._check_point(p) for p in point_ids]
        if self._path is None:
            yield from iter_memory_blocks(self._measurements.values(), pids, pts, lines_per_block)
            return
        conn, source = self._require_conn(), str(self._path)
        try:
            yield from iter_file_blocks(conn, source, pids, pts, lines_per_block, lambda a: self._axis(conn, a),
                                        self._point_index)
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None

    def stack(self, *, placement_ids=None, point_ids=None):
        """All spectra arranged for fusion at once (see :meth:`iter_stack` to stream them).

        Returns
        -------
        values : complex ndarray, shape (n_points, n_placements, n_lines)
            NaN where a placement did not measure a point.
        inputs : ndarray, shape (n_points, n_placements, 2)
            Scanner inputs of each measurement (NaN where missing or not recorded).
        frequency_hz : ndarray, shape (n_lines,)
        """
        blocks = list(self.iter_stack(placement_ids=placement_ids, point_ids=point_ids, lines_per_block=None))
        b = blocks[0]
        return b.values, np.array(b.inputs), b.frequency_hz

    def fusion_writer(self, *, placement_ids, point_ids, frequency_hz, point_arrays: dict,
                      info: dict) -> FusionWriter:
        """Start storing a fused result block by block (see :class:`FusionWriter`).

        Parameters
        ----------
        placement_ids, point_ids : list of str
            What was fused (each must be in the campaign).
        frequency_hz : array_like, shape (n_lines,)
        point_arrays : dict of str to ndarray
            Arrays stored once (e.g. per point).
        info : dict
            JSON-serialisable description of the fusion.

        Nothing is visible until :meth:`FusionWriter.commit`, which replaces any
        earlier result atomically; a crash before it leaves the earlier one.
        """
        pids = [self._placement(p).placement_id for p in placement_ids]
        pts = [self._check_point(p) for p in point_ids]
        if self._path is None:
            backend = fstore.MemoryFusionBackend(lambda f: setattr(self, "_fusion", f))
        else:
            if self._readonly is not None:
                raise ReadOnlyCampaignError(self._readonly)
            backend = fstore.FileFusionBackend(self._write)
        return FusionWriter(backend, placement_ids=pids, point_ids=pts, frequency_hz=frequency_hz,
                            point_arrays=point_arrays, info=info)

    def fusion(self) -> StoredFusion | None:
        """The stored fused result (read lazily from a bound campaign's file), or None."""
        if self._path is None:
            return self._fusion
        conn, source = self._require_conn(), str(self._path)
        self.refresh()
        try:
            f = fstore.read_file_fusion(conn, source)
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None
        self._check_fusion(f, source)
        return f

    def _check_fusion(self, f, source: str) -> None:
        if f is None:
            return
        for pid in f.placement_ids:
            if pid not in self.placements:
                raise store.missing(source, f"the stored fusion refers to placement {pid!r}, which is not in the file")
        for pt in f.point_ids:
            if pt not in self._point_index:
                raise store.missing(source, f"the stored fusion refers to measurement point {pt!r}, which is not "
                                            "in the file")

    def __repr__(self) -> str:
        where = f" file={str(self._path)!r}" if self._path else ""
        n = len(self._measurements) if self._path is None else self.n_measurements
        return (f"<Campaign {self.name!r}: {len(self.point_ids)} points, {len(self.placements)} placements, "
                f"{n} measurements{where}>")
