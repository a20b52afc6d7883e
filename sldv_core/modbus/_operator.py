"""The simulated operator at the joystick: holds the beam on each registration target in turn.

`sldv register-targets` records the mirror feedback while a person steers the
beam onto each target with the controller's own means; on the simulator nobody
does, so :meth:`ControllerSimulator.operate` puts this operator there. It aims
at target 0 at once, counts the settled reads of the mirror feedback, and
``hold_s`` after the ``samples``-th one moves to the next target (as a person
does once the helper has its readings and asks for the next one). The move is
dated back to that instant, so every request after it, of any table, sees the
mirrors moving or settled on the new target alike. A client's mirror command
ends it: a scan has taken over.
"""

from __future__ import annotations

import math

import numpy as np

from ..exceptions import InputError

__all__ = ["Operator"]


class Operator:
    """Aims at ``inputs[0]``, ``inputs[1]``... in turn, each for ``samples`` settled feedback reads.

    Parameters
    ----------
    inputs : ndarray, shape (n, 2)
        Where the operator puts the beam on each target, V (the true inputs plus the aiming error).
    samples : int
        Settled feedback reads per target (``sldv register-targets --samples``).
    hold_s : float
        Pause after the last read of a target before the move to the next, s
        (shorter than ``register-targets --interval``).
    """

    def __init__(self, inputs, *, samples: int = 5, hold_s: float = 0.1):
        x = np.asarray(inputs, dtype=float)
        if x.ndim != 2 or x.shape[1] != 2 or len(x) == 0 or not np.isfinite(x).all():
            raise InputError(f"operator inputs must be finite with shape (n, 2), n >= 1; got {x.shape}")
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise InputError(f"operator samples must be an integer >= 1; got {samples!r}")
        if not (math.isfinite(hold_s) and hold_s >= 0):
            raise InputError(f"operator hold_s must be a finite number >= 0; got {hold_s!r}")
        self.inputs, self.samples, self.hold_s = x, int(samples), float(hold_s)
        self.target = 0  # the target the beam is on (or moving to)
        self.reads = 0  # settled feedback reads on it
        self._last = None  # time of the last read counted

    def due(self, now: float) -> float | None:
        """The time the move to the next target happened, when it is due by ``now`` (else None)."""
        if self.reads < self.samples or self.target + 1 >= len(self.inputs):
            return None
        at = self._last + self.hold_s
        return at if now >= at else None

    def advance(self) -> np.ndarray:
        """Go on to the next target; returns its inputs."""
        self.target += 1
        self.reads, self._last = 0, None
        return self.inputs[self.target]

    def counted(self, now: float) -> None:
        """A settled read of the mirror feedback at ``now``."""
        self.reads += 1
        self._last = now
