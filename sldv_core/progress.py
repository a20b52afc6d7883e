"""Progress of long commands on stderr: a counter on a terminal, a line per quarter in a log.

A count that has run for a second or more also says about how long is left, from the rate so far
(``  points aimed: 400/1600 (about 12 s left)``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress", "duration"]

#: A count says how long is left once it has run this long (s): before, the rate is noise.
TIME_LEFT_AFTER_S = 1.0


def duration(seconds: float) -> str:
    """A duration as people say it: ``"8 s"``, ``"3 min"``, ``"1.5 h"``.

    Parameters
    ----------
    seconds : float
        The duration.

    Returns
    -------
    str
        Rounded to what matters for a wait.

    Examples
    --------
    >>> duration(7.6), duration(150), duration(5400)
    ('8 s', '3 min', '1.5 h')
    """
    s = max(float(seconds), 0.0)
    if s < 89.5:
        return f"{max(int(s + 0.5), 1)} s"  # halves up, as people round
    if s < 5400:
        return f"{int(s / 60 + 0.5)} min"
    return f"{s / 3600:.1f} h"


class Progress:
    """One line per stage and a counter, on a text stream (None: silent).

    On a terminal the counter rewrites one line; elsewhere (a log file, a pipe) it
    prints a line at the start and at every quarter, so logs stay short.

    Parameters
    ----------
    stream : text stream or None
        Where to write (``sys.stderr`` for the command line); None writes nothing.
    clock : callable, optional
        The seconds the time left is reckoned in (default :func:`time.monotonic`).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> p = Progress(out)
    >>> for k in range(1, 9):
    ...     p.count("fused lines", 200 * k, 1600)
    >>> print(out.getvalue(), end="")
      fused lines: 200/1600
      fused lines: 400/1600
      fused lines: 800/1600
      fused lines: 1200/1600
      fused lines: 1600/1600
    """

    def __init__(self, stream: TextIO | None, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last = -1
        self._clock = clock
        self._start: tuple[str, int, int, float] | None = None  # (label, n, k, time) of a count's first report

    def _left(self, label: str, k: int, n: int) -> str:
        """`` (about 12 s left)`` from the rate since this count's first report, or ``""`` (too early, done)."""
        now = self._clock()
        if self._start is None or self._start[:2] != (label, n) or k < self._start[2]:
            self._start = (label, n, k, now)
        _, _, k0, t0 = self._start
        if k >= n or k <= k0 or now - t0 < TIME_LEFT_AFTER_S:
            return ""
        return f" (about {duration((now - t0) * (n - k) / (k - k0))} left)"

    def stage(self, text: str) -> None:
        """Announce a stage of the work, on a line of its own.

        Parameters
        ----------
        text : str
            The stage, as users read it (``"[2/6] registration: ..."``).
        """
        if self.stream is not None:
            print(text, file=self.stream, flush=True)

    def count(self, label: str, k: int, n: int) -> None:
        """Report that ``k`` of ``n`` items of a stage are done.

        Parameters
        ----------
        label : str
            What is counted (``"fused lines"``).
        k : int
            Items done so far, 1..n.
        n : int
            Items in all.
        """
        if self.stream is None:
            return
        left = self._left(label, k, n)
        if self.tty:
            end = "\n" if k == n else ""
            print(f"\r  {label}: {k}/{n}{left}\033[K", end=end, file=self.stream, flush=True)
        else:
            q = (4 * k) // max(n, 1)
            if q != self._last:
                print(f"  {label}: {k}/{n}{left}", file=self.stream, flush=True)
            self._last = -1 if k == n else q
