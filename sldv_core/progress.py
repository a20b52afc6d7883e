"""Progress of long commands on stderr: a counter on a terminal, a line per quarter in a log."""

from __future__ import annotations

from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """One line per stage and a counter, on a text stream (None: silent).

    On a terminal the counter rewrites one line; elsewhere (a log file, a pipe) it
    prints a line at the start and at every quarter, so logs stay short.

    Parameters
    ----------
    stream : text stream or None
        Where to write (``sys.stderr`` for the command line); None writes nothing.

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

    def __init__(self, stream: TextIO | None) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last = -1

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
        if self.tty:
            end = "\n" if k == n else ""
            print(f"\r  {label}: {k}/{n}", end=end, file=self.stream, flush=True)
        else:
            q = (4 * k) // max(n, 1)
            if q != self._last:
                print(f"  {label}: {k}/{n}", file=self.stream, flush=True)
            self._last = -1 if k == n else q
