"""Options that several commands share, defined once (their names, choices and help), and the range checks.

Every numeric option of every command (``sldv_core.cli`` and the plugins' commands) is read by a
:class:`Number`, made here by :func:`number` (or its short forms :func:`positive`,
:func:`at_least` and :func:`between`): argparse then refuses NaN, infinities and a value outside
the range with exit status 2 and one line naming the option (``sldv campaign new: error:
argument --grid: must be a number > 0 mm; got nan``), before the command does anything. The
range and unit are said once, by the type, and shown in the option's help through argparse's
``%(type)s`` (``help="grid spacing (%(type)s)"``); ``tests/sldv_core/cli/test_cli_options.py``
walks every command's parser and holds each numeric option to that.
"""

from __future__ import annotations

import argparse
import math

from . import note  # the command line's notes (its __init__ has run before any command module loads)

__all__ = ["add_node_frames", "say_notes", "Number", "number", "positive", "at_least", "between"]


class Number:
    """An argparse ``type``: a finite number (``kind`` float or int) in a range, with its unit.

    ``str(t)`` and ``t.__name__`` are the range and unit in words (``"> 0 mm"``, ``"1..65535"``,
    ``"[0, 90) degrees"``, ``"a finite number of mm"``): what ``%(type)s`` shows in a help text.
    """

    def __init__(self, kind=float, *, low=None, high=None, low_open=False, high_open=False, unit: str = ""):
        if kind not in (float, int):
            raise TypeError("kind must be float or int")
        self.kind, self.low, self.high = kind, low, high
        self.low_open, self.high_open, self.unit = bool(low_open), bool(high_open), unit
        self.__name__ = self.range_text()

    def range_text(self) -> str:
        """The range and unit in words."""
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            if self.kind is int and not (self.low_open or self.high_open):
                text = f"{lo}..{hi}"
            else:
                text = f"{'(' if self.low_open else '['}{lo:g}, {hi:g}{')' if self.high_open else ']'}"
        elif lo is not None:
            text = f"{'>' if self.low_open else '>='} {lo:g}"
        elif hi is not None:
            text = f"{'<' if self.high_open else '<='} {hi:g}"
        else:
            noun = "integer" if self.kind is int else "number"
            return f"a finite {noun} of {self.unit}" if self.unit else f"a finite {noun}"
        return f"{text} {self.unit}" if self.unit else text

    def __str__(self) -> str:
        return self.__name__

    def __repr__(self) -> str:
        return f"Number({self.kind.__name__}, {self.__name__!r})"

    def _refuse(self, text) -> argparse.ArgumentTypeError:
        noun = "an integer" if self.kind is int else "a number"
        if self.low is None and self.high is None:
            return argparse.ArgumentTypeError(f"must be {self.range_text()}; got {text}")
        rng = self.range_text()
        what = f"{noun} {'in ' if rng.startswith(('[', '(')) or '..' in rng.split()[0] else ''}{rng}"
        return argparse.ArgumentTypeError(f"must be {what}; got {text}")

    def __call__(self, text: str):
        raw = str(text).strip()
        try:
            value = int(raw, 10) if self.kind is int else float(raw)
        except ValueError:
            raise self._refuse(repr(text)) from None
        if self.kind is float and not math.isfinite(value):
            raise self._refuse(raw)
        lo, hi = self.low, self.high
        if lo is not None and (value < lo or (self.low_open and value == lo)):
            raise self._refuse(raw)
        if hi is not None and (value > hi or (self.high_open and value == hi)):
            raise self._refuse(raw)
        return value


def number(kind=float, *, low=None, high=None, low_open=False, high_open=False, unit: str = "") -> Number:
    """A :class:`Number` type: ``number(float, low=0, high=90, unit="degrees")``."""
    return Number(kind, low=low, high=high, low_open=low_open, high_open=high_open, unit=unit)


def positive(unit: str = "", kind=float) -> Number:
    """A number > 0 (an integer >= 1 when ``kind`` is int)."""
    return Number(kind, low=1, unit=unit) if kind is int else Number(kind, low=0, low_open=True, unit=unit)


def at_least(low, unit: str = "", kind=int) -> Number:
    """A number (by default an integer) >= ``low``."""
    return Number(kind, low=low, unit=unit)


def between(low, high, unit: str = "", kind=float, *, high_open: bool = False) -> Number:
    """A number in ``[low, high]`` (``[low, high)`` with ``high_open``)."""
    return Number(kind, low=low, high=high, high_open=high_open, unit=unit)


def add_node_frames(parser) -> None:
    """``--node-frames part|export``: how UFF node coordinates are read (:func:`sldv_core.read_geometry`)."""
    from ..geometry import NODE_FRAMES  # here: the range types above are for every command, light ones too

    parser.add_argument(
        "--node-frames",
        choices=NODE_FRAMES,
        default="part",
        help="UFF node coordinates: part (the default: 2411 as written, in the part system; 15 through its "
        "definition system) or export (2411 through each node's export system, as some tools write them)",
    )


def say_notes(command: str, geometry) -> None:
    """The notes of a geometry (no units declared, an implausible size, its frames), through :func:`note`.

    An implausible size (most likely wrong units) also joins an error's line: it may be its cause.
    """
    for n in geometry.notes:
        note(n.text, with_errors=n.kind == "implausible-size")
