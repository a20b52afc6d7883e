"""A measurement campaign: geometry, points, head placements and measurements, in one file.

:class:`Campaign` is the data model; its file is an SQLite database (format and
reasons in ``docs/campaign-format.md``). A campaign made with
:meth:`Campaign.create` or :meth:`Campaign.open` is *bound* to its file: every
change is written through in its own transaction before the call returns, so a
measurement that :meth:`Campaign.append_measurement` accepted survives a crash.
:meth:`Campaign.load` reads a file into an unbound campaign; :meth:`Campaign.save`
writes a whole campaign to a new file atomically (temporary file + rename).

Point ids and placement ids are strings (integers are converted with ``str``).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from . import _campaign_store as store
from . import _validation as v
from ._campaign_records import (Measurement, Placement, _json_ok, _make_measurement, _measurement_doc, _now,
                                _split_pose)
from .exceptions import DuplicateMeasurementError, FileFormatError, InputError
from .mesh import TriangleMesh
from .pose import Pose
from .scanner import Scanner
from .targets import TargetSet

__all__ = ["Campaign", "Placement", "Measurement", "FORMAT_VERSION"]

FORMAT_VERSION = store.FORMAT_VERSION


class Campaign:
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
        self.meta = _json_ok(dict(meta or {}), "meta")
        self.created_utc = _now()
        self.point_ids: list[str] = []
        self.points = np.zeros((0, 3))
        self.normals: np.ndarray | None = None
        self.placements: dict[str, Placement] = {}
        self._measurements: dict[tuple[str, str], Measurement] = {}
        self._seq: dict[tuple[str, str], int] = {}
        self._next_seq = 1
        self._axes: dict[bytes, tuple[int, np.ndarray]] = {}  # encoded axis -> (axis id, shared array)
        self._n_batches = 0
        self._point_index: dict[str, int] = {}
        self._conn: sqlite3.Connection | None = None
        self._path: Path | None = None
        if point_ids is not None or points is not None:
            self.add_points(point_ids, points, normals)

    # ------------------------------------------------------------------ files
    @property
    def path(self) -> Path | None:
        """The file this campaign writes through to, or None."""
        return self._path

    @classmethod
    def create(cls, path, *, overwrite: bool = False, **fields) -> "Campaign":
        """A new campaign file at ``path``, bound for appends (``fields`` as in the constructor)."""
        p = Path(path)
        if p.exists() and not overwrite:
            raise InputError(f"{p}: file exists; pass overwrite=True to replace it")
        c = cls(**fields)
        c.save(p)
        c._bind(p)
        return c

    @classmethod
    def open(cls, path) -> "Campaign":
        """Load an existing campaign file and bind to it, to append more (resume a scan)."""
        c = cls.load(path)
        c._bind(Path(path))
        return c

    @classmethod
    def load(cls, path) -> "Campaign":
        """Read a campaign file (not bound: changes stay in memory until :meth:`save`).

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign or newer-version file; the message says which.
        """
        raw = store.read_file(path)
        source = str(path)
        try:
            return cls._from_raw(raw, source)
        except FileFormatError:
            raise
        except (InputError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"{source}: damaged campaign file: inconsistent contents ({exc})") from None

    @classmethod
    def _from_raw(cls, raw: dict, source: str) -> "Campaign":
        m = raw["meta"]
        c = cls(name=m.get("name", ""), description=m.get("description", ""), meta=m.get("meta", {}))
        c.created_utc = m.get("created_utc", "")
        if raw["geometry"] is not None:
            gpath, verts, faces = raw["geometry"]
            c.geometry_path = gpath
            c.mesh = None if verts is None else TriangleMesh(verts, faces)
        for ids, xyz, normals in raw["points"]:
            c.add_points(ids, xyz, normals)
        for seq, pid, doc in raw["placements"]:
            c.placements[pid] = Placement.from_doc(doc, source)
        c._axes = {blob: (axis_id, arr) for axis_id, (blob, arr) in raw["axes"].items()}
        by_id = {axis_id: arr for axis_id, (_, arr) in raw["axes"].items()}
        for seq, pid, ptid, value, axis_id, ref, doc in raw["measurements"]:
            freq = None if axis_id is None else by_id[axis_id]
            inputs = doc.get("inputs")
            c._measurements[(pid, ptid)] = Measurement(
                placement_id=pid, point_id=ptid, value=value, frequency_hz=freq,
                sample_rate_hz=doc.get("sample_rate_hz"), reference=ref,
                inputs=None if inputs is None else np.array(inputs, dtype=float), meta=doc.get("meta", {}),
                time_utc=doc.get("time_utc", ""))
            c._seq[(pid, ptid)] = seq
            c._next_seq = max(c._next_seq, seq + 1)
        return c

    def save(self, path) -> None:
        """Write the whole campaign to ``path`` atomically (a temporary file, then rename)."""
        def fill(conn):
            self._write_meta(conn)
            if self.mesh is not None or self.geometry_path is not None:
                store.put_geometry(conn, self.geometry_path, None if self.mesh is None else self.mesh.vertices,
                                   None if self.mesh is None else self.mesh.faces)
            if self.point_ids:
                store.put_points(conn, 1, self.point_ids, self.points, self.normals)
            for seq, p in enumerate(self.placements.values(), start=1):
                store.put_placement(conn, seq, p.placement_id, p.to_doc())
            # Every measurement's frequency_hz is the shared array of its axis (see append_measurement).
            axis_of = {id(arr): axis_id for axis_id, arr in self._axes.values()}
            for blob, (axis_id, _) in self._axes.items():
                store.put_axis(conn, axis_id, blob)
            for key, m in self._measurements.items():
                axis_id = None if m.frequency_hz is None else axis_of[id(m.frequency_hz)]
                store.put_measurement(conn, self._seq[key], m.placement_id, m.point_id, m.value, axis_id,
                                      m.reference, _measurement_doc(m))

        store.write_new_file(Path(path), fill)

    def _write_meta(self, conn) -> None:
        from . import __version__

        for key, value in (("format", store.FORMAT_NAME), ("name", self.name), ("description", self.description),
                           ("created_utc", self.created_utc), ("sldv_version", __version__), ("meta", self.meta)):
            store.put_meta(conn, key, value)

    def _bind(self, path: Path) -> None:
        self._path = Path(path)
        self._conn = store.connect(self._path)
        # The in-memory point list is written as one batch by save(); later batches append.
        self._n_batches = self._conn.execute("SELECT COALESCE(MAX(batch), 0) FROM point_batches").fetchone()[0]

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

    def _write(self, action) -> None:
        """Run ``action(conn)`` in one durable transaction if bound."""
        if self._path is not None:
            if self._conn is None:
                raise InputError(f"campaign {self._path} is closed; Campaign.open() it again to append")
            with store.transaction(self._conn) as conn:
                action(conn)

    # ------------------------------------------------------------------ points and geometry
    def add_points(self, point_ids, points, normals=None) -> None:
        """Add measurement points: ids (str), coordinates (n, 3) mm, optional unit normals (n, 3)."""
        xyz = v.as_points(points, "points")
        ids = [str(p) for p in (point_ids if point_ids is not None else range(len(self.point_ids),
                                                                           len(self.point_ids) + len(xyz)))]
        nrm = None if normals is None else v.as_points(normals, "normals")
        v.same_length(point_ids=np.empty(len(ids)), points=xyz, **({} if nrm is None else {"normals": nrm}))
        dup = sorted({p for p in ids if p in self._point_index or ids.count(p) > 1})
        if dup:
            raise InputError(f"point ids already used: {', '.join(dup[:5])}")
        if self.point_ids and (nrm is None) != (self.normals is None):
            raise InputError("give normals for all measurement points or for none")
        self._write(lambda conn: store.put_points(conn, self._n_batches + 1, ids, xyz, nrm))
        self._n_batches += 1 if self._path is not None else 0
        for p in ids:
            self._point_index[p] = len(self._point_index)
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
        pid = f"P{len(self.placements) + 1}" if placement_id is None else str(placement_id)
        if pid in self.placements:
            raise InputError(f"placement id {pid!r} already exists")
        if ldv_sign not in (1, -1):
            raise InputError(f"ldv_sign must be +1 or -1; got {ldv_sign!r}")
        est, diag = _split_pose(pose)
        if true_pose is not None and not isinstance(true_pose, Pose):
            raise InputError("true_pose must be a Pose")
        if targets is not None and not isinstance(targets, TargetSet):
            raise InputError("targets must be a TargetSet")
        p = Placement(pid, scanner, targets, est, diag, true_pose, int(ldv_sign), _json_ok(dict(meta or {}), "meta"))
        seq = len(self.placements) + 1
        self._write(lambda conn: store.put_placement(conn, seq, pid, p.to_doc()))
        self.placements[pid] = p
        return pid

    def set_pose(self, placement_id: str, pose) -> None:
        """Replace a placement's estimated pose (a PoseResult or Pose), e.g. after re-registration."""
        p = self._placement(placement_id)
        est, diag = _split_pose(pose)
        new = Placement(p.placement_id, p.scanner, p.targets, est, diag, p.true_pose, p.ldv_sign, p.meta)
        seq = list(self.placements).index(p.placement_id) + 1
        self._write(lambda conn: store.put_placement(conn, seq, p.placement_id, new.to_doc(), replace=True))
        self.placements[p.placement_id] = new

    def _placement(self, placement_id) -> Placement:
        pid = str(placement_id)
        if pid not in self.placements:
            known = ", ".join(self.placements) or "none"
            raise InputError(f"no placement {pid!r} in this campaign (placements: {known})")
        return self.placements[pid]

    # ------------------------------------------------------------------ measurements
    def append_measurement(self, placement_id, point_id, value, *, frequency_hz=None, sample_rate_hz=None,
                           reference=None, inputs=None, meta: dict | None = None, replace: bool = False) -> None:
        """Store one measurement; durable (committed to the file) when this returns.

        Parameters
        ----------
        placement_id, point_id : str
        value : array_like
            Complex amplitudes per frequency line (mm/s; give ``frequency_hz``) or a
            real time series (mm/s; give ``sample_rate_hz``).
        frequency_hz : array_like, optional
            Frequency axis, same length as ``value``.
        sample_rate_hz : float, optional
        reference : array_like, optional
            Reference channel, same shape as ``value``.
        inputs : (float, float), optional
            Scanner inputs the beam was at (needed to fuse: they give the line of sight).
        meta : dict, optional
        replace : bool
            A second measurement of the same (placement, point) is an error
            unless ``replace=True``, which overwrites it.

        Raises
        ------
        InputError
            Unknown placement or point, duplicate, or malformed arrays.
        """
        pl = self._placement(placement_id)
        pt = str(point_id)
        if pt not in self._point_index:
            raise InputError(f"no measurement point {pt!r} in this campaign; add it with add_points() first")
        key = (pl.placement_id, pt)
        if key in self._measurements and not replace:
            raise DuplicateMeasurementError(f"placement {pl.placement_id!r} already has a measurement of point {pt!r}; "
                             "pass replace=True to overwrite it")
        m = _make_measurement(pl.placement_id, pt, value, frequency_hz, sample_rate_hz, reference, inputs, meta)
        seq = self._next_seq
        axis_id, new_axis = None, None
        if m.frequency_hz is not None:
            blob = store.encode_array(m.frequency_hz)
            if blob in self._axes:
                axis_id, m.frequency_hz = self._axes[blob]
            else:
                axis_id = max((a for a, _ in self._axes.values()), default=0) + 1
                m.frequency_hz.flags.writeable = False
                new_axis = (blob, axis_id, m.frequency_hz)

        def write(conn):
            if new_axis is not None:
                store.put_axis(conn, axis_id, new_axis[0])
            store.put_measurement(conn, seq, m.placement_id, m.point_id, m.value, axis_id, m.reference,
                                  _measurement_doc(m), replace=replace)

        self._write(write)
        if new_axis is not None:
            self._axes[new_axis[0]] = (axis_id, new_axis[2])
        self._measurements.pop(key, None)  # keep append order: a replaced one moves to the end
        self._measurements[key] = m
        self._seq[key] = seq
        self._next_seq += 1

    def measured_points(self, placement_id) -> set:
        """Ids of the points this placement has measured (for resuming a scan)."""
        pid = self._placement(placement_id).placement_id
        return {pt for (p, pt) in self._measurements if p == pid}

    def measurement(self, placement_id, point_id) -> Measurement:
        key = (str(placement_id), str(point_id))
        if key not in self._measurements:
            raise KeyError(f"no measurement of point {key[1]!r} from placement {key[0]!r}")
        return self._measurements[key]

    @property
    def measurements(self) -> list:
        """All measurements, in the order they were appended."""
        return list(self._measurements.values())

    def stack(self, *, placement_ids=None, point_ids=None):
        """Spectra arranged for fusion.

        Returns
        -------
        values : complex ndarray, shape (n_points, n_placements, n_lines)
            NaN where a placement did not measure a point.
        inputs : ndarray, shape (n_points, n_placements, 2)
            Scanner inputs of each measurement (NaN where missing or not recorded).
        frequency_hz : ndarray, shape (n_lines,)
        """
        pids = list(self.placements) if placement_ids is None else [self._placement(p).placement_id
                                                                    for p in placement_ids]
        pts = self.point_ids if point_ids is None else [str(p) for p in point_ids]
        ms = [m for m in self._measurements.values() if m.placement_id in pids]
        if not ms:
            raise InputError("no measurements to stack")
        if any(m.kind != "spectrum" for m in ms):
            raise InputError("stack() needs spectra (measurements with frequency_hz); found time series")
        freq = ms[0].frequency_hz
        for m in ms:
            if m.frequency_hz.shape != freq.shape or not np.array_equal(m.frequency_hz, freq):
                raise InputError(f"measurements have different frequency axes (point {m.point_id!r}, "
                                 f"placement {m.placement_id!r})")
        row = {p: i for i, p in enumerate(pts)}
        col = {p: j for j, p in enumerate(pids)}
        values = np.full((len(pts), len(pids), len(freq)), np.nan + 0j)
        inputs = np.full((len(pts), len(pids), 2), np.nan)
        for m in ms:
            if m.point_id in row:
                i, j = row[m.point_id], col[m.placement_id]
                values[i, j] = m.value
                if m.inputs is not None:
                    inputs[i, j] = m.inputs
        return values, inputs, np.array(freq, dtype=float)

    def __repr__(self) -> str:
        where = f" file={str(self._path)!r}" if self._path else ""
        return (f"<Campaign {self.name!r}: {len(self.point_ids)} points, {len(self.placements)} placements, "
                f"{len(self._measurements)} measurements{where}>")
