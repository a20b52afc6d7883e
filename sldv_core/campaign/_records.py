"""Records of a campaign: head placements and measurements, their validation and JSON form.

Split from :mod:`sldv_core.campaign` (which re-exports :class:`Placement` and
:class:`Measurement`); the file layer is :mod:`sldv_core.campaign._store`.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import FileFormatError, InputError
from ..fusion import line_of_sight
from ..pose import Pose, PoseResult, Scanner, TargetSet
from . import _store as store

__all__ = ["Placement", "Measurement", "now_utc", "check_json", "split_pose"]


def now_utc() -> str:
    """The current time, ISO 8601 in UTC to the microsecond (a record's ``time_utc``)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


def check_json(obj, name: str):
    """``obj`` itself if JSON can store it, else InputError naming ``name``."""
    store.check_json_doc(obj, name)
    return obj


@dataclass
class Placement:
    """One head placement: the instrument, its registration and its pose.

    Made by :meth:`~sldv_core.campaign.Campaign.add_placement`; its fields are its attributes.

    Parameters
    ----------
    placement_id : str
        Its id in the campaign.
    scanner : Scanner
        The head's scanner model.
    targets : TargetSet or None
        Registration targets (structure points, mm, and the inputs that hit them).
    pose : Pose or None
        Estimated pose (head to structure) with its 6x6 covariance.
    diagnostics : dict
        ``PoseResult.to_dict()`` plus ``input_sigma``, ``condition_number`` and ``std``.
    true_pose : Pose or None
        Known true pose (simulations only).
    ldv_sign : int
        +1 when the LDV reads motion toward the head as positive (docs/models.md section 4), else -1.
    meta : dict
        Free JSON-serialisable data.
    """

    placement_id: str
    scanner: Scanner
    targets: TargetSet | None = None
    pose: Pose | None = None
    diagnostics: dict = field(default_factory=dict)
    true_pose: Pose | None = None
    ldv_sign: int = 1
    meta: dict = field(default_factory=dict)

    def reading_direction(self, inputs: ArrayLike) -> np.ndarray:
        """Give the direction along which this head's LDV reads at given scanner inputs.

        ``ldv_sign * e``, ``e`` the line of sight toward the head from the estimated pose
        (:func:`~sldv_core.fusion.line_of_sight`), so that a reading is this direction dotted
        with the velocity, as fusion models it.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            Scanner inputs of the measurements.

        Returns
        -------
        ndarray, shape (n, 3)
            Unit vectors in the structure frame.

        Raises
        ------
        InputError
            The placement has no pose.

        Examples
        --------
        >>> from scipy.spatial.transform import Rotation
        >>> from sldv_core.pose import Pose, Scanner
        >>> pl = Placement("P1", Scanner.from_preset("zeng-1996"), pose=Pose(Rotation.identity(), [0, 0, -1000.0]))
        >>> pl.reading_direction([[0.0, 0.0]]).tolist()  # toward the head, at -z
        [[-0.0, -0.0, -1.0]]
        """
        if self.pose is None:
            raise InputError(f"placement {self.placement_id!r} has no estimated pose; register it first")
        return self.ldv_sign * line_of_sight(self.scanner, self.pose, inputs)

    def to_doc(self) -> dict:
        """Give the placement as the JSON document a campaign file stores.

        Returns
        -------
        dict
            JSON-serialisable; :meth:`from_doc` reads it back.
        """
        t = self.targets
        return {
            "placement_id": self.placement_id,
            "scanner": self.scanner.to_dict(),
            "targets": None
            if t is None
            else {
                "names": list(t.names),
                "points": np.asarray(t.points).tolist(),
                "inputs": np.asarray(t.inputs).tolist(),
                "initial_ranges": None if t.initial_ranges is None else np.asarray(t.initial_ranges).tolist(),
            },
            "pose": _pose_doc(self.pose),
            "diagnostics": self.diagnostics,
            "true_pose": _pose_doc(self.true_pose),
            "ldv_sign": self.ldv_sign,
            "meta": self.meta,
        }

    @classmethod
    def from_doc(cls, d: dict, source: str) -> Placement:
        """Read a placement from the document :meth:`to_doc` gave.

        Parameters
        ----------
        d : dict
            The stored document.
        source : str
            The file it came from (named in errors).

        Returns
        -------
        Placement
            The placement.

        Raises
        ------
        FileFormatError
            The document is malformed.
        """
        try:
            t = d["targets"]
            targets = (
                None
                if t is None
                else TargetSet(
                    names=list(t["names"]),
                    points=np.array(t["points"], dtype=float),
                    inputs=np.array(t["inputs"], dtype=float),
                    initial_ranges=None if t["initial_ranges"] is None else np.array(t["initial_ranges"], dtype=float),
                )
            )
            return cls(
                placement_id=d["placement_id"],
                scanner=Scanner.from_dict(d["scanner"], source=source),
                targets=targets,
                pose=_pose_from(d["pose"]),
                diagnostics=d["diagnostics"],
                true_pose=_pose_from(d["true_pose"]),
                ldv_sign=int(d["ldv_sign"]),
                meta=d["meta"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, FileFormatError):
                raise
            raise FileFormatError(f"{source}: damaged campaign file: placement record is malformed ({exc!r})") from None


def _pose_doc(p: Pose | None):
    if p is None:
        return None
    return {
        "quaternion_xyzw": p.rotation.as_quat().tolist(),
        "translation_mm": p.translation.tolist(),
        "covariance": None if p.covariance is None else p.covariance.tolist(),
    }


def _pose_from(d) -> Pose | None:
    if d is None:
        return None
    cov = d["covariance"]
    return Pose(
        Rotation.from_quat(d["quaternion_xyzw"]),
        np.array(d["translation_mm"], dtype=float),
        None if cov is None else np.array(cov, dtype=float),
    )


@dataclass
class Measurement:
    """One LDV record: a placement looking at a point.

    Made by :meth:`~sldv_core.campaign.Campaign.append_measurement` (and read back by
    :meth:`~sldv_core.campaign.Campaign.measurement`); its fields are its attributes.

    Parameters
    ----------
    placement_id, point_id : str
        The placement that measured and the point it measured.
    value : ndarray
        Complex amplitude per frequency line (mm/s), or a real time series (mm/s).
    frequency_hz : ndarray or None
        Frequency axis of a spectrum (same length as ``value``); read-only, one
        array shared by all the measurements on the same axis.
    sample_rate_hz : float or None
        Sample rate of a time series.
    reference : ndarray or None
        The reference channel (e.g. excitation), same shape as ``value``.
    inputs : ndarray, shape (2,), or None
        Scanner inputs the beam was at.
    meta : dict
        Free JSON-serialisable data.
    time_utc : str
        When it was appended (ISO 8601).
    """

    placement_id: str
    point_id: str
    value: np.ndarray
    frequency_hz: np.ndarray | None = None
    sample_rate_hz: float | None = None
    reference: np.ndarray | None = None
    inputs: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    time_utc: str = ""

    @property
    def kind(self) -> str:
        """``"spectrum"`` or ``"time"``."""
        return "spectrum" if self.frequency_hz is not None else "time"

    def to_doc(self) -> dict:
        """Give the JSON part of the stored record (sample rate, inputs, meta, time).

        Returns
        -------
        dict
            JSON-serialisable.
        """
        return {
            "sample_rate_hz": self.sample_rate_hz,
            "inputs": None if self.inputs is None else self.inputs.tolist(),
            "meta": self.meta,
            "time_utc": self.time_utc,
        }

    @classmethod
    def build(
        cls,
        pid: str,
        pt: str,
        value: np.ndarray,
        frequency_hz: np.ndarray | None = None,
        sample_rate_hz: float | None = None,
        reference: np.ndarray | None = None,
        inputs: np.ndarray | None = None,
        meta: dict | None = None,
    ) -> Measurement:
        """Build a checked measurement, stamped with the current time.

        Parameters
        ----------
        pid, pt : str
            The placement and the point.
        value : array_like
            Complex amplitudes per line (give ``frequency_hz``) or a real time series.
        frequency_hz : array_like, optional
            The frequency axis, as long as ``value``.
        sample_rate_hz : float, optional
            The sample rate of a time series.
        reference : array_like, optional
            The reference channel, the shape of ``value``.
        inputs : (float, float), optional
            The scanner inputs.
        meta : dict, optional
            Free JSON-serialisable data.

        Returns
        -------
        Measurement
            Its arrays converted and checked.

        Raises
        ------
        InputError
            A malformed value, axis, reference or inputs (the message names which).
        """
        what = f"measurement of point {pt!r} from placement {pid!r}"
        try:
            val = np.atleast_1d(np.array(value))
        except (TypeError, ValueError) as exc:
            raise InputError(f"{what}: value must be numeric ({exc})") from None
        if val.ndim != 1 or val.dtype.kind not in "fc" and val.dtype.kind not in "iu":
            raise InputError(f"{what}: value must be a 1-D numeric array; got shape {val.shape}, dtype {val.dtype}")
        val = val.astype(complex if val.dtype.kind == "c" else float)
        if not np.all(np.isfinite(val)):
            raise InputError(f"{what}: value contains NaN or infinity")
        if (frequency_hz is None) == (sample_rate_hz is None):
            raise InputError(f"{what}: give exactly one of frequency_hz (a spectrum) or sample_rate_hz (a time series)")
        freq = None
        if frequency_hz is not None:
            freq = v.as_array(np.array(np.atleast_1d(frequency_hz), dtype=float), "frequency_hz")  # a copy
            if freq.shape != val.shape:
                raise InputError(f"{what}: frequency_hz has shape {freq.shape}, value has {val.shape}")
        else:
            sample_rate_hz = v.positive(sample_rate_hz, "sample_rate_hz")
            if val.dtype.kind == "c":
                raise InputError(f"{what}: a time series must be real; complex amplitudes need frequency_hz")
        ref = None
        if reference is not None:
            ref = np.atleast_1d(np.array(reference))
            if ref.shape != val.shape or ref.dtype.kind not in "iufc":
                raise InputError(f"{what}: reference must be numeric with the shape of value {val.shape}")
            ref = ref.astype(complex if ref.dtype.kind == "c" else float)
        inp = None
        if inputs is not None:
            inp = v.as_array(inputs, "inputs").reshape(-1)
            if inp.shape != (2,):
                raise InputError(f"{what}: inputs must be two numbers (X, Y)")
        return cls(pid, pt, val, freq, sample_rate_hz, ref, inp, check_json(dict(meta or {}), "meta"), now_utc())


def split_pose(pose):
    """(Pose or None, diagnostics dict) from a PoseResult, a Pose or None."""
    if pose is None:
        return None, {}
    if isinstance(pose, PoseResult):
        diag = pose.to_dict()
        diag.update(
            input_sigma=None if pose.input_sigma is None else float(pose.input_sigma),
            condition_number=float(pose.condition_number),
            std=None if pose.std is None else pose.std.tolist(),
        )
        return pose.pose, check_json(diag, "pose diagnostics")
    if isinstance(pose, Pose):
        return pose, {}
    raise InputError(f"pose must be a PoseResult or a Pose; got {type(pose).__name__}")
