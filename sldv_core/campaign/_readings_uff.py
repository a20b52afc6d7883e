"""Another instrument's readings of one placement from UFF dataset 58: spectra, or time series with a reference.

Each 58 record is one channel at one node: its response node is the point id. Complex records
(spectra, cross spectra, frequency responses) are read as the readings at their lines. Real
time records (function type 1) become readings at chosen lines: H1 over a reference channel by
Welch averaging, or a steady sine's amplitude by a fit (:mod:`sldv_core.spectra`). The
reference channel is the record whose response node or entity name is ``reference``; each
response is paired with the last reference record before it in the file (a roving test's
acquisitions each write the reference and then their responses), or with the only one.

The beam of each point comes from a CSV beside the file (``point_id,vx,vy`` or
``point_id,ex,ey,ez``), or, when none is given, from the response node's displacement
coordinate system in the same file (2411 with 2420), whose +Z is the beam from the point
toward the head.
"""

from __future__ import annotations

import csv
import io
import os

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import FileFormatError, InputError
from ..geometry import node_frames, read_uff_sets
from ..spectra import h1_spectrum, sine_spectrum
from ..validation import read_text
from ._readings_csv import VELOCITY_UNITS, ImportedReadings

__all__ = ["read_readings_uff", "read_beams_csv"]

_TIME = 1  # 58 function type: time response
_NODE_SETS = (15, 2411, 18, 2420)
#: Ordinate unit labels of 58 records, as instruments write them, and the unit they mean.
_LABELS = {"mm/s": "mm/s", "m/s": "m/s", "in/s": "in/s", "ips": "in/s", "mm s^-1": "mm/s", "m s^-1": "m/s"}


def read_beams_csv(path: str | os.PathLike) -> tuple[list, np.ndarray, str]:
    """Read the beam of each point from a CSV: ``point_id,vx,vy`` or ``point_id,ex,ey,ez``.

    Parameters
    ----------
    path : str or path-like
        The CSV, with a header.

    Returns
    -------
    point_ids : list of str
        The points, in the file's order.
    beams : numpy.ndarray, shape (n, 2) or (n, 3)
        Their scanner inputs or unit beam directions.
    kind : {"inputs", "directions"}
        Which of the two the file gives.

    Raises
    ------
    FileFormatError
        No such columns, a row that is not numbers, a point given twice: named by point and line.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "beams.csv"
    >>> _ = p.write_text("point_id,ex,ey,ez\\n7,0,0,1\\n8,0,0.6,0.8\\n")
    >>> read_beams_csv(p)[0], read_beams_csv(p)[2]
    (['7', '8'], 'directions')
    """
    where = os.fspath(path)
    rows = csv.reader(io.StringIO(read_text(path, "beams file")))
    header = [h.strip().lower() for h in next(rows, [])]
    if "point_id" not in header:
        raise FileFormatError(f"{where}: the header lacks point_id (it has {','.join(header) or 'nothing'})")
    if all(c in header for c in ("ex", "ey", "ez")):
        cols, kind = ("ex", "ey", "ez"), "directions"
    elif all(c in header for c in ("vx", "vy")):
        cols, kind = ("vx", "vy"), "inputs"
    else:
        raise FileFormatError(f"{where}: the header needs vx,vy or ex,ey,ez beside point_id")
    idx = [header.index(c) for c in ("point_id", *cols)]
    ids, beams = [], []
    for lineno, row in enumerate(rows, start=2):
        if not row or not any(f.strip() for f in row):
            continue
        try:
            pid = row[idx[0]].strip()
            beam = [float(row[i]) for i in idx[1:]]
        except (IndexError, ValueError):
            raise FileFormatError(f"{where}: line {lineno} is not a point id and {len(cols)} numbers") from None
        if pid in ids:
            raise FileFormatError(f"{where}: point {pid} is given twice (line {lineno})")
        if not np.all(np.isfinite(beam)):
            raise FileFormatError(f"{where}: point {pid} has NaN or infinity (line {lineno})")
        ids.append(pid)
        beams.append(beam)
    if not ids:
        raise FileFormatError(f"{where}: no beams in the file")
    return ids, np.array(beams, dtype=float), kind


def _channel(s: dict) -> tuple[str, str]:
    return str(int(s.get("rsp_node", 0))), str(s.get("rsp_ent_name", "")).strip()


def _unit(sets: list, velocity_unit: str | None, where: str) -> tuple[str, str | None]:
    labels = {str(s.get("ordinate_axis_units_lab", "")).strip().lower() for s in sets} - {"", "none"}
    known = {_LABELS[lab] for lab in labels if lab in _LABELS}
    if velocity_unit is not None:
        if velocity_unit not in VELOCITY_UNITS:
            raise InputError(f"velocity_unit must be one of {', '.join(VELOCITY_UNITS)}; got {velocity_unit!r}")
        if known and known != {velocity_unit}:
            raise InputError(
                f"{where}: the records say their unit is {', '.join(sorted(known))}, not {velocity_unit}; "
                "leave the unit out to take the file's"
            )
        return velocity_unit, None
    if len(known) > 1:
        raise FileFormatError(f"{where}: the records have different velocity units ({', '.join(sorted(known))})")
    if known:
        return known.pop(), None
    return "mm/s", f"{where} states no velocity unit; mm/s was assumed (give the unit to say otherwise)"


def read_readings_uff(
    path: str | os.PathLike,
    *,
    beams: str | os.PathLike | None = None,
    reference: str | None = None,
    frequencies_hz: ArrayLike | None = None,
    sine_hz: float | None = None,
    segment: int | None = None,
    velocity_unit: str | None = None,
) -> ImportedReadings:
    """Read one placement's readings from the 58 records of a UFF file.

    Parameters
    ----------
    path : str or path-like
        The UFF file.
    beams : str or path-like, optional
        A CSV with each point's beam (``point_id,vx,vy`` or ``point_id,ex,ey,ez``). Default: the
        +Z axis of each response node's displacement coordinate system in the file.
    reference : str, optional
        The reference channel (response node number or entity name); needed for time series
        unless ``sine_hz`` is given, and then used for the phase.
    frequencies_hz : array_like, optional
        Time series: the lines at which H1 is estimated (each at its nearest bin).
    sine_hz : float, optional
        Time series of a steady sine at this frequency: its amplitude by a fit, instead of H1.
    segment : int, optional
        Time series with H1: samples per Welch segment (see :func:`~sldv_core.spectra.h1_spectrum`).
    velocity_unit : {"mm/s", "m/s", "in/s"}, optional
        Unit of the readings. Default: the records' ordinate unit label, or mm/s with a note
        saying so when they have none.

    Returns
    -------
    ImportedReadings
        The readings in mm/s, with the coherence of time series and how they were estimated.

    Raises
    ------
    FileFormatError
        No 58 records, records of a kind that has no phase, a point given twice, points with
        different lines, a response node without a beam: named by node.
    InputError
        Time series without ``frequencies_hz`` or ``sine_hz``, H1 without a reference, a
        reference channel not in the file.
    """
    where = os.fspath(path)
    sets, _ = read_uff_sets(path, {58, *_NODE_SETS}, purpose="reading UFF readings")
    records = [s for s in sets if s["type"] == 58]
    if not records:
        raise FileFormatError(f"{where}: no UFF dataset 58 (function at a nodal DOF) in the file")
    unit, unit_note = _unit(records, velocity_unit, where)
    scale = VELOCITY_UNITS[unit]
    is_ref = [reference is not None and reference in _channel(s) for s in records]
    if reference is not None and not any(is_ref):
        chans = sorted({c for s in records for c in _channel(s) if c})
        raise InputError(f"{where}: no reference channel {reference!r} (channels: {', '.join(chans[:10])})")
    times = [int(s.get("func_type", 0)) == _TIME for s in records]
    if any(times) and not all(t for t, r in zip(times, is_ref) if not r):
        raise FileFormatError(f"{where}: the file mixes time series and spectra; import them separately")
    ids, rows, cohs = [], [], []
    method = "spectra as recorded"
    last_ref = None
    freq = np.zeros(0)
    for s, ref_flag, is_time in zip(records, is_ref, times):
        if ref_flag:
            last_ref = s
            continue
        node = _channel(s)[0]
        if node in ids:
            raise FileFormatError(f"{where}: node {node} has more than one response record")
        data = np.asarray(s["data"])
        x = np.asarray(s["x"], dtype=float)
        if not is_time:
            if not np.iscomplexobj(data):
                raise FileFormatError(
                    f"{where}: the record of node {node} is real and not a time series (function type "
                    f"{int(s.get('func_type', 0))}): it has no phase, so it cannot be fused"
                )
            if rows and not np.array_equal(x, freq):
                raise FileFormatError(f"{where}: node {node}'s frequency lines differ from node {ids[0]}'s")
            freq = x
            rows.append(data.astype(complex) * scale)
            cohs.append(np.full(x.size, np.nan))
        else:
            rate = 1.0 / float(np.median(np.diff(x)))
            ref_data = None if last_ref is None else np.asarray(last_ref["data"], dtype=float)
            if sine_hz is not None:
                est = sine_spectrum(data.real * scale, sample_rate_hz=rate, frequency_hz=sine_hz, reference=ref_data)
            else:
                if frequencies_hz is None:
                    raise InputError(
                        f"{where}: time series need the lines to estimate (frequencies) or a sine's frequency"
                    )
                if ref_data is None:
                    raise InputError(f"{where}: H1 of node {node} needs a reference channel recorded before it")
                est = h1_spectrum(
                    data.real * scale, ref_data, sample_rate_hz=rate, frequencies_hz=frequencies_hz, segment=segment
                )
            if rows and not np.array_equal(est.frequency_hz, freq):
                raise FileFormatError(f"{where}: node {node}'s lines differ from node {ids[0]}'s")
            freq = est.frequency_hz
            rows.append(est.values)
            cohs.append(est.coherence)
            method = est.describe()
        ids.append(node)
    if not ids:
        raise FileFormatError(f"{where}: only the reference channel's records; no responses")
    beam_ids, beam, kind = _beams(where, beams, sets, ids)
    missing = [p for p in ids if p not in beam_ids]
    if missing:
        raise FileFormatError(
            f"{where}: no beam for node{'s' if len(missing) > 1 else ''} {', '.join(missing[:5])}"
            + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        )
    order = [beam_ids.index(p) for p in ids]
    b = beam[order]
    readings = ImportedReadings.from_arrays(
        ids,
        freq,
        np.array(rows),
        inputs=b if kind == "inputs" else None,
        directions=b if kind == "directions" else None,
        source=f"{where} (UFF 58, {method})",
    )
    notes = (unit_note,) if unit_note else ()
    coherence = np.array(cohs) if any(times) else None
    return ImportedReadings(
        readings.point_ids,
        readings.frequency_hz,
        readings.values,
        readings.inputs,
        readings.directions,
        f"{where} (UFF 58, {method}, {unit})",
        coherence=coherence,
        notes=notes,
    )


def _beams(where: str, beams, sets: list, ids: list) -> tuple[list, np.ndarray, str]:
    if beams is not None:
        return read_beams_csv(beams)
    frames = node_frames([s for s in sets if s["type"] in _NODE_SETS], where)
    if frames is None:
        raise FileFormatError(
            f"{where}: no beams: give a CSV of them (point_id,ex,ey,ez or point_id,vx,vy), or nodes (2411) "
            "whose displacement coordinate systems (2420) have +Z along the beam"
        )
    nums = np.array([int(p) for p in ids], dtype=np.int64)
    bases, known = frames.bases(nums)
    if not known.all():
        raise FileFormatError(f"{where}: response node {ids[int(np.argmin(known))]} is not among the file's nodes")
    return list(ids), bases[:, :, 2], "directions"
