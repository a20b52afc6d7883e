"""Faults the controller simulator can inject: dropped connections, late or refused replies, Modbus exceptions."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import InputError
from .protocol import EXCEPTION_CODES

__all__ = ["Faults"]


@dataclass
class Faults:
    """Fault injection of the controller simulator (may be changed while it runs).

    Parameters
    ----------
    drop_after : int or None
        Close every connection, without replying, when it sends its request
        number ``drop_after + 1``.
        TCP only (a serial line has no connection to drop).
    delay_s : float
        Delay the reply to every ``delay_every``-th request by this much, seconds.
    delay_every : int
        Which requests are delayed (every n-th, >= 1).
    exception_code : int or None
        Answer every ``exception_every``-th request (to ``exception_table`` only,
        if given) with this Modbus exception code.
    exception_every : int
        Which requests get the exception (every n-th, >= 1).
    exception_table : {"coil", "discrete", "holding", "input"} or None
        Only requests to this table get the exception.
    freeze_counter : bool
        The sequence counter (and the measurement) stop updating.
    force : dict
        Quantity name -> value written over the simulated value on every read
        (e.g. ``{"velocity_amplitude": float("nan")}``).
    """

    drop_after: int | None = None
    delay_s: float = 0.0
    delay_every: int = 1
    exception_code: int | None = None
    exception_every: int = 1
    exception_table: str | None = None
    freeze_counter: bool = False
    force: dict = field(default_factory=dict)

    def __post_init__(self):
        self.check()
        object.__setattr__(self, "_checked", True)

    def __setattr__(self, name, value):
        # validated at assignment, while the simulator runs: a bad value is refused here,
        # with its name, instead of turning every later request into a Modbus exception 4
        if not self.__dict__.get("_checked"):
            object.__setattr__(self, name, value)
            return
        old = self.__dict__.get(name)
        object.__setattr__(self, name, value)
        try:
            self.check()
        except InputError:
            object.__setattr__(self, name, old)
            raise

    def check(self) -> None:
        """Raise :class:`InputError` naming the first option out of its range.

        Examples
        --------
        >>> Faults(exception_code=99)
        Traceback (most recent call last):
        ...
        sldv_core.exceptions.InputError: exception_code must be a Modbus exception code
        (1, 2, 3, 4, 5, 6, 7, 8, 10, 11); got 99
        """

        def count(name, value, low):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise InputError(f"{name} must be an integer >= {low}; got {value!r}")

        if self.drop_after is not None:
            count("drop_after", self.drop_after, 0)
        count("delay_every", self.delay_every, 1)
        count("exception_every", self.exception_every, 1)
        if not isinstance(self.delay_s, (int, float)) or not math.isfinite(self.delay_s) or self.delay_s < 0:
            raise InputError(f"delay_s must be a finite number of seconds >= 0; got {self.delay_s!r}")
        if self.exception_code is not None and (
            isinstance(self.exception_code, bool) or self.exception_code not in EXCEPTION_CODES
        ):
            raise InputError(
                "exception_code must be a Modbus exception code "
                f"({', '.join(map(str, EXCEPTION_CODES))}); got {self.exception_code!r}"
            )
        if self.exception_table not in (None, "coil", "discrete", "holding", "input"):
            raise InputError(f"exception_table must be coil, discrete, holding or input; got {self.exception_table!r}")
