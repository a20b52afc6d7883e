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

A campaign is composed of parts, each given what it works on: its file is a
:class:`~sldv_core.campaign._filestore.CampaignStore` (the one owner of the
connection, its lock and its transactions), its points and placements a
:class:`~sldv_core.campaign._head.Head` (kept in step with other writers by the
store), its measurements a :class:`~sldv_core.campaign._bulk.Measurements` given
the store, and a stored fusion is written by a :class:`~sldv_core.campaign.FusionWriter`
through it. The campaign checks ids before it hands anything on, and is the
public face of them all; no part reads another's private attributes.

Point ids and placement ids are strings (integers are converted with ``str``).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import CampaignWriteError, InputError, SLDVError
from ..fusion import FusionResult
from ..geometry import Geometry, TriangleMesh
from ..pose import Pose, PoseResult, Scanner, TargetSet
from . import _bulk as bulk
from . import _fusion_store as fstore
from . import _persist as persist
from . import _scan_status as scan_status
from . import _store as store
from ._filestore import CampaignStore
from ._fusion import FusionBlocks, write_fusion
from ._fusion_store import FusionWriter, StoredFusion
from ._head import Head
from ._importing import ImportSummary, import_readings
from ._readings_csv import ImportedReadings
from ._records import Measurement, Placement, check_json, now_utc, split_pose
from ._results import result_from_stored
from ._stack import StackBlock, iter_file_blocks, iter_memory_blocks

__all__ = ["Campaign", "Placement", "Measurement", "StackBlock", "StoredFusion", "FusionWriter", "FORMAT_VERSION"]

FORMAT_VERSION = store.FORMAT_VERSION


class Campaign:
    """Everything about one test: geometry, measurement points, placements, measurements.

    Parameters
    ----------
    name : str
        A name for the test.
    description : str
        Free text.
    mesh : TriangleMesh, optional
        Embedded structure geometry (mm).
    geometry_path : str, optional
        Or a path to the geometry file, kept as given.
    geometry : Geometry, optional
        The structure as read (:func:`~sldv_core.read_geometry`): its node ids, nodes (mm), surface
        mesh and line segments (trace lines, rods, beams), kept in the file so that an export
        (:func:`~sldv_core.geometry.export_uff`) writes them. Its mesh is the campaign's ``mesh``
        when that is not given.
    point_ids : sequence of str, optional
        Ids of the measurement points; see :meth:`add_points`.
    points : array_like, shape (n, 3), optional
        Their coordinates (mm).
    normals : array_like, shape (n, 3), optional
        Their unit surface normals.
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
        geometry: Geometry | None = None,
        point_ids: list | None = None,
        points: np.ndarray | None = None,
        normals: np.ndarray | None = None,
        meta: dict | None = None,
    ):
        self.name = str(name)
        self.description = str(description)
        if mesh is not None and not isinstance(mesh, TriangleMesh):
            raise InputError(f"mesh must be a TriangleMesh; got {type(mesh).__name__}")
        if geometry is not None:
            if not isinstance(geometry, Geometry):
                raise InputError(f"geometry must be a Geometry (read_geometry); got {type(geometry).__name__}")
            if mesh is None:
                mesh = geometry.mesh
            elif geometry.mesh is not mesh:
                raise InputError("give the mesh or a geometry with its mesh, not both")
        self.mesh = mesh
        self.geometry = geometry
        self.geometry_path = None if geometry_path is None else str(geometry_path)
        self.meta = check_json(dict(meta or {}), "meta")
        self.created_utc = now_utc()
        self._head = Head()  # points and placements
        self._store: CampaignStore | None = None  # the file of a bound campaign
        self._measurements = bulk.Measurements()  # in memory until bound
        self._fusion: StoredFusion | None = None  # unbound campaigns only
        self._scan_status: dict = {}  # unbound campaigns only: (placement, point) -> (status, reason)
        if point_ids is not None or points is not None:
            self.add_points(point_ids, points, normals)

    def _take(self, fields: dict, head: Head) -> None:
        for key in ("name", "description", "meta", "created_utc", "geometry_path", "mesh", "geometry"):
            setattr(self, key, fields[key])
        self._head = head

    # ------------------------------------------------------------------ what opening reads
    @property
    def point_ids(self) -> list:
        """The measurement points' ids, in order (list of str)."""
        return self._head.point_ids

    @property
    def points(self) -> np.ndarray:
        """The measurement points' coordinates, (n, 3) mm."""
        return self._head.points

    @property
    def normals(self) -> np.ndarray | None:
        """The measurement points' unit normals, (n, 3), or None."""
        return self._head.normals

    @property
    def placements(self) -> dict:
        """The head placements by id, in the order they were added (dict of str to Placement)."""
        return self._head.placements

    # ------------------------------------------------------------------ files
    @property
    def path(self) -> Path | None:
        """The file this campaign writes through to, or None."""
        return None if self._store is None else self._store.path

    @property
    def readonly(self) -> bool:
        """Whether this bound campaign refuses writes (opened read-only, or the user may not write the file)."""
        return self._store is not None and self._store.readonly

    def identity(self) -> str:
        """Name the campaign as a scan list names it: its name and when it was created (UTC).

        Two campaigns of the same name differ by their creation time, so a list aimed in one is
        refused by ``sldv scan`` into the other.

        Returns
        -------
        str
            For example ``"demo (created 2026-01-01T00:00:00.000000+00:00)"``.
        """
        return f"{self.name or '(unnamed)'} (created {self.created_utc})"

    @classmethod
    def create(cls, path: str | Path, *, overwrite: bool = False, **fields: Any) -> Campaign:
        """Create a new campaign file at ``path``, bound for appends.

        Parameters
        ----------
        path : str or pathlib.Path
            The new file.
        overwrite : bool
            Replace an existing file (else InputError).
        **fields
            As in the constructor.

        Returns
        -------
        Campaign
            Bound to the new file.
        """
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        if p.exists() and not overwrite:
            raise InputError(f"{p}: file exists; pass overwrite=True to replace it")
        cls(**fields).save(p)
        return cls.open(p)

    @classmethod
    def open(cls, path: str | Path, *, readonly: bool = False) -> Campaign:
        """Bind to an existing campaign file, to append more (resume a scan) or, ``readonly``, to read it.

        Reads the metadata, points and placements and checks the references between
        rows; measurements are read when asked for. A file this user may not write
        opens read-only: writes then raise :class:`~sldv_core.exceptions.ReadOnlyCampaignError`
        (call :meth:`check_writable` to find out before measuring).

        Parameters
        ----------
        path : str or pathlib.Path
            The campaign file.
        readonly : bool
            Open without write access.

        Returns
        -------
        Campaign
            Bound to the file.

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign, newer- or version-1 file; the message says which.
        ReadOnlyCampaignError
            A crash left a journal that only a user who may write the file can roll back.
        """
        st, fields, head = persist.open_bound(Path(path), readonly=readonly)
        c = cls()
        c._take(fields, head)
        c._store = st
        c._measurements = bulk.Measurements(st)
        return c

    @classmethod
    def load(cls, path: str | Path) -> Campaign:
        """Read a whole campaign file into memory (not bound: changes stay in memory until :meth:`save`).

        Parameters
        ----------
        path : str or pathlib.Path
            The campaign file (any format version).

        Returns
        -------
        Campaign
            Unbound, with every measurement and the stored fusion in memory.

        Raises
        ------
        FileFormatError
            Missing, damaged, truncated, foreign or newer-version file, or rows whose
            references do not resolve; the message says which.
        """
        fields, head, measurements, fusion = persist.load_whole(path)
        c = cls()
        c._take(fields, head)
        c._measurements, c._fusion = measurements, fusion
        return c

    def save(self, path: str | Path) -> None:
        """Write the whole campaign to ``path`` atomically (a temporary file, then rename).

        A bound campaign is copied from its file (SQLite's backup); saving it onto
        its own file does nothing, since everything is already committed there.

        Parameters
        ----------
        path : str or pathlib.Path
            The file to write (replaced if it exists).

        Raises
        ------
        CampaignWriteError
            The file cannot be written; nothing was replaced.
        """
        p = Path(path)
        if p.is_dir():
            raise InputError(f"{p}: is a directory, not a campaign file")
        try:
            if self._store is None:
                fields = {k: getattr(self, k) for k in ("name", "description", "meta", "created_utc")}
                fields.update(geometry_path=self.geometry_path, mesh=self.mesh, geometry=self.geometry)
                persist.save_new(p, fields, self._head, self._measurements.memory.values(), self._fusion)
            elif not (p.exists() and p.resolve() == self._store.path.resolve()):
                self._store.copy_to(p)
        except (SLDVError, MemoryError):
            raise
        except (OSError, sqlite3.Error) as exc:
            raise CampaignWriteError(
                f"{p}: cannot write the campaign file ({getattr(exc, 'strerror', None) or exc})"
            ) from None

    def close(self) -> None:
        """Release the file (nothing to flush: every change is already committed)."""
        if self._store is not None:
            self._store.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def check_writable(self) -> None:
        """Raise :class:`~sldv_core.exceptions.ReadOnlyCampaignError` now if writes would fail.

        Call it before anything irreversible (``sldv scan`` does, before it moves the
        mirrors). It also takes and releases the write lock once, so a file locked by
        another writer for too long raises :class:`~sldv_core.exceptions.CampaignLockedError`.

        Raises
        ------
        ReadOnlyCampaignError
            Opened read-only, or this user may not write the file (or its folder).
        CampaignLockedError
            Another writer holds the lock for too long.
        """
        if self._store is not None:
            self._store.check_writable()

    def refresh(self) -> None:
        """Catch up with points and placements that other processes added to the file (bound only)."""
        if self._store is not None:
            self._store.refresh()

    def _live(self) -> bool:
        """Bound to a file that is open (so another process may have added to it)."""
        return self._store is not None and not self._store.closed

    # ------------------------------------------------------------------ points and placements
    def add_points(self, point_ids: list | None, points: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Add measurement points.

        Parameters
        ----------
        point_ids : sequence of str or None
            Their ids (None: numbered on from the points there are).
        points : array_like, shape (n, 3)
            Coordinates (mm).
        normals : array_like, shape (n, 3), optional
            Unit surface normals (for all points of the campaign or for none).
        """
        head = self._head
        ids, xyz, nrm = head.new_points(point_ids, points, normals)
        if self._store is None:
            head.check_new_points(ids, nrm)
            head.add_points(ids, xyz, nrm)
            return

        def action(conn):
            head.check_new_points(ids, nrm)  # after catching up: ids another process added count too
            batch = conn.execute("SELECT COALESCE(MAX(batch), 0) + 1 FROM point_batches").fetchone()[0]
            store.put_points(conn, batch, ids, xyz, nrm)
            return batch

        batch = self._store.write(action)
        head.add_points(ids, xyz, nrm)
        head.n_batches = batch

    def add_placement(
        self,
        scanner: Scanner,
        *,
        targets: TargetSet | None = None,
        pose: PoseResult | Pose | None = None,
        true_pose: Pose | None = None,
        placement_id: str | None = None,
        ldv_sign: int = 1,
        meta: dict | None = None,
    ) -> str:
        """Record a head placement.

        Parameters
        ----------
        scanner : Scanner
            The instrument.
        targets : TargetSet, optional
            The registration targets.
        pose : PoseResult or Pose, optional
            The estimated pose (a PoseResult keeps its covariance and diagnostics).
        true_pose : Pose, optional
            The known true pose (simulations).
        placement_id : str, optional
            Its id (default ``"P1"``, ``"P2"``...: the first free one).
        ldv_sign : {1, -1}
            The LDV's sign convention (see :data:`~sldv_core.fusion.SIGN_CONVENTION`).
        meta : dict, optional
            Free JSON-serialisable data.

        Returns
        -------
        str
            The placement's id.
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
        head = self._head

        def choose():
            # Chosen after catching up with the file, so two processes never pick the same id.
            pid = head.choose_placement_id(placement_id)
            return pid, Placement(pid, scanner, targets, est, diag, true_pose, int(ldv_sign), meta)

        def action(conn):
            pid, pl = choose()
            seq = store.next_seq(conn, "placements")
            store.put_placement(conn, seq, pid, pl.to_doc())
            return pid, pl, seq

        if self._store is None:
            pid, pl = choose()
            seq = len(head.placements) + 1
        else:
            pid, pl, seq = self._store.write(action)
        head.placements[pid] = pl
        head.placement_seq[pid] = seq
        return pid

    def set_pose(self, placement_id: str, pose: PoseResult | Pose) -> None:
        """Replace a placement's estimated pose, e.g. after re-registration.

        Parameters
        ----------
        placement_id : str
            The placement.
        pose : PoseResult or Pose
            Its new pose.
        """
        pid = self._placement(placement_id).placement_id
        est, diag = split_pose(pose)
        head = self._head

        def updated():
            p = head.placements[pid]
            return Placement(p.placement_id, p.scanner, p.targets, est, diag, p.true_pose, p.ldv_sign, p.meta)

        def action(conn):
            new = updated()
            store.put_placement(conn, head.placement_seq[pid], pid, new.to_doc(), replace=True)
            return new

        head.placements[pid] = updated() if self._store is None else self._store.write(action)

    def remove_placement(self, placement_id: str) -> dict:
        """Remove a head placement: its pose, its targets and all its measurements.

        One durable transaction on a bound campaign: after it the file holds none of them, or
        (after an error) all of them. A stored fusion that used the placement is removed in the
        same transaction (it would refer to a placement the file no longer has); fuse again.

        Parameters
        ----------
        placement_id : str
            The placement to remove.

        Returns
        -------
        dict
            ``measurements``: how many were removed; ``fusion_removed``: whether the stored fusion was.

        Raises
        ------
        InputError
            No such placement (the message names the ones there are).
        ReadOnlyCampaignError, CampaignLockedError, CampaignWriteError
            The file cannot be written; nothing was removed.

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [1, 0, 0]])
        >>> p1 = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> p2 = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurements(p1, ["a", "b"], [[1j], [2j]], frequency_hz=[10.0])
        >>> c.remove_placement(p1)
        {'measurements': 2, 'fusion_removed': False}
        >>> list(c.placements), c.n_measurements
        (['P2'], 0)
        """
        pid = self._placement(placement_id).placement_id
        head, measurements = self._head, self._measurements
        if self._store is None:
            n = measurements.drop_placement(None, pid)
            fused = self._fusion is not None and pid in self._fusion.placement_ids
            if fused:
                self._fusion = None
        else:
            source = self._store.source

            def action(conn):
                if pid not in head.placements:  # another process removed it since it was looked up
                    known = ", ".join(head.placements) or "none"
                    raise InputError(f"no placement {pid!r} in this campaign (placements: {known})")
                store.delete_placement(conn, pid)
                return measurements.drop_placement(conn, pid), fstore.drop_fusions_using(conn, source, pid)

            n, fused = self._store.write(action)
        head.placements.pop(pid, None)
        head.placement_seq.pop(pid, None)
        return {"measurements": n, "fusion_removed": bool(fused)}

    def _placement(self, placement_id) -> Placement:
        pid = str(placement_id)
        if pid not in self.placements and self._live():
            self.refresh()  # another process may have added it
        if pid not in self.placements:
            known = ", ".join(self.placements) or "none"
            raise InputError(f"no placement {pid!r} in this campaign (placements: {known})")
        return self.placements[pid]

    def _check_point(self, point_id) -> str:
        pt = str(point_id)
        if pt not in self._head.point_index and self._live():
            self.refresh()
        if pt not in self._head.point_index:
            raise InputError(f"no measurement point {pt!r} in this campaign; add it with add_points() first")
        return pt

    # ------------------------------------------------------------------ measurements
    def append_measurement(
        self,
        placement_id: str,
        point_id: str,
        value: np.ndarray,
        *,
        frequency_hz: np.ndarray | None = None,
        sample_rate_hz: float | None = None,
        reference: np.ndarray | None = None,
        inputs: np.ndarray | None = None,
        meta: dict | None = None,
        replace: bool = False,
    ) -> None:
        """Store one measurement; durable (committed to the file) when this returns.

        Parameters
        ----------
        placement_id : str
            The placement that measured.
        point_id : str
            The point it measured.
        value : array_like
            Complex amplitudes per frequency line (mm/s; give ``frequency_hz``) or a
            real time series (mm/s; give ``sample_rate_hz``).
        frequency_hz : array_like, optional
            Frequency axis, same length as ``value``.
        sample_rate_hz : float, optional
            Sample rate of a time series.
        reference : array_like, optional
            Reference channel, same shape as ``value``.
        inputs : (float, float), optional
            Scanner inputs the beam was at (needed to fuse: they give the line of sight).
        meta : dict, optional
            Free JSON-serialisable data.
        replace : bool
            A second measurement of the same (placement, point) is an error
            unless ``replace=True``, which overwrites it.

        Raises
        ------
        InputError
            Unknown placement or point, duplicate, or malformed arrays.
        ReadOnlyCampaignError, CampaignLockedError, CampaignWriteError
            The file cannot be written; nothing was stored and the campaign stays usable.
        """
        pid = self._placement(placement_id).placement_id
        pt = self._check_point(point_id)
        if self._store is None and (pid, pt) in self._measurements.memory and not replace:
            raise bulk.duplicate(pid, [pt])  # before the arrays are checked, as a file's campaign does
        m = Measurement.build(pid, pt, value, frequency_hz, sample_rate_hz, reference, inputs, meta)
        self._measurements.append(pid, pt, m, replace=replace)

    def append_measurements(
        self,
        placement_id: str,
        point_ids: list,
        values: np.ndarray,
        *,
        frequency_hz: np.ndarray | None = None,
        sample_rate_hz: float | None = None,
        inputs: np.ndarray | None = None,
        reference: np.ndarray | None = None,
        meta: dict | None = None,
        replace: bool = False,
        row_meta: list | None = None,
    ) -> None:
        """Store many measurements of one placement in ONE transaction (imports, tests, simulations).

        Parameters
        ----------
        placement_id : str
            The placement that measured.
        point_ids : sequence of str, length n
            The points it measured.
        values : array_like, shape (n, n_lines)
            Complex spectra (give ``frequency_hz``, shape (n_lines,), shared by all) or
            real time series (give ``sample_rate_hz``).
        frequency_hz : array_like, shape (n_lines,), optional
            Frequency axis of the spectra.
        sample_rate_hz : float, optional
            Sample rate of the time series.
        inputs : array_like, shape (n, 2), optional
            Scanner inputs of each.
        reference : array_like, shape (n, n_lines), optional
            Reference channel of each.
        meta : dict, optional
            Stored with every one of them.
        replace : bool
            Overwrite measurements these points already have (else DuplicateMeasurementError, nothing stored).
        row_meta : sequence of dict, length n, optional
            Per point, JSON-serialisable entries added to ``meta`` for that point alone (the
            coherence of each imported reading, for example).

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b", "c"], points=np.zeros((3, 3)))
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurements(pid, ["a", "c"], [[1j], [2j]], frequency_hz=[45.0], inputs=[[0, 0], [1, 1]])
        >>> sorted(c.measured_points(pid)), c.measurement(pid, "c").value.tolist()
        (['a', 'c'], [2j])
        """
        pid = self._placement(placement_id).placement_id
        pts = [str(p) for p in point_ids]
        if any(p not in self._head.point_index for p in pts) and self._live():
            self.refresh()
        unknown = [p for p in pts if p not in self._head.point_index]
        if unknown:
            raise InputError(
                f"no measurement point {unknown[0]!r} in this campaign ({len(unknown)} unknown); "
                "add them with add_points() first"
            )
        if len(set(pts)) != len(pts):
            seen: set = set()
            rep = next(p for p in pts if p in seen or seen.add(p))
            raise InputError(f"point {rep!r} is given twice in one bulk append")
        checked = bulk.check_bulk(pts, values, frequency_hz, sample_rate_hz, inputs, reference)
        meta = check_json(dict(meta or {}), "meta")
        if row_meta is not None:
            if len(row_meta) != len(pts):
                raise InputError(f"row_meta has {len(row_meta)} entries for {len(pts)} points")
            row_meta = [check_json(dict(m), f"row_meta of point {p!r}") for m, p in zip(row_meta, pts)]
        self._measurements.append_many(pid, pts, checked, meta, replace=replace, row_meta=row_meta)

    def import_measurements(
        self,
        placement_id: str,
        readings: ImportedReadings,
        *,
        scanner: Scanner | None = None,
        resample: bool = False,
        max_miss_mm: float | None = 5.0,
        replace: bool = False,
    ) -> ImportSummary:
        """Append another instrument's readings of one placement, creating the placement if needed.

        Readings with beam directions need no scanner model: the placement's position is
        where the beams meet (see :func:`~sldv_core.pose.meet_beams`). The rules, and how
        such a placement is stored, are in ``sldv_core/campaign/_importing.py`` and
        ``docs/campaign-workflow.md``.

        Parameters
        ----------
        placement_id : str
            The placement that measured.
        readings : ImportedReadings
            From :func:`~sldv_core.campaign.read_readings_csv` or
            :meth:`ImportedReadings.from_arrays <sldv_core.campaign.ImportedReadings.from_arrays>`.
        scanner : Scanner, optional
            The scanner model, to create a placement from readings with scanner inputs.
        resample : bool, default False
            Interpolate onto the other placements' frequency axis instead of refusing another axis.
        max_miss_mm : float or None, default 5.0
            Beam directions that miss the head by more than this refuse the import (None: any miss).
        replace : bool, default False
            Overwrite readings this placement already has for these points.

        Returns
        -------
        ImportSummary
            What was stored, where the beams met, and the notes to show with it.

        Examples
        --------
        >>> import numpy as np
        >>> from sldv_core.campaign import ImportedReadings
        >>> pts = np.array([[0.0, 0, 0], [300, 0, 0], [0, 300, 0], [300, 300, 0]])
        >>> c = Campaign(point_ids=["a", "b", "c", "d"], points=pts)
        >>> head = np.array([150.0, 150.0, 1200.0])
        >>> e = (head - pts) / np.linalg.norm(head - pts, axis=1)[:, None]
        >>> r = ImportedReadings.from_arrays(["a", "b", "c", "d"], [45.0], np.ones((4, 1)), directions=e)
        >>> s = c.import_measurements("H1", r)
        >>> s.created, np.round(c.placements["H1"].pose.translation, 6).tolist()
        (True, [150.0, 150.0, 1200.0])
        """
        return import_readings(
            self,
            placement_id,
            readings,
            scanner=scanner,
            resample=resample,
            max_miss_mm=max_miss_mm,
            replace=replace,
        )

    def measured_points(self, placement_id: str) -> set:
        """Give the ids of the points this placement has measured (for resuming a scan).

        Parameters
        ----------
        placement_id : str
            The placement.

        Returns
        -------
        set of str
            Its measured points.
        """
        return self._measurements.measured_points(self._placement(placement_id).placement_id)

    def measurement(self, placement_id: str, point_id: str) -> Measurement:
        """Give the measurement of ``point_id`` from ``placement_id``.

        Parameters
        ----------
        placement_id : str
            The placement.
        point_id : str
            The point.

        Returns
        -------
        Measurement
            Read from the file when the campaign is bound.

        Raises
        ------
        KeyError
            There is none.
        """
        return self._measurements.get(str(placement_id), str(point_id))

    @property
    def measurements(self) -> list:
        """All measurements, in the order they were appended (a bound campaign reads them from its file)."""
        return self._measurements.all()

    def iter_measurements(self, *, batch: int = 256) -> Iterator[Measurement]:
        """Read all measurements, in the order they were appended, ``batch`` at a time.

        For a long pass over a big campaign (an export): memory stays at one batch,
        and each batch is a short read of its own, so a scan appending meanwhile is
        never kept waiting for the file (measurements it appends are included).

        Parameters
        ----------
        batch : int
            Measurements read at a time.

        Returns
        -------
        iterator of Measurement
            In append order.

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b", "c"], points=[[0, 0, 0], [1, 0, 0], [2, 0, 0]])
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurements(pid, ["a", "b", "c"], [[1j], [2j], [3j]], frequency_hz=[10.0])
        >>> [m.point_id for m in c.iter_measurements(batch=2)]
        ['a', 'b', 'c']
        """
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise InputError(f"batch must be a positive whole number; got {batch!r}")
        return self._measurements.iterate(int(batch))

    def inputs_stamp(self, placement_ids: list) -> dict | None:
        """Fingerprint what fusing these placements reads: their measurements and poses.

        It changes when a measurement of theirs is added or replaced and when a
        pose is set again: the sums of the stored rows' CRCs, and the count. A
        fusion of the campaign keeps it (stored by :meth:`store_fusion`), so that a
        result older than its inputs can say so (:func:`sldv_core.campaign.stale_fusion`).

        Parameters
        ----------
        placement_ids : list of str
            The placements.

        Returns
        -------
        dict or None
            ``n_measurements``, ``measurements_crc_sum``, ``placements_crc_sum``; None in memory.
        """
        if self._store is None:
            return None
        return self._measurements.inputs_stamp([self._placement(p).placement_id for p in placement_ids])

    def measurements_since(self, mark: int = 0) -> tuple[list, int]:
        """Read the measurements appended after ``mark``, and the mark to give next time (for a follower).

        Each batch is a short read of its own, so a scan appending meanwhile is never kept
        waiting; a measurement replaced since comes again (it moved to the end of the order).

        Parameters
        ----------
        mark : int
            0 the first time, then the mark the previous call returned.

        Returns
        -------
        (list of Measurement, int)
            The new measurements, in append order, and the new mark.

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b"], points=np.zeros((2, 3)))
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurement(pid, "a", [1j], frequency_hz=[10.0])
        >>> new, mark = c.measurements_since(0)
        >>> c.append_measurement(pid, "b", [2j], frequency_hz=[10.0])
        >>> [m.point_id for m in new], [m.point_id for m in c.measurements_since(mark)[0]]
        (['a'], ['b'])
        """
        if isinstance(mark, bool) or not isinstance(mark, (int, np.integer)) or mark < 0:
            raise InputError(f"mark must be a whole number >= 0; got {mark!r}")
        return self._measurements.since(int(mark))

    def record_scan_status(self, placement_id: str, statuses: dict) -> None:
        """Record why points of a placement are not measured yet: to measure, failed, hidden, out of range.

        ``sldv scan`` records its scan list's points ("to measure", or "hidden" / "out of
        range" for those the aiming left out) when it starts, and each unusable reading
        ("failed", with its reason), so that a viewer following the file shows them. One
        durable transaction; a later record of a point replaces its earlier one. A measured
        point needs none: its measurement says it (and wins over any record).

        Parameters
        ----------
        placement_id : str
            The placement scanning.
        statuses : dict
            ``{point_id: (status, reason)}``, status one of
            :data:`sldv_core.campaign._scan_status.STATUSES`.

        Raises
        ------
        InputError
            Unknown placement or point, or an unknown status.
        ReadOnlyCampaignError, CampaignLockedError, CampaignWriteError
            The file cannot be written.

        Examples
        --------
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b"], points=np.zeros((2, 3)))
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.record_scan_status(pid, {"a": ("failed", "no signal"), "b": ("hidden", "hidden behind the structure")})
        >>> c.scan_status()[0][(pid, "a")]
        ('failed', 'no signal')
        """
        pid = self._placement(placement_id).placement_id
        checked = {self._check_point(pt): (str(s), str(r or "")) for pt, (s, r) in dict(statuses).items()}
        if self._store is None:
            for pt, (status, _) in checked.items():
                if status not in scan_status.STATUSES:
                    raise InputError(
                        f"point {pt!r}: scan status must be one of {', '.join(scan_status.STATUSES)}; got {status!r}"
                    )
            self._scan_status.update({(pid, pt): v for pt, v in checked.items()})
            return
        for pt, (status, _) in checked.items():  # checked before the write, so nothing half-written
            if status not in scan_status.STATUSES:
                raise InputError(
                    f"point {pt!r}: scan status must be one of {', '.join(scan_status.STATUSES)}; got {status!r}"
                )
        self._store.write(lambda conn: scan_status.put_statuses(conn, pid, checked))

    def scan_status(self, *, after: int = 0) -> tuple[dict, int]:
        """Read the scan status records (see :meth:`record_scan_status`) written after ``after``.

        Parameters
        ----------
        after : int
            0 for all, then the mark the previous call returned (a follower reads only what changed).

        Returns
        -------
        (dict, int)
            ``{(placement_id, point_id): (status, reason)}`` and the new mark. A file that no
            scan recorded a status in has none.

        Raises
        ------
        FileFormatError
            A record fails its checksum.
        """
        if self._store is None:
            return dict(self._scan_status), 0
        with self._store.reading() as conn:
            return scan_status.read_statuses(conn, self._store.source, after=int(after))

    @property
    def n_measurements(self) -> int:
        """How many measurements the campaign holds (without reading them)."""
        return self._measurements.count()

    # ------------------------------------------------------------------ stacks
    def iter_stack(
        self,
        *,
        placement_ids: list | None = None,
        point_ids: list | None = None,
        lines_per_block: int | None = 256,
        reuse: bool | int = False,
    ) -> Iterator[StackBlock]:
        """Arrange the spectra for fusion, one :class:`StackBlock` of frequency lines at a time.

        A bound campaign streams from its file: peak memory is about one block
        (``n_points * n_placements * lines_per_block`` complex values), whatever the
        campaign's size.

        Parameters
        ----------
        placement_ids : list of str, optional
            Columns of the stack (default: every placement, in order).
        point_ids : list of str, optional
            Rows (default: every point, in order).
        lines_per_block : int or None
            Frequency lines per block (None: all in one).
        reuse : bool or int
            Read every block of the same width into the same ``values`` array:
            each block overwrites the previous one's values, so copy what you keep.
            It saves allocating (and the kernel zero-filling) a block per block.
            An int ``n`` uses ``n`` arrays in turn: a block's values then stay
            intact while the next ``n - 1`` blocks are read.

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
        >>> from sldv_core import Campaign, Scanner
        >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [1, 0, 0]])
        >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
        >>> c.append_measurement(pid, "a", [1j, 2j, 3j], frequency_hz=[10.0, 20.0, 30.0])
        >>> [(b.lines, b.values.shape) for b in c.iter_stack(lines_per_block=2)]
        [(slice(0, 2, None), (2, 1, 2)), (slice(2, 3, None), (2, 1, 1))]
        """
        pids = (
            list(self.placements) if placement_ids is None else [self._placement(p).placement_id for p in placement_ids]
        )
        pts = self.point_ids if point_ids is None else [self._check_point(p) for p in point_ids]
        if self._store is None:
            yield from iter_memory_blocks(self._measurements.memory.values(), pids, pts, lines_per_block, reuse)
            return
        conn, source = self._store.connection(), self._store.source

        def axis(axis_id):
            return self._measurements.axis(conn, axis_id, source)

        try:
            yield from iter_file_blocks(conn, source, pids, pts, lines_per_block, axis, self._head.point_index, reuse)
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None

    def stack(
        self, *, placement_ids: list | None = None, point_ids: list | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arrange all spectra for fusion at once (see :meth:`iter_stack` to stream them).

        Parameters
        ----------
        placement_ids : list of str, optional
            Columns (default: every placement).
        point_ids : list of str, optional
            Rows (default: every point).

        Returns
        -------
        values : complex ndarray, shape (n_points, n_placements, n_lines)
            NaN where a placement did not measure a point.
        inputs : ndarray, shape (n_points, n_placements, 2)
            Scanner inputs of each measurement (NaN where missing or not recorded).
        frequency_hz : ndarray, shape (n_lines,)
            The frequency axis.
        """
        blocks = list(self.iter_stack(placement_ids=placement_ids, point_ids=point_ids, lines_per_block=None))
        b = blocks[0]
        return b.values, np.array(b.inputs), b.frequency_hz

    # ------------------------------------------------------------------ the stored fusion
    def fusion_writer(
        self,
        *,
        placement_ids: list,
        point_ids: list,
        frequency_hz: np.ndarray,
        point_arrays: dict,
        info: dict,
        background: bool = False,
    ) -> FusionWriter:
        """Start storing a fused result block by block (see :class:`FusionWriter`).

        Nothing is visible until :meth:`FusionWriter.commit`, which replaces any
        earlier result atomically; a crash before it leaves the earlier one.
        :meth:`store_fusion` is the way to store a fusion; this is its storage layer.

        Parameters
        ----------
        placement_ids : list of str
            The placements that were fused (each must be in the campaign).
        point_ids : list of str
            The points of the result (each must be in the campaign).
        frequency_hz : array_like, shape (n_lines,)
            The frequency of each line.
        point_arrays : dict of str to ndarray
            Arrays stored once (e.g. per point).
        info : dict
            JSON-serialisable description of the fusion.
        background : bool
            Store the blocks of a file-bound campaign on a thread of their own
            (see :class:`FusionWriter`); the caller then must not change a block's
            arrays until :meth:`FusionWriter.flush` returns.

        Returns
        -------
        FusionWriter
            Write its blocks, then commit.
        """
        pids = [self._placement(p).placement_id for p in placement_ids]
        pts = [self._check_point(p) for p in point_ids]
        if self._store is None:
            backend = fstore.MemoryFusionBackend(self._keep_fusion)
        else:
            self._store.refuse_if_readonly()
            backend = fstore.FileFusionBackend(self._store, background=background)
        return FusionWriter(
            backend, placement_ids=pids, point_ids=pts, frequency_hz=frequency_hz, point_arrays=point_arrays, info=info
        )

    def _keep_fusion(self, fusion: StoredFusion) -> None:
        self._fusion = fusion

    def fusion(self) -> StoredFusion | None:
        """Give the stored fused result, as stored (its arrays read lazily from a bound campaign's file).

        Returns
        -------
        StoredFusion or None
            None when the campaign holds no fusion.
        """
        if self._store is None:
            return self._fusion
        conn, source = self._store.connection(), self._store.source
        self.refresh()
        try:
            f = fstore.read_file_fusion(conn, source)
        except sqlite3.DatabaseError as exc:
            raise store.sqlite_error(source, exc) from None
        self._head.check_fusion(f, source)
        return f

    def store_fusion(
        self, fusion: FusionResult | FusionBlocks, *, progress: Callable[[int, int], None] | None = None
    ) -> FusionResult:
        """Store a fusion of this campaign as its fused result, replacing any earlier one atomically.

        Two ways, by what is given:

        - a :class:`~sldv_core.fusion.FusionResult` of :func:`~sldv_core.campaign.fuse_campaign`
          (its velocity in memory) is written as it is;
        - a :class:`~sldv_core.campaign.FusionBlocks` of
          :func:`~sldv_core.campaign.fuse_campaign_blocks` is fused here block by block, each
          block stored on a background writer while the next is read and fused: memory stays at
          about two blocks whatever the campaign's size (``sldv fuse`` does this).

        Nothing is visible until the last block is stored; after an error or Ctrl-C the earlier
        result stays. The result keeps the settings and the inputs stamp of its fusion
        (:func:`~sldv_core.campaign.stale_fusion`).

        Parameters
        ----------
        fusion : FusionResult or FusionBlocks
            What to store.
        progress : callable, optional
            ``progress(lines_done, n_lines)`` after each stored block.

        Returns
        -------
        FusionResult
            What was stored; a streamed fusion's ``velocity`` is None (it is in the file only).

        Raises
        ------
        InputError
            Not a fusion of a campaign (no placement ids), or one without its velocity.
        ReadOnlyCampaignError, CampaignLockedError, CampaignWriteError
            The file cannot be written (checked before any fusing).
        """
        return write_fusion(self, fusion, progress=progress)

    def load_fusion(self, *, lines: slice = slice(None)) -> FusionResult:
        """Read the stored fused result back as a :class:`~sldv_core.fusion.FusionResult`.

        Parameters
        ----------
        lines : slice
            Frequency lines to read (default: all). The covariance's pose term
            uses the mean square motion over these lines.

        Returns
        -------
        FusionResult
            The result :meth:`store_fusion` stored, bit for bit (its ``info`` and ``placement_ids`` too).

        Raises
        ------
        InputError
            The campaign holds no fused result.
        """
        f = self.fusion()
        if f is None:
            where = f" in {self.path}" if self.path is not None else ""
            raise InputError(f"no fused result{where}; run `sldv fuse` (or Campaign.store_fusion) first")
        return result_from_stored(f, lines)

    def __repr__(self) -> str:
        where = f" file={str(self.path)!r}" if self._store is not None else ""
        return (
            f"<Campaign {self.name!r}: {len(self.point_ids)} points, {len(self.placements)} placements, "
            f"{self.n_measurements} measurements{where}>"
        )
