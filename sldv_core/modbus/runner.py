"""Scan runner (aim -> settle -> measure for every point of a head's scan list) and target registration.

Measurements go to a *sink*: anything with
``append_measurement(placement_id, point_id, value, *, frequency_hz=None, inputs=None, meta=None)``
(``value`` and ``frequency_hz`` one-element sequences: one frequency line; durable when it returns)
and ``measured_points(placement_id) -> set`` --
:class:`sldv_core.campaign.Campaign` is one; :class:`JsonLinesSink` and
:class:`MemorySink` here are small stand-ins. A point is appended only once
its measurement is complete, and points the sink already holds are skipped,
so re-running an interrupted scan neither repeats nor loses points. A sink
that also has ``record_scan_status(placement_id, {point_id: (status, reason)})``
(a Campaign) is told, when the run starts, which points it will measure and
which the aiming left out (hidden, out of range), and each failed point with
its reason: what ``sldv view --follow`` shows while the scan runs.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import ControllerTimeout, FileFormatError, InputError
from ..pose import TargetSet
from .client import Measurement, ScannerController  # noqa: F401  (the runner drives these; needs pymodbus)
from .errors import MeasurementError

__all__ = ["run_scan", "ScanReport", "MemorySink", "JsonLinesSink", "record_targets"]


class _ScanList(Protocol):
    """What :func:`run_scan` scans: a :class:`sldv_core.aiming.ScanList` (aiming sits beside modbus)."""

    point_ids: Sequence[str]
    inputs: ArrayLike


class _Sink(Protocol):
    """Where :func:`run_scan` appends: a Campaign, a JsonLinesSink or a MemorySink."""

    def append_measurement(self, placement_id: str, point_id: str, value: ArrayLike, **kw: object) -> None: ...

    def measured_points(self, placement_id: str) -> set: ...


class MemorySink:
    """In-memory sink (tests, benchmarks).

    Examples
    --------
    >>> s = MemorySink()
    >>> s.append_measurement("head0", "p1", [1 + 2j], frequency_hz=[45.0])
    >>> s.measured_points("head0"), s.rows[0]["value"]
    ({'p1'}, (1+2j))
    """

    def __init__(self):
        self.rows: list = []

    def append_measurement(
        self,
        placement_id: str,
        point_id: str,
        value: ArrayLike,
        *,
        frequency_hz: ArrayLike | None = None,
        inputs: ArrayLike | None = None,
        meta: dict | None = None,
        **_: object,
    ) -> None:
        """Append one measurement (the sink interface of :class:`~sldv_core.campaign.Campaign`).

        Parameters
        ----------
        placement_id : str
            The head placement it belongs to.
        point_id : str
            The point measured.
        value : array_like of complex
            The reading, mm/s; the first element is kept.
        frequency_hz : array_like of float, optional
            Its frequency, Hz; the first element is kept.
        inputs : array_like, shape (2,), optional
            The mirror feedback, V.
        meta : dict, optional
            More about the reading (JSON-ready).
        **_ : dict
            Other keywords of the sink interface, ignored here.
        """
        self.rows.append(
            {
                "placement_id": placement_id,
                "point_id": str(point_id),
                "value": complex(np.ravel(value)[0]),
                "frequency_hz": _first(frequency_hz),
                "inputs": None if inputs is None else [float(v) for v in inputs],
                "meta": dict(meta or {}),
            }
        )

    def measured_points(self, placement_id: str) -> set[str]:
        """Return the points of a placement that the sink holds.

        Parameters
        ----------
        placement_id : str
            The head placement.

        Returns
        -------
        set of str
            Point ids.
        """
        return {r["point_id"] for r in self.rows if r["placement_id"] == placement_id}


def _first(x):
    return None if x is None else float(np.ravel(x)[0])


class JsonLinesSink:
    """Append-only JSON-lines file, one measurement per line, fsync'ed on every append.

    A line torn by a crash (the last one, without its newline) is ignored on
    reading, so that point is measured again on resume.

    Parameters
    ----------
    path : str or path-like
        The file (created on the first append, with its folder).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> s = JsonLinesSink(pathlib.Path(tempfile.mkdtemp()) / "scan.jsonl")
    >>> s.append_measurement("head0", "p1", [0.5 - 1j], frequency_hz=[45.0])
    >>> s.measured_points("head0"), s.rows()[0]["value"]
    ({'p1'}, (0.5-1j))
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    def append_measurement(
        self,
        placement_id: str,
        point_id: str,
        value: ArrayLike,
        *,
        frequency_hz: ArrayLike | None = None,
        inputs: ArrayLike | None = None,
        meta: dict | None = None,
        **_: object,
    ) -> None:
        """Append one measurement as a line, fsync'ed (the sink interface of :class:`~sldv_core.campaign.Campaign`).

        Parameters
        ----------
        placement_id : str
            The head placement it belongs to.
        point_id : str
            The point measured.
        value : array_like of complex
            The reading, mm/s; the first element is kept.
        frequency_hz : array_like of float, optional
            Its frequency, Hz; the first element is kept.
        inputs : array_like, shape (2,), optional
            The mirror feedback, V.
        meta : dict, optional
            More about the reading (JSON-ready).
        **_ : dict
            Other keywords of the sink interface, ignored here.
        """
        value = complex(np.ravel(value)[0])
        row = {
            "placement_id": placement_id,
            "point_id": str(point_id),
            "re": value.real,
            "im": value.imag,
            "frequency_hz": _first(frequency_hz),
            "inputs": None if inputs is None else [float(v) for v in inputs],
            "meta": meta or {},
        }
        line = json.dumps(row, allow_nan=True) + "\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # a torn last line from an earlier crash must not swallow this one
        if self.path.exists() and self.path.stat().st_size:
            with open(self.path, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    line = "\n" + line
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())

    def rows(self) -> list[dict]:
        """Read back every measurement in the file.

        Returns
        -------
        list of dict
            One per line: placement_id, point_id, value (complex), frequency_hz, inputs, meta.

        Raises
        ------
        FileFormatError
            A line other than a torn last one is not a JSON record.
        """
        if not self.path.exists():
            return []
        out = []
        text = self.path.read_text(encoding="utf-8")
        lines = text.split("\n")
        for k, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                if k == len(lines) - 1 or not lines[k + 1 :] or all(not s.strip() for s in lines[k + 1 :]):
                    continue  # torn last line
                raise FileFormatError(f"{self.path}, line {k + 1}: not a JSON measurement record") from None
            row["value"] = complex(row.pop("re"), row.pop("im"))
            out.append(row)
        return out

    def measured_points(self, placement_id: str) -> set[str]:
        """Return the points of a placement that the file holds.

        Parameters
        ----------
        placement_id : str
            The head placement.

        Returns
        -------
        set of str
            Point ids.
        """
        return {r["point_id"] for r in self.rows() if r["placement_id"] == placement_id}


@dataclass
class ScanReport:
    """What :func:`run_scan` did.

    Parameters
    ----------
    placement_id : str
        The head placement scanned.
    measured : list of str
        Points measured (and appended) by this run, in order.
    already : list of str
        Points skipped because the sink already held them (resume).
    failed : dict
        Point id -> why its measurement was unusable (not appended; a
        re-run tries them again).
    total : int
        Points in the scan list.
    elapsed_s : float
        Wall time of the run, seconds.
    beam_misses : dict
        Point id -> why its stored beam misses the point (the ``check`` of :func:`run_scan`):
        measured and stored all the same, with ``meta["beam_miss"]``.
    """

    placement_id: str
    measured: list = field(default_factory=list)
    already: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    total: int = 0
    elapsed_s: float = 0.0
    beam_misses: dict = field(default_factory=dict)

    @property
    def points_per_s(self) -> float:
        """Points measured per second of this run (NaN before it ran)."""
        return len(self.measured) / self.elapsed_s if self.elapsed_s > 0 else math.nan

    @property
    def complete(self) -> bool:
        """Whether every point of the scan list is now in the sink."""
        return not self.failed and len(self.measured) + len(self.already) == self.total

    def summary(self) -> str:
        """Describe the run in words.

        Returns
        -------
        str
            One line of counts, then one line per failed point.
        """
        s = (
            f"placement {self.placement_id}: {len(self.measured)} measured, {len(self.already)} already in the "
            f"file, {len(self.failed)} failed, of {self.total} points in {self.elapsed_s:.2f} s"
        )
        for pid, why in self.failed.items():
            s += f"\n  failed {pid}: {why}"
        if self.beam_misses:
            s += (
                f"\n{len(self.beam_misses)} stored measurement{'s' if len(self.beam_misses) != 1 else ''} "
                "whose beam misses its point (the scan list may be another head's, or the pose wrong):"
            )
        for pid, why in self.beam_misses.items():
            s += f"\n  beam misses {pid}: {why}"
        return s


def _scan_items(scan_list):
    try:
        ids, inputs = list(scan_list.point_ids), np.asarray(scan_list.inputs, dtype=float)
    except AttributeError:
        raise InputError("scan_list must have .point_ids and .inputs (a sldv_core.aiming.ScanList)") from None
    if inputs.shape != (len(ids), 2) or not np.all(np.isfinite(inputs)):
        raise InputError(f"scan_list inputs must be finite with shape ({len(ids)}, 2); got {inputs.shape}")
    ids = [str(p) for p in ids]
    if len(set(ids)) != len(ids):
        raise InputError("scan_list point ids are not unique")
    return ids, inputs


def _skipped_status(reason: str) -> str:
    """The scan status of a point the aiming left out, from its reason (``sldv aim``'s words)."""
    return "hidden" if "hidden" in str(reason) else "out of range"


def _record_plan(sink, placement_id: str, ids: list, done: set, scan_list) -> Callable | None:
    """Tell a sink that keeps scan status records what this run will measure and what aiming left out."""
    record = getattr(sink, "record_scan_status", None)
    if not callable(record):
        return None
    plan = {p: ("to measure", "") for p in ids if p not in done}
    known = getattr(sink, "point_ids", None)
    known = None if known is None else set(known)
    for p, why in (getattr(scan_list, "skipped", None) or {}).items():
        if p not in done and (known is None or p in known):
            plan[str(p)] = (_skipped_status(why), str(why))
    if plan:
        record(placement_id, plan)
    return record


def run_scan(
    controller: ScannerController,
    scan_list: _ScanList,
    sink: _Sink,
    placement_id: str,
    *,
    progress: Callable[[int, int, str, Measurement], object] | None = None,
    on_bad: str = "skip",
    meta: dict | None = None,
    check: Callable[[str, ArrayLike], object] | None = None,
) -> ScanReport:
    """Measure every point of a head's scan list that the sink does not hold yet.

    Parameters
    ----------
    controller : ScannerController
        The connected controller of the head.
    scan_list : ScanList
        Point ids and scanner inputs (V) in path order (:func:`sldv_core.aiming.make_scan_list`).
    sink : object
        See the module docstring; each measurement is appended as soon as it
        is complete.
    placement_id : str
        The head placement the measurements belong to.
    progress : callable, optional
        ``progress(k, n, point_id, measurement)`` after each point (k counts
        points done including earlier runs).
    on_bad : {"skip", "raise"}
        What to do with an unusable measurement (:class:`MeasurementError`):
        record it in :attr:`ScanReport.failed` and go on, or stop.
    meta : dict, optional
        Extra metadata stored with every measurement.
    check : callable, optional
        ``check(point_id, feedback)`` before each measurement is stored: a problem with it (e.g. a
        :class:`~sldv_core.campaign.BeamMiss` of :func:`~sldv_core.campaign.beam_checker`: its
        beam misses its point) or None. A measurement with a problem is stored all the same, with
        ``meta["beam_miss"]`` saying it, and named in :attr:`ScanReport.beam_misses`: the
        reading is real, and the pose it was checked against may be what is wrong.

    Returns
    -------
    ScanReport
        What was measured, skipped and failed.

    Raises
    ------
    ControllerConnectionError, ControllerTimeout, ModbusExceptionError
        When the controller cannot be reached after the transport's retries;
        everything appended before stays, and calling again resumes.

    Examples
    --------
    >>> from sldv_core.aiming import ScanList
    >>> from sldv_core.modbus import ScannerController, ControllerSimulator, SimulatorOptions
    >>> from sldv_core.modbus._minirig import MiniRig
    >>> sink = MemorySink()
    >>> with ControllerSimulator(MiniRig(), options=SimulatorOptions(settle_time_s=0.0)) as sim, \\
    ...         ScannerController("127.0.0.1", sim.port) as ctl:
    ...     rep = run_scan(ctl, ScanList(["a", "b"], [[0, 0], [1, 1]]), sink, "head0")
    ...     again = run_scan(ctl, ScanList(["a", "b"], [[0, 0], [1, 1]]), sink, "head0")
    >>> rep.measured, again.measured, again.already
    (['a', 'b'], [], ['a', 'b'])
    """
    if on_bad not in ("skip", "raise"):
        raise InputError(f"on_bad must be 'skip' or 'raise'; got {on_bad!r}")
    ids, inputs = _scan_items(scan_list)
    done = {str(p) for p in sink.measured_points(placement_id)}
    report = ScanReport(str(placement_id), total=len(ids))
    report.already = [p for p in ids if p in done]
    # a follower (sldv view --follow) shows what is still to measure, hidden or out of range, and why a point failed
    record = _record_plan(sink, placement_id, ids, done, scan_list)
    t0 = time.perf_counter()
    k = len(report.already)
    try:
        for pid, (x, y) in zip(ids, inputs):
            if pid in done:
                continue
            try:
                m = controller.aim_and_measure(float(x), float(y))
            except MeasurementError as exc:
                if on_bad == "raise":
                    raise
                report.failed[pid] = str(exc)
                if record is not None:
                    record(placement_id, {pid: ("failed", str(exc))})
                continue
            info = {"command_v": [float(x), float(y)], **m.to_meta(), **(meta or {})}
            problem = None if check is None else check(pid, m.feedback)
            if problem is not None:
                info["beam_miss"] = str(problem)
                report.beam_misses[pid] = str(problem)
            # the feedback is where the beam really was (and what registration records)
            sink.append_measurement(
                placement_id, pid, [m.velocity], frequency_hz=[m.frequency_hz], inputs=m.feedback, meta=info
            )
            done.add(pid)
            report.measured.append(pid)
            k += 1
            if progress is not None:
                progress(k, len(ids), pid, m)
    finally:
        report.elapsed_s = time.perf_counter() - t0
    return report


def record_targets(
    controller: ScannerController,
    names: Sequence[str],
    points: ArrayLike,
    *,
    wait: Callable[[str, int], object],
    samples: int = 5,
    interval_s: float = 0.0,
    timeout_s: float = 10.0,
) -> TargetSet:
    """Fill a target list from the mirror feedback while the operator aims at each target.

    Parameters
    ----------
    controller : ScannerController
        The connected controller of the head.
    names : list of str
        The targets' names.
    points : array_like, shape (n, 3)
        Structure-frame coordinates of the targets, mm.
    wait : callable
        ``wait(name, k)`` returns when the beam is on target ``k`` (the CLI
        waits for Enter; a test moves the mirrors itself).
    samples : int
        Feedback readings (with the settled bit set) averaged per target.
    interval_s : float
        Pause between readings, seconds.
    timeout_s : float
        Longest wait for the settled bit after ``wait`` returns.

    Returns
    -------
    TargetSet
        Names, points and the averaged feedback inputs (V).
    """

    pts = np.asarray(points, dtype=float)
    names = [str(n) for n in names]
    if pts.shape != (len(names), 3) or not np.all(np.isfinite(pts)):
        raise InputError(f"points must be finite with shape ({len(names)}, 3); got {pts.shape}")
    if samples < 1:
        raise InputError(f"samples must be >= 1; got {samples}")
    inputs = np.zeros((len(names), 2))
    for k, name in enumerate(names):
        wait(name, k)
        got, deadline = [], time.monotonic() + timeout_s
        while len(got) < samples:
            snap = controller.read(["scanner_settled", "mirror_x_feedback", "mirror_y_feedback"])
            fb = (snap["mirror_x_feedback"], snap["mirror_y_feedback"])
            if not all(math.isfinite(v) for v in fb):
                raise MeasurementError(f"mirror feedback is not finite while recording target {name!r}: {fb}")
            if snap["scanner_settled"]:
                got.append(fb)
            elif time.monotonic() > deadline:
                raise ControllerTimeout(f"scanner did not settle on target {name!r} within {timeout_s:g} s")
            if interval_s:
                time.sleep(interval_s)
        inputs[k] = np.mean(got, axis=0)
    return TargetSet(names, pts, inputs)
