"""The scan list: the usable points of one head's aim, in path order, and its CSV file.

:func:`make_scan_list` orders the ok points of an :class:`~sldv_core.aiming.AimResult` (see
:func:`~sldv_core.aiming.scan_order`); ``sldv aim`` writes the list with :meth:`ScanList.save` and
``sldv scan`` reads it back with :func:`read_scan_list`.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..atomic import atomic_write_text
from ..exceptions import FileFormatError, InputError, ShapeMismatchError
from ._aim import AimResult, scan_order

__all__ = ["ScanList", "make_scan_list", "read_scan_list"]

_HEADER = ("order", "point_id", "vx", "vy")


@dataclass(frozen=True)
class ScanList:
    """Ordered scanner inputs for one head, ready for a controller.

    Parameters
    ----------
    point_ids : sequence of str
        Measurement point of each step, in scan order, distinct; kept as a list of str.
    inputs : array_like, shape (n, 2)
        Scanner inputs (X, Y) of each step in ``input_unit``.
    input_unit : str, optional
        Unit of the inputs ("V" or "deg").
    skipped : dict, optional
        Points left out, mapped to the reason (from :attr:`AimResult.reasons`).
    placement_id : str or None, optional
        The placement it was aimed for (``sldv aim`` records it; ``sldv scan`` refuses another).
    campaign : str or None, optional
        The campaign it was aimed in, as :meth:`Campaign.identity` gives it.

    Examples
    --------
    >>> sl = ScanList(["p1", "p2"], [[0.5, -1.0], [0.25, 2.0]])
    >>> print(sl.to_csv(), end="")
    # sldv scan list; inputs in V
    order,point_id,vx,vy
    0,p1,0.5,-1.0
    1,p2,0.25,2.0
    """

    point_ids: list
    inputs: np.ndarray
    input_unit: str = "V"
    skipped: dict = field(default_factory=dict)
    placement_id: str | None = None
    campaign: str | None = None

    def __post_init__(self):
        ids = [str(s) for s in self.point_ids]
        x = v.as_inputs(self.inputs, "inputs") if len(ids) else np.zeros((0, 2))
        if len(x) != len(ids):
            raise ShapeMismatchError(f"scan list has {len(ids)} point ids for {len(x)} inputs")
        if len(set(ids)) != len(ids):
            dup = sorted({s for s in ids if ids.count(s) > 1})
            raise InputError(f"scan list point ids are not unique: {', '.join(dup)}")
        object.__setattr__(self, "point_ids", ids)
        object.__setattr__(self, "inputs", x)

    def __len__(self) -> int:
        return len(self.point_ids)

    def to_csv(self) -> str:
        """Give the scan list as the CSV text :func:`read_scan_list` reads.

        Returns
        -------
        str
            ``#`` comment lines (input unit, placement, campaign, one per skipped point with its
            reason), then ``order,point_id,vx,vy`` rows in scan order.
        """
        buf = io.StringIO()
        buf.write(f"# sldv scan list; inputs in {self.input_unit}\n")
        if self.placement_id is not None:
            buf.write(f"# placement: {self.placement_id}\n")
        if self.campaign is not None:
            buf.write(f"# campaign: {self.campaign}\n")
        for pid, why in self.skipped.items():
            buf.write(f"# skipped {pid}: {why}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(_HEADER)
        for k, (pid, xy) in enumerate(zip(self.point_ids, self.inputs.tolist())):
            w.writerow([k, pid, repr(xy[0]), repr(xy[1])])
        return buf.getvalue()

    def save(self, path: str | os.PathLike) -> None:
        """Write the scan list as CSV (:meth:`to_csv`), atomically.

        Parameters
        ----------
        path : str or PathLike
            The file to write (replaced whole, or not at all).
        """

        atomic_write_text(Path(path), self.to_csv())


def make_scan_list(
    aim_result: AimResult,
    point_ids: Sequence[str] | None = None,
    *,
    start: ArrayLike | None = None,
    method: str = "auto",
) -> ScanList:
    """Make the scan list of the points an :class:`AimResult` can measure, in path order.

    Parameters
    ----------
    aim_result : AimResult
        What :func:`aim` gave for the points.
    point_ids : sequence of str, optional
        Id of each aimed point, in the same order; "0", "1", ... when None.
    start : array_like, shape (2,), optional
        Current mirror inputs; the path then starts near them (see :func:`scan_order`).
    method : {"auto", "serpentine", "nearest"}
        How to order the path (see :func:`scan_order`).

    Returns
    -------
    ScanList
        The ok points in path order, the others in ``skipped`` with their reasons.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Pose, Scanner, aim
    >>> res = aim(Scanner.from_preset("zeng-1996"), Pose(Rotation.identity(), [0, 0, -1000.0]),
    ...           [[0, 0, 0], [900.0, 0, 0], [50.0, 0, 0]])
    >>> sl = make_scan_list(res, ["a", "far", "b"])
    >>> sl.point_ids, list(sl.skipped)
    (['a', 'b'], ['far'])
    """
    if not isinstance(aim_result, AimResult):
        raise InputError(f"aim_result must be an AimResult; got {type(aim_result).__name__}")
    n = len(aim_result)
    ids = [str(i) for i in range(n)] if point_ids is None else [str(s) for s in point_ids]
    if len(ids) != n:
        raise ShapeMismatchError(f"point_ids has {len(ids)} entries for {n} aimed points")
    good = np.flatnonzero(aim_result.ok)
    order = good[scan_order(aim_result.inputs[good], start=start, method=method)] if good.size else good
    skipped = {ids[i]: aim_result.reasons[i] for i in range(n) if not aim_result.ok[i]}
    return ScanList([ids[i] for i in order], aim_result.inputs[order], aim_result.input_unit, skipped)


def read_scan_list(path: str | os.PathLike) -> ScanList:
    """Read a scan list CSV written by :meth:`ScanList.to_csv`.

    Parameters
    ----------
    path : str or PathLike
        The scan list file.

    Returns
    -------
    ScanList
        Its steps, taken in the file's ``order`` column, with the unit, placement, campaign and
        skipped points of its comment lines.

    Raises
    ------
    FileFormatError
        Naming the file and line at fault (a wrong header, numbers that are not, an order given twice).
    """
    p = Path(path)
    text = v.read_text(p, "scan list file")
    unit, skipped, rows, header, orders = "V", {}, [], None, {}
    made_for: dict = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if "inputs in" in s:
                unit = s.rsplit("inputs in", 1)[1].strip() or unit
            elif s.startswith(("# placement: ", "# campaign: ")):
                key, value = s[2:].split(": ", 1)
                made_for[key] = value.strip()
            elif s.startswith("# skipped ") and ":" in s:
                pid, why = s[len("# skipped ") :].split(":", 1)
                skipped[pid] = why.strip()
            continue
        fields = next(csv.reader([s]))
        if header is None:
            header = [f.strip() for f in fields]
            twice = v.repeated_column(header)
            if twice is not None:
                raise FileFormatError(f"{p}, line {lineno}: column {twice!r} appears twice in the header")
            if tuple(header) != _HEADER:
                raise FileFormatError(f"{p}, line {lineno}: expected header {','.join(_HEADER)}; got {s!r}")
            continue
        if len(fields) != 4:
            raise FileFormatError(f"{p}, line {lineno}: expected 4 fields (order,point_id,vx,vy); got {len(fields)}")
        try:
            k = int(fields[0])
        except ValueError:
            raise FileFormatError(f"{p}, line {lineno}, column order: not an integer: {fields[0]!r}") from None
        vals = []
        for col, f in zip(("vx", "vy"), fields[2:]):
            try:
                val = float(f)
            except ValueError:
                raise FileFormatError(f"{p}, line {lineno}, column {col}: not a number: {f!r}") from None
            if not np.isfinite(val):
                raise FileFormatError(f"{p}, line {lineno}, column {col}: not finite: {f!r}")
            vals.append(val)
        if k in orders:
            raise FileFormatError(f"{p}, line {lineno}: order {k} appears twice (also line {orders[k]})")
        orders[k] = lineno
        rows.append((k, fields[1].strip(), vals))
    if header is None:
        raise FileFormatError(f"{p}: empty scan list (no header line {','.join(_HEADER)})")
    rows.sort(key=lambda r: r[0])
    try:
        return ScanList(
            [r[1] for r in rows],
            np.array([r[2] for r in rows]).reshape(-1, 2),
            unit,
            skipped,
            placement_id=made_for.get("placement"),
            campaign=made_for.get("campaign"),
        )
    except InputError as exc:
        raise FileFormatError(f"{p}: {exc}") from None
