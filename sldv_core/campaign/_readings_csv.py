"""Another instrument's readings of one placement, from a CSV of complex spectra (``docs/campaign-workflow.md``).

One row per point and frequency line: ``point_id,frequency_hz,re,im`` and either the
scanner inputs ``vx,vy`` (as in a scan list) or the unit beam direction ``ex,ey,ez`` in
the structure frame, from the point toward the head (``e`` of ``docs/models.md``). This
module reads and checks the file on its own; what only the campaign can tell (unknown
point ids, another frequency axis, a beam from the wrong side of the surface) is checked
when the readings are imported.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from math import isfinite

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import FileFormatError, InputError, ShapeMismatchError
from ..pose import UNIT_TOLERANCE
from ..validation import as_array, read_text

__all__ = ["VELOCITY_UNITS", "ImportedReadings", "read_readings_csv"]

#: Factor from each accepted velocity unit to mm/s, the unit of a campaign's readings.
VELOCITY_UNITS = {"mm/s": 1.0, "m/s": 1000.0, "in/s": 25.4}
_REQUIRED = ("point_id", "frequency_hz", "re", "im")
_INPUTS = ("vx", "vy")
_DIRECTIONS = ("ex", "ey", "ez")
_SHOWN = 5  # ids named in one message before "and N more"
_PROGRESS_ROWS = 100_000


def _listed(items: Sequence[str]) -> str:
    shown = ", ".join(items[:_SHOWN])
    return shown + (f" and {len(items) - _SHOWN} more" if len(items) > _SHOWN else "")


@dataclass(frozen=True)
class ImportedReadings:
    """One placement's readings, checked and in mm/s, ready to append to a campaign.

    Parameters
    ----------
    point_ids : list of str
        The points, in the order the file first names them.
    frequency_hz : numpy.ndarray, shape (n_lines,)
        The frequency axis all points share, ascending.
    values : numpy.ndarray of complex, shape (n_points, n_lines)
        The line-of-sight readings (mm/s).
    inputs : numpy.ndarray, shape (n_points, 2), or None
        Scanner inputs of each point's beam, when the file gives ``vx,vy``.
    directions : numpy.ndarray, shape (n_points, 3), or None
        Unit beam directions from each point toward the head, when it gives ``ex,ey,ez``.
    source : str
        Where they came from, as the report states it (the file and its unit).
    refused : dict
        With ``skip_bad``: each reason a row was refused, and the ids (point and line) refused for it.
    coherence : numpy.ndarray, shape (n_points, n_lines), or None
        Of readings estimated from time series over a reference (NaN where none applies).
    notes : tuple of str
        What the readings rest on (for example no velocity unit in the file), shown with the import.
    """

    point_ids: list
    frequency_hz: np.ndarray
    values: np.ndarray
    inputs: np.ndarray | None
    directions: np.ndarray | None
    source: str
    refused: dict = field(default_factory=dict)
    coherence: np.ndarray | None = None
    notes: tuple = ()

    @classmethod
    def from_arrays(
        cls,
        point_ids: Sequence[object],
        frequency_hz: ArrayLike,
        values: ArrayLike,
        *,
        inputs: ArrayLike | None = None,
        directions: ArrayLike | None = None,
        velocity_unit: str = "mm/s",
        source: str = "arrays",
    ) -> ImportedReadings:
        """Readings given as numpy arrays, checked as a file's are.

        Parameters
        ----------
        point_ids : sequence, length n_points
            The points' ids (unique).
        frequency_hz : array_like, shape (n_lines,)
            The frequency axis, ascending and non-negative.
        values : array_like of complex, shape (n_points, n_lines)
            The line-of-sight readings, in ``velocity_unit``.
        inputs : array_like, shape (n_points, 2), optional
            Scanner inputs of each point's beam...
        directions : array_like, shape (n_points, 3), optional
            ...or unit beam directions from each point toward the head (exactly one of the two).
        velocity_unit : {"mm/s", "m/s", "in/s"}, default "mm/s"
            Unit of ``values``; stored in mm/s.
        source : str, default "arrays"
            Where they came from, for the report.

        Returns
        -------
        ImportedReadings
            The same checks as :func:`read_readings_csv`, with one-line errors naming the point.

        Examples
        --------
        >>> r = ImportedReadings.from_arrays(["a", "b"], [45.0], [[1j], [2.0]], directions=[[0, 0, 1], [0, 1, 0]])
        >>> r.directions.tolist(), r.values.tolist()
        ([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]], [[1j], [(2+0j)]])
        """
        if velocity_unit not in VELOCITY_UNITS:
            raise InputError(f"velocity_unit must be one of {', '.join(VELOCITY_UNITS)}; got {velocity_unit!r}")
        ids = [str(p) for p in point_ids]
        seen: set = set()
        dup = [p for p in ids if p in seen or seen.add(p)]
        if dup:
            raise InputError(f"point {dup[0]} is given twice")
        n = len(ids)
        if n == 0:
            raise InputError("no readings: point_ids is empty")
        f = as_array(np.array(frequency_hz, dtype=float, ndmin=1), "frequency_hz", ndim=1)
        if np.any(f < 0) or np.any(np.diff(f) <= 0):
            raise InputError("frequency_hz must be non-negative and strictly ascending")
        try:
            vals = np.asarray(values, dtype=complex)
        except (TypeError, ValueError) as exc:
            raise InputError(f"values must be numeric: {exc}") from None
        if vals.shape != (n, f.size):
            raise ShapeMismatchError(f"values must have shape ({n}, {f.size}) for {n} points and {f.size} lines")
        bad = ~np.isfinite(vals).all(axis=1)
        if bad.any():
            raise InputError(f"values of point {ids[int(np.argmax(bad))]} contain NaN or infinity")
        if (inputs is None) == (directions is None):
            raise InputError("give exactly one of inputs (scanner inputs) or directions (beam directions)")
        if inputs is not None:
            beam = as_array(inputs, "inputs")
            if beam.shape != (n, 2):
                raise ShapeMismatchError(f"inputs must have shape ({n}, 2); got {beam.shape}")
        else:
            beam = as_array(directions, "directions")
            if beam.shape != (n, 3):
                raise ShapeMismatchError(f"directions must have shape ({n}, 3); got {beam.shape}")
            norms = np.linalg.norm(beam, axis=1)
            off = np.flatnonzero(np.abs(norms - 1.0) > UNIT_TOLERANCE)
            if off.size:
                i = int(off[0])
                raise InputError(f"direction of point {ids[i]} is not a unit vector (length {norms[i]:.6g})")
            beam = beam / norms[:, None]
        return cls(
            point_ids=ids,
            frequency_hz=f,
            values=vals * VELOCITY_UNITS[velocity_unit],
            inputs=beam if inputs is not None else None,
            directions=beam if directions is not None else None,
            source=f"{source} ({velocity_unit})",
        )

    @property
    def n_refused(self) -> int:
        """Number of rows refused (only with ``skip_bad``)."""
        return sum(len(v) for v in self.refused.values())

    def describe_refused(self) -> str:
        """One line counting the refused rows by reason and naming the first of each ("" when none).

        Returns
        -------
        str
            For example ``"2 rows refused: duplicate rows (...): point a at 45 Hz (line 3), ..."``.
        """
        if not self.refused:
            return ""
        parts = [f"{len(ids)} {reason}: {_listed(ids)}" for reason, ids in self.refused.items()]
        return f"{self.n_refused} refused: " + "; ".join(parts)


def read_readings_csv(
    path: str | os.PathLike,
    *,
    velocity_unit: str = "mm/s",
    skip_bad: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ImportedReadings:
    """Read and check one placement's readings from a CSV of complex spectra.

    Parameters
    ----------
    path : str or path-like
        The CSV: a header, then ``point_id,frequency_hz,re,im`` and ``vx,vy`` or
        ``ex,ey,ez`` on every row (other columns are ignored; the order is free).
    velocity_unit : {"mm/s", "m/s", "in/s"}, default "mm/s"
        Unit of ``re`` and ``im``; the readings are returned in mm/s.
    skip_bad : bool, default False
        Leave out refused rows (and points left without a full axis) instead of failing;
        they are counted and named in ``refused``.
    progress : callable, optional
        ``progress(k, n)`` every 100 000 rows and at the end: ``k`` of about ``n`` rows read (``n``
        estimated from the file's lines); a file under 100 000 rows reports nothing.

    Returns
    -------
    ImportedReadings
        The readings, checked.

    Raises
    ------
    FileFormatError
        The file cannot be read, lacks a column, or has a row that is not numbers,
        a duplicate row, a point whose beam changes between its rows or whose lines
        differ from the others', or a direction that is not a unit vector: each named
        by the point id and line (unless ``skip_bad``).
    InputError
        An unknown ``velocity_unit``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "P1.csv"
    >>> _ = p.write_text(
    ...     "point_id,frequency_hz,re,im,vx,vy\\n"
    ...     "a,45,1.0,0.5,0.1,0.2\\n"
    ...     "b,45,0.2,-0.1,0.3,0.2\\n"
    ... )
    >>> r = read_readings_csv(p)
    >>> r.point_ids, r.values.tolist(), r.inputs.tolist()
    (['a', 'b'], [[(1+0.5j)], [(0.2-0.1j)]], [[0.1, 0.2], [0.3, 0.2]])
    >>> complex(read_readings_csv(p, velocity_unit="m/s").values[0, 0])
    (1000+500j)
    """
    if velocity_unit not in VELOCITY_UNITS:
        raise InputError(f"velocity_unit must be one of {', '.join(VELOCITY_UNITS)}; got {velocity_unit!r}")
    scale = VELOCITY_UNITS[velocity_unit]
    text = read_text(path, "readings file")
    where = os.fspath(path)
    rows = csv.reader(io.StringIO(text))
    header = next((r for r in rows if r and any(f.strip() for f in r)), None)
    if header is None:
        raise FileFormatError(f"{where}: empty readings file; expected a header {','.join(_REQUIRED)},vx,vy")
    names = [h.strip().lower() for h in header]
    missing = [c for c in _REQUIRED if c not in names]
    if missing:
        raise FileFormatError(f"{where}: the header lacks {', '.join(missing)} (it has {','.join(names)})")
    has_v, has_e = all(c in names for c in _INPUTS), all(c in names for c in _DIRECTIONS)
    if has_v == has_e:
        which = "both" if has_v else "neither"
        raise FileFormatError(
            f"{where}: each row needs either the scanner inputs vx,vy or the beam direction ex,ey,ez; "
            f"the file has {which}"
        )
    beam_cols = _INPUTS if has_v else _DIRECTIONS
    col = {c: names.index(c) for c in (*_REQUIRED, *beam_cols)}
    refused: dict = {}

    def refuse(reason: str, ident: str) -> None:
        if not skip_bad:
            raise FileFormatError(f"{where}: {reason}: {ident}")
        refused.setdefault(reason, []).append(ident)

    by_point: dict = {}  # point id -> {frequency: value}, in the file's order
    beam_of: dict = {}
    about = max(1, text.count("\n"))  # rows, near enough, for the progress
    for lineno, row in enumerate(rows, start=2):
        if progress is not None and lineno % _PROGRESS_ROWS == 0:
            progress(lineno, max(about, lineno))
        if not row or not any(f.strip() for f in row):
            continue
        if len(row) < len(names):
            refuse("rows with fewer fields than the header", f"line {lineno}")
            continue
        pid = row[col["point_id"]].strip()
        if not pid:
            refuse("rows without a point id", f"line {lineno}")
            continue
        try:
            f = float(row[col["frequency_hz"]])
            v = complex(float(row[col["re"]]), float(row[col["im"]])) * scale
            beam = tuple(float(row[col[c]]) for c in beam_cols)
        except ValueError:
            refuse("rows that are not numbers", f"point {pid} (line {lineno})")
            continue
        if not (isfinite(f) and f >= 0 and isfinite(v.real) and isfinite(v.imag) and all(map(isfinite, beam))):
            refuse("rows with NaN, infinity or a negative frequency", f"point {pid} (line {lineno})")
            continue
        lines = by_point.setdefault(pid, {})
        if f in lines:
            refuse("duplicate rows (the same point and frequency twice)", f"point {pid} at {f:g} Hz (line {lineno})")
            continue
        if pid in beam_of and beam_of[pid] != beam:
            what = "scanner inputs" if has_v else "beam direction"
            refuse(f"points whose {what} change between their rows", f"point {pid} (line {lineno})")
            continue
        beam_of[pid] = beam
        lines[f] = v
    if progress is not None and about >= _PROGRESS_ROWS:  # a short file reads at once: no progress to show
        progress(about, about)
    by_point = {p: lines for p, lines in by_point.items() if lines}
    if not by_point:
        raise FileFormatError(
            f"{where}: no readings" + (f" ({sum(map(len, refused.values()))} rows refused)" if refused else "")
        )
    # Every point must have the same lines: the axis of the most points is the file's.
    axes: dict = {}
    for p, lines in by_point.items():
        axes.setdefault(tuple(sorted(lines)), []).append(p)
    axis = max(axes, key=lambda a: len(axes[a]))
    for a, pts in axes.items():
        if a != axis:
            for p in pts:
                refuse(
                    f"points whose frequency lines differ from the others' "
                    f"({len(axis)} lines, {axis[0]:g}-{axis[-1]:g} Hz)",
                    f"point {p} ({len(a)} lines)",
                )
    ids = [p for p in by_point if tuple(sorted(by_point[p])) == axis]
    beams = np.array([beam_of[p] for p in ids], dtype=float)
    if has_e:
        norms = np.linalg.norm(beams, axis=1)
        off = np.abs(norms - 1.0) > UNIT_TOLERANCE
        for i in np.flatnonzero(off):
            refuse("points whose direction is not a unit vector", f"point {ids[i]} (length {norms[i]:.6g})")
        ids = [p for p, bad in zip(ids, off) if not bad]
        beams = beams[~off] / norms[~off][:, None]
    if not ids:
        raise FileFormatError(f"{where}: no point is left once the refused rows are taken out")
    freq = np.array(axis, dtype=float)
    values = np.array([[by_point[p][f] for f in axis] for p in ids], dtype=complex)
    return ImportedReadings(
        point_ids=ids,
        frequency_hz=freq,
        values=values,
        inputs=beams if has_v else None,
        directions=beams if has_e else None,
        source=f"{where} (CSV of spectra, {velocity_unit})",
        refused=refused,
    )
