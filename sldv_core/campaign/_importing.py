"""Import another instrument's readings of one placement into a campaign, in one transaction.

Readings that carry scanner inputs join a placement with a scanner model, like a scan's.
Readings that carry beam directions need no scanner model: the head sits where the
beams through the known points meet (:func:`~sldv_core.pose.meet_beams`), and the
placement is stored with an ideal scanner whose inputs are the beam's two angles from
one point (Zeng's parametrisation with no mirror separation). Its inputs reproduce each
recorded direction exactly, so that the fusion, the viewers and the exports treat the
placement like a scanned one. The scatter of the beams about their meeting point
becomes the head's rotation uncertainty: a beam that misses the head by ``m`` mm at a
range of ``L`` mm is off by ``m / L`` rad, which the fusion turns into the uncertainty of
each line of sight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from ..exceptions import InputError
from ..pose import DEFAULT_MAX_MISS_MM, BeamMeeting, Pose, Scanner, meet_beams
from ..validation import check_id
from ._readings_csv import ImportedReadings

if TYPE_CHECKING:  # only for the annotations: _campaign imports this module
    from ._campaign import Campaign

__all__ = [
    "ImportSummary",
    "import_readings",
    "beam_scanner",
    "BEAM_SCANNER_NAME",
    "readings_source",
    "coherence_summary",
]

#: Name of the ideal scanner that placements imported with beam directions carry.
BEAM_SCANNER_NAME = "beam directions (imported, no scanner model)"
#: Readings whose coherence with the reference falls below this at any line are named.
LOW_COHERENCE = 0.8
_SHOWN = 5


def beam_scanner() -> Scanner:
    """The ideal scanner of a placement imported with beam directions: inputs are its two beam angles.

    Returns
    -------
    Scanner
        Zeng's parametrisation (inputs are beam angles in degrees) with no mirror
        separation, so every beam leaves from the head's origin, and limits of +-90 deg.

    Examples
    --------
    >>> sc = beam_scanner()
    >>> sc.separation_mm, sc.input_unit
    (0.0, 'deg')
    """
    return Scanner.from_preset(
        "zeng-1996", separation_mm=0.0, input_limits=((-90.0, 90.0), (-90.0, 90.0)), name=BEAM_SCANNER_NAME
    )


@dataclass(frozen=True)
class ImportSummary:
    """What an import stored, and what it rests on.

    Parameters
    ----------
    placement_id : str
        The placement the readings joined.
    n_points : int
        Readings stored (one per point).
    n_lines : int
        Frequency lines per reading.
    created : bool
        Whether the import created the placement.
    source : str
        Where the readings came from.
    meeting : BeamMeeting or None
        With beam directions: where the beams meet, which is the placement's position.
    notes : tuple of str
        Assumptions and refusals to show beside the result (refused rows, a resampled axis).
    """

    placement_id: str
    n_points: int
    n_lines: int
    created: bool
    source: str
    meeting: BeamMeeting | None
    notes: tuple = ()

    def describe(self) -> str:
        """One line per fact, as ``sldv campaign import`` prints them.

        Returns
        -------
        str
            Lines joined by newlines.
        """
        out = [
            f"imported {self.n_points} readings x {self.n_lines} lines into placement {self.placement_id}"
            + (" (new)" if self.created else "")
            + f" from {self.source}"
        ]
        if self.meeting is not None:
            out.append(self.meeting.summary())
        out.extend(f"note: {n}" for n in self.notes)
        return "\n".join(out)


def readings_source(campaign: Campaign, placement_id: str) -> str:
    """Where a placement's readings came from when they were imported, else "" (scanned by sldv).

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    placement_id : str
        One of its placements.

    Returns
    -------
    str
        The source the import recorded (file, format, estimator, unit), or "".

    Examples
    --------
    >>> import numpy as np
    >>> from sldv_core.campaign import Campaign, ImportedReadings
    >>> c = Campaign(point_ids=["a", "b"], points=[[0.0, 0, 0], [100, 0, 0]])
    >>> e = np.array([[50.0, 50, 100], [-50, 50, 100]]) / np.sqrt(15000)  # both toward (50, 50, 100)
    >>> _ = c.import_measurements("H", ImportedReadings.from_arrays(["a", "b"], [45.0], [[1.0], [2.0]], directions=e))
    >>> readings_source(c, "H")
    'arrays (mm/s)'
    """
    done = sorted(campaign.measured_points(placement_id))
    if not done:
        return ""
    return str(campaign.measurement(placement_id, done[0]).meta.get("source", ""))


def coherence_summary(campaign: Campaign, placement_id: str) -> str:
    """The coherence of a placement's imported readings with their reference, in one line ("" when none).

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    placement_id : str
        One of its placements.

    Returns
    -------
    str
        ``"coherence with the reference: median 0.987, lowest 0.912"``, naming the points below
        :data:`LOW_COHERENCE`; "" for readings that carry no coherence (spectra, scans).
    """
    done = sorted(campaign.measured_points(placement_id))
    if not done or "coherence" not in campaign.measurement(placement_id, done[0]).meta:
        return ""
    ids, rows = [], []
    for p in done:
        ids.append(p)
        rows.append([np.nan if x is None else x for x in campaign.measurement(placement_id, p).meta["coherence"]])
    return _coherence_line(ids, np.array(rows, dtype=float))


def _coherence_line(ids: list, coh: np.ndarray) -> str:
    worst = np.nanmin(coh, axis=1)
    low = [p for p, c in zip(ids, worst) if c < LOW_COHERENCE]
    return f"coherence with the reference: median {np.nanmedian(coh):.3f}, lowest {np.nanmin(coh):.3f}" + (
        f"; below {LOW_COHERENCE}: point{'s' if len(low) > 1 else ''} {_named(low)}" if low else ""
    )


def _axis_of_others(campaign: Campaign, placement_id: str) -> tuple[str, np.ndarray] | None:
    for pid in campaign.placements:
        if pid == placement_id:
            continue
        done = sorted(campaign.measured_points(pid))
        if done:
            m = campaign.measurement(pid, done[0])
            if m.frequency_hz is not None:
                return pid, m.frequency_hz
    return None


def _resampled(readings: ImportedReadings, axis: np.ndarray) -> np.ndarray:
    f = readings.frequency_hz
    if axis[0] < f[0] or axis[-1] > f[-1]:
        raise InputError(
            f"cannot resample {f[0]:g}-{f[-1]:g} Hz onto {axis[0]:g}-{axis[-1]:g} Hz: it would extrapolate"
        )
    re = np.array([np.interp(axis, f, row.real) for row in readings.values])
    im = np.array([np.interp(axis, f, row.imag) for row in readings.values])
    return re + 1j * im


def _turn_onto_z(u: np.ndarray) -> Rotation:
    """The rotation that turns direction ``u`` onto +z (scipy's align_vectors warns for one pair)."""
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s, c = np.linalg.norm(axis), float(u @ z)
    if s < 1e-12:
        return Rotation.identity() if c > 0 else Rotation.from_rotvec([np.pi, 0.0, 0.0])
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c))


def _named(ids: list) -> str:
    return ", ".join(ids[:_SHOWN]) + (f" and {len(ids) - _SHOWN} more" if len(ids) > _SHOWN else "")


def _check_side(campaign, ids: list, directions: np.ndarray) -> None:
    normals = campaign.normals
    if normals is None:
        return
    index = {p: i for i, p in enumerate(campaign.point_ids)}
    n = normals[[index[p] for p in ids]]
    dots = np.einsum("ij,ij->i", n, directions)
    side = 1.0 if np.count_nonzero(dots > 0) >= np.count_nonzero(dots < 0) else -1.0
    # A head sees one side of the surface: a beam arriving from the other side was recorded
    # with its sign flipped, or against another point.
    away = [p for p, d in zip(ids, dots) if d * side < 0]
    if away:
        raise InputError(
            f"beam direction of point{'s' if len(away) > 1 else ''} {_named(away)} point{'' if len(away) > 1 else 's'} "
            "away from the side of the surface the head is on (the other beams reach it from the other side)"
        )


def import_readings(
    campaign: Campaign,
    placement_id: str,
    readings: ImportedReadings,
    *,
    scanner: Scanner | None = None,
    resample: bool = False,
    max_miss_mm: float | None = DEFAULT_MAX_MISS_MM,
    replace: bool = False,
) -> ImportSummary:
    """Append one placement's imported readings to a campaign in one transaction.

    Parameters
    ----------
    campaign : Campaign
        Where to store them (open for writing).
    placement_id : str
        The placement that measured; created when it does not exist yet.
    readings : ImportedReadings
        From :func:`~sldv_core.campaign.read_readings_csv` or :meth:`ImportedReadings.from_arrays`.
    scanner : Scanner, optional
        The scanner model of a placement that the import creates from scanner inputs
        (then registered with ``campaign add-placement`` targets, or by ``set_pose``).
    resample : bool, default False
        Interpolate the readings onto the frequency axis of the campaign's other placements
        when it differs, instead of refusing them.
    max_miss_mm : float or None, default 5.0
        With beam directions: beams that miss the head by more than this are named, and the
        import is refused (None accepts any miss).
    replace : bool, default False
        Overwrite readings this placement already has for these points.

    Returns
    -------
    ImportSummary
        What was stored and what it rests on.

    Raises
    ------
    InputError
        A point the campaign does not have, a frequency axis that differs from the other
        placements', beam directions from the wrong side of the surface or that miss the
        head, inputs for a new placement without a scanner: each named by id. Nothing is
        stored.
    """
    pid = str(placement_id)
    if pid not in campaign.placements:
        pid = check_id(pid)  # a new placement's id, checked before any work
    known = set(campaign.point_ids)
    unknown = [p for p in readings.point_ids if p not in known]
    if unknown:
        raise InputError(
            f"the campaign has no point{'s' if len(unknown) > 1 else ''} {_named(unknown)} "
            f"({len(unknown)} of {len(readings.point_ids)} in {readings.source}); add them with the geometry first"
        )
    values = readings.values
    notes = list(readings.notes)
    coh = readings.coherence
    other = _axis_of_others(campaign, pid)
    if other is not None and not np.array_equal(other[1], readings.frequency_hz):
        o_pid, axis = other
        if not resample:
            f = readings.frequency_hz
            raise InputError(
                f"the readings' frequency lines ({len(f)}, {f[0]:g}-{f[-1]:g} Hz) differ from placement {o_pid}'s "
                f"({len(axis)}, {axis[0]:g}-{axis[-1]:g} Hz); resample them onto it when asked (--resample)"
            )
        values = _resampled(readings, axis)
        if coh is not None:
            coh = np.array([np.interp(axis, readings.frequency_hz, row) for row in coh])
        notes.append(f"resampled from {len(readings.frequency_hz)} lines onto placement {o_pid}'s {len(axis)}")
    freq = other[1] if other is not None and resample else readings.frequency_hz
    if coh is not None and np.isfinite(coh).any():
        notes.append(_coherence_line(readings.point_ids, coh))
    if readings.refused:
        notes.append(readings.describe_refused())
    exists = pid in campaign.placements
    meeting = None
    if readings.directions is not None:
        e = readings.directions
        _check_side(campaign, readings.point_ids, e)
        index = {p: i for i, p in enumerate(campaign.point_ids)}
        pts = campaign.points[[index[p] for p in readings.point_ids]]
        meeting = meet_beams(pts, e, point_ids=readings.point_ids, max_miss_mm=max_miss_mm)
        if meeting.over_tolerance:
            raise InputError(meeting.summary())
        if exists and campaign.placements[pid].scanner.name != BEAM_SCANNER_NAME:
            raise InputError(
                f"placement {pid} has a scanner model; readings with beam directions need a placement of their own"
            )
        u = -e  # the scanner's beam runs from the head to the point
        rot = _turn_onto_z(u.mean(axis=0))  # the head's z axis toward the points, so the angles stay small
        inputs, _ = beam_scanner().inverse(rot.apply(u))
        rng = np.median(meeting.ranges_mm)
        cov = np.zeros((6, 6))
        cov[:3, :3] = np.eye(3) * (meeting.sigma_mm / rng) ** 2
        cov[3:, 3:] = meeting.covariance
        pose = Pose(rot.inv(), meeting.position, cov)
    else:
        inputs = readings.inputs
        pose = None
        if not exists and scanner is None:
            raise InputError(
                f"placement {pid} does not exist; readings with scanner inputs join a placement registered first "
                f"(sldv campaign add-placement RUN.sldv --id {pid} --targets ...), which gives its scanner and pose"
            )
    created = not exists
    if created:
        campaign.add_placement(
            beam_scanner() if meeting is not None else scanner,
            pose=pose,
            placement_id=pid,
            meta={"source": readings.source},
        )
    elif meeting is not None:
        campaign.set_pose(pid, pose)
    meta = {"source": readings.source, "import": "directions" if meeting is not None else "inputs"}
    row_meta = None
    if coh is not None:  # each reading keeps its coherence with the reference, line by line
        row_meta = [{"coherence": [None if not np.isfinite(x) else round(float(x), 6) for x in row]} for row in coh]
    campaign.append_measurements(
        pid, readings.point_ids, values, frequency_hz=freq, inputs=inputs, meta=meta, replace=replace, row_meta=row_meta
    )
    return ImportSummary(pid, len(readings.point_ids), len(freq), created, readings.source, meeting, tuple(notes))
