"""The two-mirror scanner model: inputs (volts or degrees) to rays and back.

Frames and formulas are those of docs/models.md, section 1.
A :class:`Scanner` is immutable; :meth:`Scanner.replace` gives a modified copy,
which is how self-calibration reports its result.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..atomic import atomic_write_text
from ..exceptions import FileFormatError, InputError, InputOutOfRangeError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = ["Scanner", "PRESETS"]

#: Defaults of the two published parametrisations.
PRESETS: dict[str, dict] = {
    "zeng-1996": dict(
        separation_mm=46.0,
        input_unit="deg",
        gain=(1.0, 1.0),
        input_limits=((-25.0, 25.0), (-25.0, 25.0)),
        description="Zeng, Wicks & Mitchell 1996: inputs are beam angles phi_x, phi_y in degrees",
    ),
    "chen-zhu-2016": dict(
        separation_mm=34.5,
        input_unit="V",
        gain=(1.0, 1.0),
        input_limits=((-10.0, 10.0), (-10.0, 10.0)),
        description="Chen & Zhu 2016: inputs are mirror voltages, 1 deg/V mechanical, beam turns twice",
    ),
}

_FORMAT = "sldv-scanner"
_VERSION = 1
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Scanner:
    """A two-mirror scanning head with per-axis linear voltage calibration.

    Parameters
    ----------
    preset : {"zeng-1996", "chen-zhu-2016"}
        Which parametrisation (frame and angle convention, docs/models.md section 1) to use.
    separation_mm : float
        Mirror separation (``dl`` or ``d``) in mm.
    offset_deg, gain_deg_per_unit : (float, float)
        Calibration ``angle = offset + gain * input`` per axis (X, Y). For
        ``zeng-1996`` the angle is the beam angle; for ``chen-zhu-2016`` it is
        the mechanical mirror angle (the beam turns by twice that).
    input_limits : ((float, float), (float, float))
        Allowed input range per axis, in ``input_unit``.
    input_unit : str
        Unit of the inputs ("V" or "deg"), used in messages and outputs.
    name : str
        Free text identifying the instrument.

    Notes
    -----
    Arrays of points are (n, 3) in mm and arrays of inputs (n, 2) in ``input_unit``, as in
    :class:`scipy.spatial.transform.Rotation`: one row per point, and a single point of shape
    (3,) or (2,) is taken as one row.

    Examples
    --------
    >>> import numpy as np
    >>> sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    >>> origins, directions = sc.rays([[0.0, 0.0]])
    >>> directions.round(6).tolist()
    [[-1.0, -0.0, 0.0]]
    >>> inputs, ranges = sc.inverse(origins + 1500.0 * directions)
    >>> bool(np.allclose(inputs, 0.0)), float(ranges[0])
    (True, 1500.0)
    """

    preset: str
    separation_mm: float
    offset_deg: tuple[float, float] = (0.0, 0.0)
    gain_deg_per_unit: tuple[float, float] = (1.0, 1.0)
    input_limits: tuple[tuple[float, float], tuple[float, float]] = ((-10.0, 10.0), (-10.0, 10.0))
    input_unit: str = "V"
    name: str = ""

    def __post_init__(self) -> None:
        v.choice(self.preset, "scanner preset", tuple(PRESETS))
        object.__setattr__(self, "separation_mm", v.non_negative(self.separation_mm, "separation_mm"))
        off = tuple(float(x) for x in self.offset_deg)
        gain = tuple(float(x) for x in self.gain_deg_per_unit)
        if len(off) != 2 or len(gain) != 2 or not all(map(math.isfinite, off + gain)):
            raise InputError("offset_deg and gain_deg_per_unit need two finite numbers each (X, Y)")
        if any(g == 0 for g in gain):
            raise InputError(f"gain_deg_per_unit must be non-zero on both axes; got {gain}")
        lim = tuple(tuple(float(x) for x in axis) for axis in self.input_limits)
        if len(lim) != 2 or any(len(a) != 2 or not a[0] < a[1] for a in lim):
            raise InputError(f"input_limits must be ((xmin, xmax), (ymin, ymax)) with min < max; got {lim}")
        object.__setattr__(self, "offset_deg", off)
        object.__setattr__(self, "gain_deg_per_unit", gain)
        object.__setattr__(self, "input_limits", lim)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_preset(cls, preset: str, **overrides: Any) -> Scanner:
        """Make a scanner with a preset's defaults, any field overridden by keyword.

        Parameters
        ----------
        preset : {"zeng-1996", "chen-zhu-2016"}
            The parametrisation whose defaults (separation, input unit, gains, limits) to take.
        **overrides
            Fields of :class:`Scanner` to set instead (``separation_mm=34.0``...); a None value
            keeps the preset's.

        Returns
        -------
        Scanner
            The scanner.

        Examples
        --------
        >>> Scanner.from_preset("zeng-1996", separation_mm=50.0).input_limits
        ((-25.0, 25.0), (-25.0, 25.0))
        """
        v.choice(preset, "scanner preset", tuple(PRESETS))
        d = PRESETS[preset]
        fields = dict(
            preset=preset,
            separation_mm=d["separation_mm"],
            input_unit=d["input_unit"],
            gain_deg_per_unit=d["gain"],
            input_limits=d["input_limits"],
        )
        for key, value in overrides.items():
            if value is not None:
                fields[key] = value
        return cls(**fields)

    def replace(self, **changes: Any) -> Scanner:
        """Copy the scanner with some fields changed.

        Parameters
        ----------
        **changes
            Fields of :class:`Scanner` and their new values, checked as on construction.

        Returns
        -------
        Scanner
            The modified copy (this one is immutable).
        """
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ model
    def angles_deg(self, inputs: ArrayLike) -> np.ndarray:
        """Convert inputs to calibrated angles, ``offset + gain * input`` per axis.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            Scanner inputs (X, Y) in ``input_unit``.

        Returns
        -------
        ndarray, shape (n, 2)
            Angles in degrees: the beam angles for ``zeng-1996``, the mechanical mirror
            angles for ``chen-zhu-2016``.
        """
        x = np.asarray(inputs, dtype=float)
        return np.asarray(self.offset_deg) + np.asarray(self.gain_deg_per_unit) * x

    def rays(self, inputs: ArrayLike, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Trace the beams of inputs: ray origins and unit directions in the head frame.

        Parameters
        ----------
        inputs : array_like, shape (n, 2) or (2,)
            Scanner inputs (X, Y) in ``input_unit``.
        check : bool
            Check the inputs (finite, shape); ``False`` is :meth:`unchecked_rays`.

        Returns
        -------
        origins : ndarray, shape (n, 3)
            Where each beam leaves the last mirror, head frame, mm (it moves with the angles).
        directions : ndarray, shape (n, 3)
            Unit direction of each beam, head frame.

        Examples
        --------
        >>> sc = Scanner.from_preset("chen-zhu-2016")
        >>> sc.rays([0.0, 0.0])[1].round(12).tolist()
        [[-1.0, -0.0, 0.0]]
        """
        x = v.as_inputs(inputs) if check else np.asarray(inputs, dtype=float)
        return self.unchecked_rays(x)

    def unchecked_rays(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trace beams as :meth:`rays` does, without the input checks, for inner loops.

        Parameters
        ----------
        x : ndarray, shape (n, 2)
            Finite float scanner inputs in ``input_unit`` (not checked).

        Returns
        -------
        origins : ndarray, shape (n, 3)
            Beam origins, head frame, mm.
        directions : ndarray, shape (n, 3)
            Unit beam directions, head frame.
        """
        ang = self.angles_deg(x) * _DEG
        d = self.separation_mm
        if self.preset == "zeng-1996":
            tx, ty = ang[:, 1], -ang[:, 0]
            stx, ctx, sty, cty = np.sin(tx), np.cos(tx), np.sin(ty), np.cos(ty)
            origins = -d * np.stack([np.zeros_like(tx), stx, ctx], axis=1)
            directions = np.stack([sty, cty * stx, cty * ctx], axis=1)
        else:
            a2, b2 = 2.0 * ang[:, 0], 2.0 * ang[:, 1]
            ca, sa, cb, sb = np.cos(a2), np.sin(a2), np.cos(b2), np.sin(b2)
            origins = np.stack([np.zeros_like(a2), -d * np.tan(a2), np.zeros_like(a2)], axis=1)
            directions = np.stack([-ca * cb, -sa, ca * sb], axis=1)
        return origins, directions

    def points(self, inputs: ArrayLike, ranges_mm: ArrayLike) -> np.ndarray:
        """Find the head-frame points at given ranges along the beams of inputs.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            Scanner inputs (X, Y) in ``input_unit``.
        ranges_mm : float or array_like, shape (n,)
            Distance along each beam from its origin, mm.

        Returns
        -------
        ndarray, shape (n, 3)
            The points, head frame, mm.

        Examples
        --------
        >>> (Scanner.from_preset("zeng-1996").points([[0.0, 0.0]], 1000.0) + 0.0).tolist()  # beam from z = -46 mm
        [[0.0, 0.0, 954.0]]
        """
        x = v.as_inputs(inputs)
        r = np.broadcast_to(v.as_array(ranges_mm, "ranges_mm"), (len(x),))
        s, u = self.unchecked_rays(x)
        return s + r[:, None] * u

    def inverse(self, points_head: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Find the inputs that aim at head-frame points, and the range to each.

        Parameters
        ----------
        points_head : array_like, shape (n, 3)
            Points in the head frame, mm.

        Returns
        -------
        inputs : ndarray, shape (n, 2)
            Scanner inputs in ``input_unit`` (not checked against the limits;
            see :meth:`within_limits`).
        ranges_mm : ndarray, shape (n,)
            Distance from the ray origin to the point along the beam.
        """
        return self.unchecked_inverse(v.as_points(points_head, "points_head"))

    def _beam_angles(self, q: np.ndarray, separation: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self.separation_mm if separation is None else separation
        x, y, z = q[..., 0], q[..., 1], q[..., 2]
        if self.preset == "zeng-1996":
            rho = np.hypot(y, z)
            tx = np.arctan2(y, z)
            ty = np.arctan2(x, rho + d)
            ang_deg = np.stack([-ty, tx], axis=-1) / _DEG
            return ang_deg, np.hypot(x, rho + d), rho
        h = np.hypot(x, z)
        b2 = np.arctan2(z, -x)
        a2 = np.arctan2(-y, h + d)
        ang_deg = np.stack([a2, b2], axis=-1) / (2.0 * _DEG)
        # |P - P'| with P' = (0, -d tan 2a, 0): the beam's length from the Y mirror.
        rng = np.hypot(h, y + d * np.tan(a2))
        return ang_deg, rng, h

    def unchecked_inverse(self, q: np.ndarray, separation: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Find the inputs as :meth:`inverse` does, without the checks, for inner loops.

        Parameters
        ----------
        q : ndarray, shape (..., 3)
            Finite float head-frame points, mm (not checked).
        separation : float, optional
            Mirror separation to use instead of ``separation_mm``, mm (self-calibration varies it).

        Returns
        -------
        inputs : ndarray, shape (..., 2)
            Scanner inputs in ``input_unit``.
        ranges_mm : ndarray, shape (...)
            Distance from the ray origin to each point along its beam, mm.
        """
        ang_deg, rng, _ = self._beam_angles(q, separation)
        inputs = (ang_deg - np.asarray(self.offset_deg)) / np.asarray(self.gain_deg_per_unit)
        return inputs, rng

    def inverse_jacobian(self, points_head: ArrayLike) -> np.ndarray:
        """Differentiate the inputs that aim at head-frame points with respect to those points.

        Parameters
        ----------
        points_head : array_like, shape (n, 3)
            Points in the head frame, mm.

        Returns
        -------
        ndarray, shape (n, 2, 3)
            ``d input_i / d p_j`` per point, in ``input_unit`` per mm.
        """
        return self.unchecked_inverse_jacobian(v.as_points(points_head, "points_head"))

    def unchecked_inverse_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Differentiate as :meth:`inverse_jacobian` does, without the checks, for inner loops.

        Parameters
        ----------
        q : ndarray, shape (..., 3)
            Finite float head-frame points, mm (not checked).

        Returns
        -------
        ndarray, shape (..., 2, 3)
            ``d input_i / d q_j``, in ``input_unit`` per mm.
        """
        d = self.separation_mm
        x, y, z = q[..., 0], q[..., 1], q[..., 2]
        jac = np.empty(q.shape[:-1] + (2, 3))
        if self.preset == "zeng-1996":
            rho2 = y * y + z * z
            rho = np.sqrt(rho2)
            w = rho + d
            den = x * x + w * w
            # phi_x = -ty, phi_y = tx (degrees)
            jac[..., 0, 0] = -w / den
            jac[..., 0, 1] = x * y / (rho * den)
            jac[..., 0, 2] = x * z / (rho * den)
            jac[..., 1, 0] = 0.0
            jac[..., 1, 1] = z / rho2
            jac[..., 1, 2] = -y / rho2
            jac /= _DEG
        else:
            h2 = x * x + z * z
            h = np.sqrt(h2)
            m = h + d
            den = y * y + m * m
            jac[..., 0, 0] = y * x / (h * den)
            jac[..., 0, 1] = -m / den
            jac[..., 0, 2] = y * z / (h * den)
            jac[..., 1, 0] = z / h2
            jac[..., 1, 1] = 0.0
            jac[..., 1, 2] = -x / h2
            jac /= 2.0 * _DEG
        jac /= np.asarray(self.gain_deg_per_unit)[:, None]
        return jac

    def within_limits(self, inputs: ArrayLike) -> np.ndarray:
        """Test which inputs are inside the scanner's limits.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            Scanner inputs (X, Y) in ``input_unit``.

        Returns
        -------
        ndarray of bool, shape (n,)
            True where both axes are within ``input_limits`` (limits included).
        """
        x = np.asarray(inputs, dtype=float).reshape(-1, 2)
        lim = np.asarray(self.input_limits)
        return np.all((x >= lim[:, 0]) & (x <= lim[:, 1]), axis=1)

    def check_limits(self, inputs: ArrayLike, names: Sequence[str] | None = None) -> None:
        """Check that inputs are inside the scanner's limits.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            Scanner inputs (X, Y) in ``input_unit``.
        names : sequence of str, optional
            Target names, named in the error (else the row number).

        Raises
        ------
        InputOutOfRangeError
            Naming the first input outside the limits, and the limits.
        """
        ok = self.within_limits(inputs)
        if not ok.all():
            i = int(np.argmin(ok))
            label = f"target {names[i]!r}" if names is not None else f"row {i}"
            x = np.asarray(inputs, dtype=float).reshape(-1, 2)[i]
            raise InputOutOfRangeError(
                f"{label}: inputs ({x[0]:g}, {x[1]:g}) {self.input_unit} are outside the scanner's limits "
                f"X {self.input_limits[0]}, Y {self.input_limits[1]}"
            )

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """Give the scanner as the data of its TOML file (:meth:`to_toml`).

        Returns
        -------
        dict
            ``format``, ``version``, ``name``, ``preset``, ``separation_mm``, ``input_unit``, and
            per axis ``x`` / ``y`` its ``offset_deg``, ``gain_deg_per_unit`` and ``limits``.
        """
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "name": self.name,
            "preset": self.preset,
            "separation_mm": self.separation_mm,
            "input_unit": self.input_unit,
            "x": {
                "offset_deg": self.offset_deg[0],
                "gain_deg_per_unit": self.gain_deg_per_unit[0],
                "limits": list(self.input_limits[0]),
            },
            "y": {
                "offset_deg": self.offset_deg[1],
                "gain_deg_per_unit": self.gain_deg_per_unit[1],
                "limits": list(self.input_limits[1]),
            },
        }

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "scanner description") -> Scanner:
        """Make a scanner from the data of its file (:meth:`to_dict`); missing keys take the preset's.

        Parameters
        ----------
        data : dict
            The file's data; ``preset`` is required.
        source : str
            Where the data came from, named in errors.

        Returns
        -------
        Scanner
            The scanner.

        Raises
        ------
        FileFormatError
            Not an sldv scanner description, a newer version, or malformed values.
        """
        if data.get("format", _FORMAT) != _FORMAT:
            raise FileFormatError(f"{source}: not an sldv scanner file (format = {data.get('format')!r})")
        version = data.get("version", _VERSION)
        if not isinstance(version, int) or version > _VERSION:
            raise FileFormatError(
                f"{source}: scanner file version {version!r} is newer than this sldv understands ({_VERSION})"
            )
        if "preset" not in data:
            raise FileFormatError(f"{source}: missing required key 'preset'")
        try:
            base = Scanner.from_preset(data["preset"])
            axes = [data.get("x", {}), data.get("y", {})]
            return cls(
                preset=data["preset"],
                separation_mm=data.get("separation_mm", base.separation_mm),
                offset_deg=tuple(a.get("offset_deg", 0.0) for a in axes),
                gain_deg_per_unit=tuple(a.get("gain_deg_per_unit", g) for a, g in zip(axes, base.gain_deg_per_unit)),
                input_limits=tuple(tuple(a.get("limits", lim)) for a, lim in zip(axes, base.input_limits)),
                input_unit=data.get("input_unit", base.input_unit),
                name=str(data.get("name", "")),
            )
        except InputError as exc:
            raise FileFormatError(f"{source}: {exc}") from None
        except (TypeError, AttributeError, ValueError) as exc:
            raise FileFormatError(f"{source}: malformed scanner description ({exc})") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> Scanner:
        """Read a scanner TOML file (as :meth:`save` writes).

        Parameters
        ----------
        path : str or PathLike
            The scanner file.

        Returns
        -------
        Scanner
            The scanner it describes.

        Raises
        ------
        FileFormatError
            Not readable, not TOML, or not a valid scanner description (naming the file).
        """
        p = Path(path)
        text = v.read_text(p, "scanner file")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise FileFormatError(f"{p}: not valid TOML ({exc})") from None
        return cls.from_dict(data, source=str(p))

    def to_toml(self) -> str:
        """Give the scanner as the TOML text of its file.

        Returns
        -------
        str
            The TOML document, with an ``[x]`` and a ``[y]`` table per axis.

        Examples
        --------
        >>> sc = Scanner.from_preset("chen-zhu-2016", name="head 1")
        >>> Scanner.from_dict(tomllib.loads(sc.to_toml())) == sc
        True
        """
        d = self.to_dict()
        lines = ["# sldv scanner description", f'format = "{_FORMAT}"', f"version = {_VERSION}"]
        lines += [
            f"name = {_toml_str(d['name'])}",
            f"preset = {_toml_str(d['preset'])}",
            f"separation_mm = {d['separation_mm']!r}",
            f"input_unit = {_toml_str(d['input_unit'])}",
        ]
        for axis in ("x", "y"):
            a = d[axis]
            lines += [
                "",
                f"[{axis}]",
                f"offset_deg = {a['offset_deg']!r}",
                f"gain_deg_per_unit = {a['gain_deg_per_unit']!r}",
                f"limits = [{a['limits'][0]!r}, {a['limits'][1]!r}]",
            ]
        return "\n".join(lines) + "\n"

    def save(self, path: str | os.PathLike) -> None:
        """Write the scanner as TOML (:meth:`to_toml`), atomically.

        Parameters
        ----------
        path : str or PathLike
            The file to write (replaced whole, or not at all).
        """

        atomic_write_text(Path(path), self.to_toml())


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
