"""Registration targets: structure coordinates plus the scanner inputs that hit them.

The CSV layout is ``name,x,y,z,vx,vy[,range0]`` with ``#`` comment lines;
coordinates in mm, inputs in the scanner's input unit, ``range0`` an optional
tape-measured range guess in mm (used by the reference methods only).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import FileFormatError
from ..validation import read_text, repeated_column

__all__ = ["TargetSet", "read_targets"]

_REQUIRED = ("name", "x", "y", "z", "vx", "vy")


@dataclass(frozen=True)
class TargetSet:
    """Registration targets of one head placement.

    Parameters
    ----------
    names : list of str
        Target names, distinct.
    points : ndarray, shape (n, 3)
        Structure-frame coordinates, mm.
    inputs : ndarray, shape (n, 2)
        Scanner inputs (X, Y) that aim the beam at each target.
    initial_ranges : ndarray, shape (n,), or None
        Tape-measured range guesses, mm, if the file had them.
    """

    names: list
    points: np.ndarray
    inputs: np.ndarray
    initial_ranges: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.names)

    def subset(self, names: Iterable[str]) -> TargetSet:
        """Take the targets with the given names, in that order.

        Parameters
        ----------
        names : iterable of str
            Names of targets in the set.

        Returns
        -------
        TargetSet
            Those targets, in the order given.

        Raises
        ------
        KeyError
            Naming the targets not in the set.
        """
        wanted = [str(n) for n in names]
        missing = [n for n in wanted if n not in self.names]
        if missing:
            raise KeyError(f"no target named {', '.join(missing)}")
        idx = [self.names.index(n) for n in wanted]
        return TargetSet(
            names=wanted,
            points=self.points[idx],
            inputs=self.inputs[idx],
            initial_ranges=None if self.initial_ranges is None else self.initial_ranges[idx],
        )

    def to_csv(self) -> str:
        """Give the targets as the CSV text :func:`read_targets` reads.

        Returns
        -------
        str
            A ``name,x,y,z,vx,vy`` header (with ``range0`` when the set has range guesses), then
            one row per target, numbers written in full precision.

        Examples
        --------
        >>> t = TargetSet(["A"], np.array([[0.0, 10.0, 0.0]]), np.array([[1.5, -2.0]]))
        >>> print(t.to_csv(), end="")
        name,x,y,z,vx,vy
        A,0.0,10.0,0.0,1.5,-2.0
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        header = list(_REQUIRED) + (["range0"] if self.initial_ranges is not None else [])
        w.writerow(header)
        for k, name in enumerate(self.names):
            row = [name, *map(repr, self.points[k].tolist()), *map(repr, self.inputs[k].tolist())]
            if self.initial_ranges is not None:
                row.append(repr(float(self.initial_ranges[k])))
            w.writerow(row)
        return buf.getvalue()


def read_targets(path: str | os.PathLike) -> TargetSet:
    """Read a registration-target CSV file.

    Parameters
    ----------
    path : str or PathLike
        A CSV of ``name,x,y,z,vx,vy[,range0]`` (coordinates in mm, inputs in the scanner's
        unit, ``range0`` a range guess in mm); ``#`` lines are comments.

    Returns
    -------
    TargetSet
        The targets, in file order.

    Raises
    ------
    FileFormatError
        Naming the file, the line and the column at fault.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
    >>> _ = p.write_text("# demo\\nname,x,y,z,vx,vy\\nA,0,0,0,1.5,-2\\n")
    >>> read_targets(p).inputs.tolist()
    [[1.5, -2.0]]
    """
    p = Path(path)
    text = read_text(p, "targets file", encoding="utf-8-sig")
    rows = []
    header = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = [f.strip() for f in next(csv.reader([line]))]
        if header is None:
            header = [f.lower() for f in fields]
            twice = repeated_column(header)
            if twice is not None:
                # a dict of the row would silently keep the last of the two
                raise FileFormatError(f"{p}:{lineno}: column {twice!r} appears twice in the header")
            missing = [c for c in _REQUIRED if c not in header]
            if missing:
                raise FileFormatError(
                    f"{p}:{lineno}: header must be name,x,y,z,vx,vy[,range0]; missing {', '.join(missing)}"
                )
            continue
        if len(fields) != len(header):
            raise FileFormatError(f"{p}:{lineno}: expected {len(header)} columns, found {len(fields)}")
        rows.append((lineno, dict(zip(header, fields))))
    if header is None:
        raise FileFormatError(f"{p}: empty targets file (no header line)")
    if not rows:
        raise FileFormatError(f"{p}: no targets after the header")
    has_range = "range0" in header
    names, pts, ins, rng = [], [], [], []
    for lineno, row in rows:

        def num(col, row=row, lineno=lineno):
            try:
                val = float(row[col])
            except ValueError:
                raise FileFormatError(f"{p}:{lineno}: column {col!r} is not a number: {row[col]!r}") from None
            if not np.isfinite(val):
                raise FileFormatError(f"{p}:{lineno}: column {col!r} is not finite: {row[col]!r}")
            return val

        names.append(row["name"])
        pts.append([num("x"), num("y"), num("z")])
        ins.append([num("vx"), num("vy")])
        if has_range:
            rng.append(num("range0") if row["range0"] != "" else np.nan)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise FileFormatError(f"{p}: target names repeat: {', '.join(dup)}")
    ranges = np.array(rng) if has_range else None
    if ranges is not None and np.isnan(ranges).all():
        ranges = None
    return TargetSet(names=names, points=np.array(pts), inputs=np.array(ins), initial_ranges=ranges)
