"""``ScannerController``: the synchronous client of the scanner/LDV controller.

It reads snapshots of the mapped quantities in as few requests as the map
allows, aims the mirrors (write both commands, then wait for the settled bit
and for the feedback to match the command), and reads demodulated
measurements (waiting for the sequence counter to advance, so a stale reading
is never taken for a new one). Timeouts, retries with backoff and reconnects
are done by :class:`~sldv_core.modbus.transport.ModbusTransport`.
"""

from __future__ import annotations

import cmath
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

from ..exceptions import ControllerTimeout, InputError
from .codec import decode_block, encode_value, out_of_range
from .errors import MeasurementError
from .options import ControllerOptions
from .regmap import RegisterMap
from .transport import ModbusTransport

__all__ = ["ScannerController", "Snapshot", "Measurement", "counter_advanced"]

_MEAS_NAMES = (
    "mirror_x_feedback",
    "mirror_y_feedback",
    "ldv_range",
    "reference_frequency",
    "sequence_counter",
    "velocity_amplitude",
    "velocity_phase",
    "signal_level",
)
_STATUS_NAMES = ("scanner_settled", "laser_on", "signal_ok", "over_range")


def counter_advanced(new: int, old: int, *, bits: int = 32) -> bool:
    """True when a wrapping sequence counter moved forward from ``old`` to ``new``.

    Examples
    --------
    >>> counter_advanced(5, 4), counter_advanced(4, 4), counter_advanced(1, 2**32 - 1)
    (True, False, True)
    """
    d = (int(new) - int(old)) % (1 << bits)
    return 0 < d < (1 << (bits - 1))


@dataclass(frozen=True)
class Snapshot:
    """Decoded values of some mapped quantities, read at one time.

    Parameters
    ----------
    values : dict
        Quantity name -> engineering value.
    time : float
        When the read finished, :func:`time.monotonic` seconds.
    requests : int
        Modbus requests the read took.
    """

    values: dict
    time: float
    requests: int = 0

    def __getitem__(self, name: str) -> float | int | bool:
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        return name in self.values

    def get(self, name: str, default: object = None) -> object:
        """Return the value of quantity ``name``, or ``default`` when it was not read.

        Parameters
        ----------
        name : str
            A quantity of the map.
        default : object
            What to return when ``name`` is not in the snapshot.

        Returns
        -------
        object
            The engineering value, or ``default``.
        """
        return self.values.get(name, default)


@dataclass(frozen=True)
class Measurement:
    """One demodulated LDV reading at the current beam position.

    Parameters
    ----------
    velocity : complex
        Line-of-sight velocity amplitude, mm/s, phase against the reference.
    amplitude_mm_s, phase_deg : float
        The same as amplitude (mm/s) and phase (degrees).
    frequency_hz : float
        Reference frequency.
    sequence : int
        Controller's sequence counter for this measurement.
    signal_level : float
        LDV signal level, %.
    ldv_range : float
        The LDV's range, mm/s per V.
    feedback : tuple of float
        Mirror position feedback (X, Y), V.
    status : dict
        Status bits (scanner_settled, laser_on, signal_ok, over_range).
    problems : list of str
        Why the reading is not usable ([] when it is).
    """

    velocity: complex
    amplitude_mm_s: float
    phase_deg: float
    frequency_hz: float
    sequence: int
    signal_level: float
    ldv_range: float
    feedback: tuple
    status: dict = field(default_factory=dict)
    problems: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the reading is usable (no :attr:`problems`)."""
        return not self.problems

    def to_meta(self) -> dict:
        """Describe the reading for the campaign file.

        Returns
        -------
        dict
            JSON-ready: sequence, amplitude, phase, signal level, LDV range, feedback and status.
        """
        return {
            "sequence": self.sequence,
            "amplitude_mm_s": self.amplitude_mm_s,
            "phase_deg": self.phase_deg,
            "signal_level_pct": self.signal_level,
            "ldv_range_mm_s_per_v": self.ldv_range,
            "feedback_v": list(self.feedback),
            "status": dict(self.status),
        }


class ScannerController:
    """Client of the scanner/LDV controller over Modbus TCP (or RTU).

    Parameters
    ----------
    host : str
        Controller host name or IP (loopback by default).
    port : int
        Controller TCP port (Modbus TCP's is 502).
    register_map : RegisterMap, optional
        Default: :meth:`RegisterMap.default`.
    device_id : int, optional
        Modbus device id (default: the map's).
    serial_port : str, optional
        Talk Modbus RTU on this serial device instead of TCP (``host`` and
        ``port`` ignored; the speed is ``options.baudrate``); see :class:`ModbusTransport`.
    transport : ModbusTransport, optional
        Use this request layer instead of building one (its own timeouts and
        retries then apply).
    options : ControllerOptions, optional
        Timeouts, retries and backoff, aim tolerance, settle and measure
        timeouts, polling, the serial speed (default ``ControllerOptions()``).

    Examples
    --------
    >>> from sldv_core.modbus.server import ControllerSimulator, SimulatorOptions
    >>> from sldv_core.modbus._minirig import MiniRig
    >>> with ControllerSimulator(MiniRig(), options=SimulatorOptions(settle_time_s=0.0)) as sim:
    ...     with ScannerController("127.0.0.1", sim.port) as ctl:
    ...         m = ctl.aim_and_measure(1.0, -0.5)
    >>> m.ok, m.feedback
    (True, (1.0, -0.5))
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 502,
        *,
        register_map: RegisterMap | None = None,
        device_id: int | None = None,
        serial_port: str | None = None,
        transport: ModbusTransport | None = None,
        options: ControllerOptions | None = None,
    ):
        opt = ControllerOptions() if options is None else options
        if not isinstance(opt, ControllerOptions):
            raise InputError(f"options must be a ControllerOptions; got {type(opt).__name__}")
        self.options = opt
        self.map = register_map or RegisterMap.default()
        self.transport = transport or ModbusTransport(
            host,
            port,
            device_id=self.map.device_id if device_id is None else device_id,
            serial_port=serial_port,
            options=opt,
        )
        self._all_blocks = self.map.blocks()
        x, y = self.map["mirror_x_command"], self.map["mirror_y_command"]
        self._cmd_regs = (x, y)
        self._cmd_contiguous = x.end == y.address
        self._last_counter: int | None = None
        self._command: tuple | None = None

    # -- connection -------------------------------------------------------
    def connect(self) -> ScannerController:
        """Open the link.

        Returns
        -------
        ScannerController
            This controller, connected.

        Raises
        ------
        ControllerConnectionError
            Nobody answers; the message names the address.
        """
        self.transport.connect()
        return self

    def close(self) -> None:
        """Close the link (it is opened again by the next request)."""
        self.transport.close()

    def __enter__(self) -> ScannerController:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def where(self) -> str:
        """The controller's address in words (``host:port``, or the serial device), for messages."""
        return self.transport.where

    # -- reading ----------------------------------------------------------
    def read(self, names: Iterable[str] | None = None) -> Snapshot:
        """Read the named quantities (default: all) in as few requests as the map allows.

        Blocks are the map's contiguous runs per table; a block is read whole
        when it holds any wanted quantity (one request beats two).

        Parameters
        ----------
        names : iterable of str, optional
            Quantities of the map (default: all).

        Returns
        -------
        Snapshot
            The values of every quantity in the blocks read.
        """
        wanted = None if names is None else set(names)
        if wanted is not None:
            for n in wanted:
                self.map[n]
        values, n = {}, 0
        for b in self._all_blocks:
            if wanted is not None and not wanted.intersection(b.names):
                continue
            values.update(decode_block(self.map, b, self.transport.read(b.table, b.address, b.count)))
            n += 1
        return Snapshot(values, time.monotonic(), n)

    def snapshot(self) -> Snapshot:
        """Read all mapped quantities.

        Returns
        -------
        Snapshot
            Every quantity of the map.
        """
        return self.read()

    # -- aiming -----------------------------------------------------------
    def command(self, x_v: float, y_v: float) -> None:
        """Write both mirror commands (one request when they are contiguous).

        Parameters
        ----------
        x_v, y_v : float
            The X and Y mirror commands, V (finite).
        """
        x_v, y_v = float(x_v), float(y_v)
        if not (math.isfinite(x_v) and math.isfinite(y_v)):
            raise InputError(f"mirror command must be finite; got ({x_v}, {y_v})")
        rx, ry = self._cmd_regs
        wx, wy = encode_value(rx, x_v), encode_value(ry, y_v)
        if self._cmd_contiguous:
            self.transport.write("holding", rx.address, wx + wy)
        else:
            self.transport.write("holding", rx.address, wx)
            self.transport.write("holding", ry.address, wy)
        self._command = (x_v, y_v)

    def aim(
        self, x_v: float, y_v: float, *, tolerance_v: float | None = None, timeout_s: float | None = None
    ) -> Snapshot:
        """Command the mirrors to (x_v, y_v) V and wait until settled and on target.

        Parameters
        ----------
        x_v, y_v : float
            The X and Y mirror commands, V.
        tolerance_v : float, optional
            Largest ``|feedback - command|`` on target, V (default ``options.tolerance_v``).
        timeout_s : float, optional
            Longest wait, seconds (default ``options.settle_timeout_s``).

        Returns
        -------
        Snapshot
            The first snapshot that shows the settled bit with both feedbacks
            within ``tolerance_v`` of the command; its sequence counter is the
            baseline :meth:`measure` waits to see advance.

        Raises
        ------
        ControllerTimeout
            Not settled within ``timeout_s`` (the message gives the last
            feedback and status).
        MeasurementError
            Feedback registers hold NaN or values outside their valid range.
        """
        tol = self.options.tolerance_v if tolerance_v is None else float(tolerance_v)
        limit = self.options.settle_timeout_s if timeout_s is None else float(timeout_s)
        self.command(x_v, y_v)
        deadline = time.monotonic() + limit
        names = ("scanner_settled", "mirror_x_feedback", "mirror_y_feedback", "sequence_counter")
        while True:
            snap = self.read(names)
            bad = out_of_range(self.map, {k: snap[k] for k in ("mirror_x_feedback", "mirror_y_feedback")})
            if bad:
                raise MeasurementError(
                    f"controller at {self.where}: unusable mirror feedback while aiming at "
                    f"({x_v:g}, {y_v:g}) V: {'; '.join(bad)}"
                )
            ex, ey = abs(snap["mirror_x_feedback"] - x_v), abs(snap["mirror_y_feedback"] - y_v)
            if snap["scanner_settled"] and ex <= tol and ey <= tol:
                self._last_counter = int(snap["sequence_counter"])
                return snap
            if time.monotonic() > deadline:
                raise ControllerTimeout(
                    f"scanner at {self.where} did not settle at ({x_v:g}, {y_v:g}) V within {limit:g} s: "
                    f"settled bit {bool(snap['scanner_settled'])}, feedback ({snap['mirror_x_feedback']:.4g}, "
                    f"{snap['mirror_y_feedback']:.4g}) V, tolerance {tol:g} V"
                )
            if self.options.poll_interval_s:
                time.sleep(self.options.poll_interval_s)

    # -- measuring --------------------------------------------------------
    def measure(self, *, after: int | None = None, timeout_s: float | None = None, check: bool = True) -> Measurement:
        """Wait for a new demodulated measurement and return it.

        Parameters
        ----------
        after : int, optional
            Sequence counter value the measurement must come after (default:
            the one seen when :meth:`aim` settled, else the current one).
        timeout_s : float, optional
            Wait for the counter to advance at most this long (default
            ``measure_timeout_s``).
        check : bool
            Skip unusable readings (NaN/out-of-range values, laser off, signal
            not OK, over range) up to ``options.bad_retries`` times, then raise
            :class:`MeasurementError`. With ``check=False`` the reading is
            returned with its :attr:`Measurement.problems`.

        Returns
        -------
        Measurement
            The first new reading (a usable one when ``check``).
        """
        limit = self.options.measure_timeout_s if timeout_s is None else float(timeout_s)
        if after is None:
            after = self._last_counter
        if after is None:
            after = int(self.read(["sequence_counter"])["sequence_counter"])
        bad_seen = []
        while True:
            m = self._next_measurement(int(after), limit)
            after = m.sequence
            self._last_counter = m.sequence
            if not check or m.ok:
                return m
            bad_seen.append(f"#{m.sequence}: {'; '.join(m.problems)}")
            if len(bad_seen) > self.options.bad_retries:
                raise MeasurementError(
                    f"controller at {self.where}: {len(bad_seen)} unusable measurement(s) in a row"
                    + (f" at ({self._command[0]:g}, {self._command[1]:g}) V" if self._command else "")
                    + ": "
                    + " | ".join(bad_seen)
                )

    def _next_measurement(self, after: int, limit: float) -> Measurement:
        deadline = time.monotonic() + limit
        while True:
            snap = self.read(_MEAS_NAMES)
            seq = snap["sequence_counter"]
            if counter_advanced(seq, after):
                break
            if time.monotonic() > deadline:
                raise ControllerTimeout(
                    f"no new measurement from the controller at {self.where} within {limit:g} s: sequence counter "
                    f"stuck at {seq} (frozen demodulator, or no reference signal?)"
                )
            if self.options.poll_interval_s:
                time.sleep(self.options.poll_interval_s)
        status = self.read(_STATUS_NAMES).values
        vals = {k: snap[k] for k in _MEAS_NAMES if k != "sequence_counter"}
        problems = out_of_range(self.map, vals)
        if not status.get("laser_on", True):
            problems.append("laser off")
        if not status.get("signal_ok", True):
            problems.append(f"signal not OK (level {vals['signal_level']:g} %)")
        if status.get("over_range", False):
            problems.append(f"velocity over the LDV range ({vals['ldv_range']:g} mm/s/V)")
        if self._command is not None:
            fx, fy = float(vals["mirror_x_feedback"]), float(vals["mirror_y_feedback"])
            if not (
                abs(fx - self._command[0]) <= self.options.tolerance_v
                and abs(fy - self._command[1]) <= self.options.tolerance_v
            ):
                # e.g. a late duplicate of an earlier command moved the mirrors
                problems.append(
                    f"mirrors off target during the measurement: feedback ({fx:.4g}, {fy:.4g}) V, "
                    f"command ({self._command[0]:.4g}, {self._command[1]:.4g}) V"
                )
        amp, ph = float(vals["velocity_amplitude"]), float(vals["velocity_phase"])
        vel = cmath.rect(amp, math.radians(ph)) if math.isfinite(amp) and math.isfinite(ph) else complex("nan")
        return Measurement(
            velocity=vel,
            amplitude_mm_s=amp,
            phase_deg=ph,
            frequency_hz=float(vals["reference_frequency"]),
            sequence=int(seq),
            signal_level=float(vals["signal_level"]),
            ldv_range=float(vals["ldv_range"]),
            feedback=(float(vals["mirror_x_feedback"]), float(vals["mirror_y_feedback"])),
            status=dict(status),
            problems=problems,
        )

    def aim_and_measure(self, x_v: float, y_v: float, *, timeout_s: float | None = None) -> Measurement:
        """Aim, then measure: a usable measurement taken entirely at (x_v, y_v) V.

        An unusable reading is skipped (up to ``options.bad_retries`` times);
        when the mirrors were found off target the point is aimed at again first.

        Parameters
        ----------
        x_v, y_v : float
            The X and Y mirror commands, V.
        timeout_s : float, optional
            Longest wait for each measurement, seconds (default ``options.measure_timeout_s``).

        Returns
        -------
        Measurement
            A usable reading.

        Raises
        ------
        MeasurementError
            Every reading unusable; the message lists why.
        """
        bad, after, reaim = [], None, True
        for _ in range(self.options.bad_retries + 1):
            if reaim:
                after = int(self.aim(x_v, y_v)["sequence_counter"])
            m = self.measure(after=after, timeout_s=timeout_s, check=False)
            if m.ok:
                return m
            bad.append(f"#{m.sequence}: {'; '.join(m.problems)}")
            after = m.sequence
            reaim = any(p.startswith("mirrors off target") for p in m.problems)
        raise MeasurementError(
            f"controller at {self.where}: {len(bad)} unusable measurement(s) in a row at "
            f"({x_v:g}, {y_v:g}) V: " + " | ".join(bad)
        )
