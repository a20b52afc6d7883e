"""The options of the controller link and of its simulator: frozen, checked when made, no pymodbus needed."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import InputError

__all__ = ["ControllerOptions", "SimulatorOptions"]


@dataclass(frozen=True)
class ControllerOptions:
    """Settings of :class:`~sldv_core.modbus.ScannerController` and :class:`~sldv_core.modbus.ModbusTransport`.

    The address (host and port, or a serial device), the register map and the
    device id are arguments of the controller; every number that tunes the link
    is here. Values are checked when the object is made, and it is frozen:
    change one with :func:`dataclasses.replace`. :class:`ModbusTransport` uses
    the link fields (``timeout_s`` to ``baudrate``), the controller all of them.

    Parameters
    ----------
    timeout_s : float
        Connect / reply timeout of each request, seconds (> 0).
    retries : int
        Further attempts after a failed request (>= 0), each after closing and
        re-opening the connection, so that a late reply cannot be taken for the
        next one.
    backoff_s : float
        Delay before the first retry, seconds; doubled on each further retry.
    max_backoff_s : float
        Longest delay between two attempts, seconds.
    baudrate : int
        Serial line speed, bits/s (Modbus RTU only).
    tolerance_v : float
        Largest ``|feedback - command|`` that counts as on target, V (> 0).
    settle_timeout_s : float
        How long :meth:`ScannerController.aim` waits for the mirrors to settle, seconds (> 0).
    measure_timeout_s : float
        How long :meth:`ScannerController.measure` waits for a new measurement, seconds (> 0).
    poll_interval_s : float
        Pause between polls while waiting, seconds (>= 0).
    bad_retries : int
        Unusable measurements (NaN, out of range, signal not OK) skipped before
        :meth:`ScannerController.measure` gives up with ``MeasurementError`` (>= 0).

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``ControllerOptions.<field>``.

    Examples
    --------
    >>> import dataclasses
    >>> fast = ControllerOptions(timeout_s=0.2, retries=1)
    >>> dataclasses.replace(fast, poll_interval_s=0.0).poll_interval_s, fast.retries
    (0.0, 1)
    >>> ControllerOptions(retries=-1)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: ControllerOptions.retries must be an integer >= 0; got -1
    """

    timeout_s: float = 1.0
    retries: int = 3
    backoff_s: float = 0.05
    max_backoff_s: float = 1.0
    baudrate: int = 19200
    tolerance_v: float = 0.01
    settle_timeout_s: float = 5.0
    measure_timeout_s: float = 5.0
    poll_interval_s: float = 0.0005
    bad_retries: int = 2

    def __post_init__(self) -> None:
        for name, least in (("retries", 0), ("bad_retries", 0), ("baudrate", 1)):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < least:
                unit = " (bits/s)" if name == "baudrate" else ""
                raise InputError(f"ControllerOptions.{name} must be an integer >= {least}{unit}; got {value!r}")
            object.__setattr__(self, name, int(value))
        for name, positive in (
            ("timeout_s", True),
            ("tolerance_v", True),
            ("settle_timeout_s", True),
            ("measure_timeout_s", True),
            ("backoff_s", False),
            ("max_backoff_s", False),
            ("poll_interval_s", False),
        ):
            object.__setattr__(self, name, _number(getattr(self, name), name, positive))


def _number(value, name: str, positive: bool) -> float:
    """A finite float, > 0 or >= 0: NaN or infinity would make a wait that never ends or never starts."""
    what = "a finite number > 0" if positive else "a finite number >= 0"
    if isinstance(value, (bool, np.bool_, str, bytes)):  # float() would take "1" and True
        raise InputError(f"ControllerOptions.{name} must be {what}; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"ControllerOptions.{name} must be {what}; got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise InputError(f"ControllerOptions.{name} must be {what}; got {value!r}")
    return v


@dataclass(frozen=True)
class SimulatorOptions:
    """Timing and reported figures of the :class:`~sldv_core.modbus.ControllerSimulator`.

    The rig, the head, the register map, the device id and the faults are
    arguments of the simulator; the numbers that shape its behaviour are here.
    Values are checked when the object is made, and it is frozen.

    Parameters
    ----------
    settle_time_s : float
        Mirror move + settle time after each command, seconds (>= 0).
    measure_period_s : float
        Demodulation time of one measurement, seconds (0: one per read).
    ldv_range : float
        LDV range reported, mm/s per V (full scale 10 V: over-range above 10 * ldv_range).
    signal_level : float
        Reported signal level, %, where the beam hits the structure (0..100).
    initial_counter : int
        First value of the sequence counter (0..2**32 - 1; to exercise its wrap at 2**32).
    seed : int
        Seeds the LDV noise (>= 0).

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``SimulatorOptions.<field>``.

    Examples
    --------
    >>> SimulatorOptions(settle_time_s=0.0, measure_period_s=0.0).ldv_range
    100.0
    >>> SimulatorOptions(signal_level=150)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: SimulatorOptions.signal_level must be finite and within 0..100; got 150
    """

    settle_time_s: float = 0.02
    measure_period_s: float = 0.005
    ldv_range: float = 100.0
    signal_level: float = 85.0
    initial_counter: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, high in (("settle_time_s", math.inf), ("measure_period_s", math.inf), ("ldv_range", math.inf)):
            object.__setattr__(self, name, _within(getattr(self, name), name, 0.0, high))
        object.__setattr__(self, "signal_level", _within(self.signal_level, "signal_level", 0.0, 100.0))
        c = self.initial_counter
        if isinstance(c, (bool, np.bool_)) or not isinstance(c, (int, np.integer)) or not 0 <= c <= 0xFFFFFFFF:
            raise InputError(f"SimulatorOptions.initial_counter must be an integer 0..4294967295 (uint32); got {c!r}")
        object.__setattr__(self, "initial_counter", int(c))
        s = self.seed
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
            raise InputError(f"SimulatorOptions.seed must be an integer >= 0; got {s!r}")
        object.__setattr__(self, "seed", int(s))


def _within(value, name: str, low: float, high: float) -> float:
    """A finite float in ``[low, high]`` (NaN would stop the timing model without an error)."""
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"SimulatorOptions.{name} must be a number; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"SimulatorOptions.{name} must be a number; got {value!r}") from None
    if not (math.isfinite(v) and low <= v <= high):
        raise InputError(f"SimulatorOptions.{name} must be finite and within {low:g}..{high:g}; got {value!r}")
    return v
