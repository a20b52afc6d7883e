"""Aiming a posed head at structure points, and the scan list that results.

docs/models.md section 3: the inverse scanner model turns a structure point into the
inputs that aim the beam at it for a given pose. :func:`aim` also reports the
beam direction and range, the incidence angle on the surface, whether the
point is inside the scanner's limits and whether the structure hides it (ray
casting with VTK, imported only when a mesh is given). :func:`make_scan_list`
orders the usable points into a path for the controller.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .. import validation as v
from ..atomic import atomic_write_text
from ..exceptions import FileFormatError, InputError, ShapeMismatchError
from ..geometry import check_mesh, closest_face, default_tolerance_mm, visible_from
from ..pose import pose_parts

__all__ = [
    "AimResult",
    "aim",
    "visible_from",
    "default_tolerance_mm",
    "scan_order",
    "path_length",
    "ScanList",
    "make_scan_list",
    "read_scan_list",
]


@dataclass(frozen=True)
class AimResult:
    """Where to point one head, per structure point.

    Attributes
    ----------
    inputs : ndarray, shape (n, 2)
        Scanner inputs (X, Y) in the scanner's ``input_unit`` that aim the
        beam at each point; never clipped to the limits.
    ranges_mm : ndarray, shape (n,)
        Beam length from its origin (mirror) to the point, mm.
    origins : ndarray, shape (n, 3)
        Beam origin of each aim in the structure frame, mm (it moves with the
        mirror angles).
    directions : ndarray, shape (n, 3)
        Unit beam direction in the structure frame, from the head toward the point.
    incidence_deg : ndarray, shape (n,)
        Angle between the beam and the surface normal (0 = normal incidence,
        90 = grazing), degrees; NaN without normals or mesh. The normal's
        orientation does not matter.
    within_limits, visible, ok : ndarray of bool, shape (n,)
        ``ok = within_limits & visible & (incidence_deg <= max_incidence_deg)``
        (a NaN incidence does not count against a point; nor is a point at
        the beam origin ok).
    reasons : list of str
        Why each point is not ok ("" when it is).
    max_incidence_deg : float
    input_unit : str
    """

    inputs: np.ndarray
    ranges_mm: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    incidence_deg: np.ndarray
    within_limits: np.ndarray
    visible: np.ndarray
    ok: np.ndarray
    reasons: list
    max_incidence_deg: float = 75.0
    input_unit: str = "V"

    def __len__(self) -> int:
        return len(self.inputs)


def aim(
    scanner,
    pose,
    points,
    *,
    normals=None,
    mesh=None,
    max_incidence_deg: float = 75.0,
    tolerance_mm: float | None = None,
    engine: str = "auto",
) -> AimResult:
    """Inputs, beam geometry and usability of each structure point for one head.

    Parameters
    ----------
    scanner : Scanner
    pose : Pose or PoseResult
        Head to structure (anything with ``.rotation`` and ``.translation``).
    points : array_like, shape (n, 3)
        Points to measure, structure frame, mm.
    normals : array_like, shape (n, 3), optional
        Surface normal at each point (any length, any orientation). Without
        them but with a mesh, the normal of the nearest mesh triangle is used.
    mesh : TriangleMesh, optional
        Structure geometry; when given, points hidden behind it are flagged
        (needs VTK).
    max_incidence_deg : float
        Beyond this incidence a point is flagged as grazing.
    tolerance_mm : float, optional
        Visibility margin, see :func:`visible_from`.
    engine : {"auto", "vtk", "numpy"}
        Ray casting with VTK when installed ("auto"), or plain numpy.

    Returns
    -------
    AimResult

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Scanner, Pose
    >>> sc = Scanner.from_preset("zeng-1996")
    >>> pose = Pose(Rotation.identity(), [0.0, 0.0, -1000.0])  # head 1 m in front of z = 0, beam along +z
    >>> res = aim(sc, pose, [[0.0, 0.0, 0.0], [100.0, 50.0, 0.0], [900.0, 0.0, 0.0]], normals=[[0, 0, 1.0]] * 3)
    >>> (res.inputs[:2].round(4) + 0.0).tolist()
    [[0.0, 0.0], [-5.4545, 2.8624]]
    >>> res.incidence_deg.round(3).tolist(), res.ok.tolist()
    ([0.0, 6.158, 40.709], [True, True, False])
    >>> res.reasons[2]
    'outside the scanner limits: inputs (-40.7094, 0) deg'
    """
    p = v.as_points(points, "points")
    rot, t = pose_parts(pose)
    max_inc = v.non_negative(max_incidence_deg, "max_incidence_deg")
    if not max_inc <= 90.0:  # an angle of incidence is 0-90 degrees: more would accept every point unseen
        raise InputError(f"max_incidence_deg must be between 0 and 90 degrees; got {max_incidence_deg:g}")
    n = len(p)
    if mesh is not None:
        check_mesh(mesh)
    if normals is not None:
        nrm = v.as_points(normals, "normals")
        if len(nrm) != n:
            raise ShapeMismatchError(f"normals has {len(nrm)} rows for {n} points")
        length = np.linalg.norm(nrm, axis=1)
        # a zero normal (a node on no surface, kept by the user's choice) is aimed at without an incidence
        # check: one such point is never a reason to refuse the whole list
        has = length > 0
        nrm = np.where(has[:, None], nrm / np.where(has, length, 1.0)[:, None], np.nan)
    elif mesh is not None and n:
        faces, _ = closest_face(mesh, p, engine=engine)
        nrm = mesh.face_normals()[faces]
    else:
        nrm = None

    head_points = rot.inv().apply(p - t) if n else np.zeros((0, 3))
    inputs, ranges = scanner.inverse(head_points) if n else (np.zeros((0, 2)), np.zeros(0))
    s_head, u_head = scanner.rays(inputs) if n else (np.zeros((0, 3)), np.zeros((0, 3)))
    origins = t + rot.apply(s_head) if n else s_head
    directions = rot.apply(u_head) if n else u_head
    if nrm is not None:
        cosine = np.clip(np.abs(np.einsum("ij,ij->i", nrm, directions)), 0.0, 1.0)
        incidence = np.degrees(np.arccos(cosine))
    else:
        incidence = np.full(n, np.nan)
    within = scanner.within_limits(inputs) if n else np.zeros(0, bool)
    # A point on the mirror itself has no beam to it. (Points behind the head need
    # beam angles beyond 90 deg, far outside any scanner's limits: those catch them.)
    ahead = ranges > 0
    if mesh is not None and n:
        visible = visible_from(mesh, origins, p, tolerance_mm=tolerance_mm, engine=engine)
    else:
        visible = np.ones(n, dtype=bool)
    grazing = incidence > max_inc  # NaN compares False: no normal, no verdict
    ok = within & visible & ~grazing & ahead
    reasons = []
    for i in range(n):
        why = []
        if not within[i]:
            why.append(f"outside the scanner limits: inputs ({inputs[i, 0]:g}, {inputs[i, 1]:g}) {scanner.input_unit}")
        if not ahead[i]:
            why.append("at the beam origin")
        if not visible[i]:
            why.append("hidden behind the structure")
        if grazing[i]:
            why.append(f"grazing incidence {incidence[i]:.1f} deg > {max_inc:g} deg")
        reasons.append("; ".join(why))
    return AimResult(
        inputs=inputs,
        ranges_mm=ranges,
        origins=origins,
        directions=directions,
        incidence_deg=incidence,
        within_limits=within,
        visible=visible,
        ok=ok,
        reasons=reasons,
        max_incidence_deg=max_inc,
        input_unit=scanner.input_unit,
    )


# ---------------------------------------------------------------------- path order
def path_length(inputs, order=None) -> float:
    """Total Euclidean length of the path through ``inputs`` (in input units) in the given order."""
    x = v.as_inputs(inputs)
    if order is not None:
        x = x[np.asarray(order)]
    return float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum()) if len(x) > 1 else 0.0


def _rows(x: np.ndarray) -> list[np.ndarray]:
    """Rows for a serpentine sweep: grid rows where the points form them, horizontal strips otherwise.

    A new row starts where Y jumps by more than half the typical point spacing
    (median nearest-neighbour distance); a row taller than that spacing (scattered
    points) is cut into strips 3.5 spacings high (near the best strip height,
    about sqrt(3 / density), for uniformly scattered points).
    """
    dist, _ = cKDTree(x).query(x, k=2)
    spacing = float(np.median(dist[:, 1]))
    if spacing <= 0:  # many coincident inputs: fall back on the overall extent
        spacing = float(np.ptp(x, axis=0).max()) / max(np.sqrt(len(x)), 1.0) or 1.0
    order = np.argsort(x[:, 1], kind="stable")
    y = x[order, 1]
    rows = np.split(order, np.flatnonzero(np.diff(y) > 0.5 * spacing) + 1)
    out = []
    for r in rows:
        ry = x[r, 1]
        if np.ptp(ry) <= spacing:
            out.append(r)
            continue
        band = np.floor((ry - ry.min()) / (3.5 * spacing)).astype(np.int64)
        out.extend(r[band == b] for b in np.unique(band))
    return out


def _serpentine(x: np.ndarray, start_pos) -> np.ndarray:
    rows = _rows(x)
    best, best_len = None, np.inf
    for flip_rows in (False, True):
        rr = rows[::-1] if flip_rows else rows
        for first_left in (True, False):
            parts = []
            for k, r in enumerate(rr):
                r = r[np.argsort(x[r, 0], kind="stable")]
                left = first_left if k % 2 == 0 else not first_left
                parts.append(r if left else r[::-1])
            order = np.concatenate(parts)
            length = path_length(x, order)
            if start_pos is not None:
                length += float(np.linalg.norm(x[order[0]] - start_pos))
            if length < best_len:
                best, best_len = order, length
    return best


def _nearest(x: np.ndarray, first: int) -> np.ndarray:
    n = len(x)
    left = np.ones(n, dtype=bool)
    order = np.empty(n, dtype=np.int64)
    cur = first
    for k in range(n):
        order[k] = cur
        left[cur] = False
        if k == n - 1:
            break
        d = np.sum((x - x[cur]) ** 2, axis=1)
        d[~left] = np.inf
        cur = int(np.argmin(d))
    return order


def _two_opt(x: np.ndarray, order: np.ndarray, *, passes: int = 8) -> np.ndarray:
    """Open-path 2-opt: reverse order[i+1..j] when that shortens the path (best j for each i, vectorised)."""
    order = order.copy()
    n = len(order)
    for _ in range(passes):
        improved = False
        for i in range(n - 2):
            p = x[order]
            a, b = p[i], p[i + 1]
            c = p[i + 2 :]  # candidate ends j = i+2 .. n-1 of the reversed stretch
            d = p[i + 3 :]  # the point after each j (the last j has none)
            ab = np.linalg.norm(a - b)
            old = np.full(len(c), ab)
            new = np.linalg.norm(c - a, axis=1)
            old[:-1] += np.linalg.norm(c[:-1] - d, axis=1)
            new[:-1] += np.linalg.norm(d - b, axis=1)
            gain = old - new
            k = int(np.argmax(gain))
            if gain[k] > 1e-12 * (1.0 + old[k]):
                j = i + 2 + k
                order[i + 1 : j + 1] = order[i + 1 : j + 1][::-1].copy()
                improved = True
        if not improved:
            break
    return order


def scan_order(inputs, *, start=None, method: str = "auto") -> np.ndarray:
    """A short path through the scan points, in input space.

    Parameters
    ----------
    inputs : array_like, shape (n, 2)
        Scanner inputs of the points.
    start : array_like, shape (2,), optional
        Current mirror inputs; the path then starts near them.
    method : {"auto", "serpentine", "nearest"}
        ``serpentine`` sweeps rows of similar Y alternately left and right
        (best for grids; scattered points are swept in horizontal strips);
        ``nearest`` is greedy nearest neighbour, refined by 2-opt up to 1000
        points (irregular points); ``auto`` takes the shorter of the two
        (nearest neighbour only up to 5000 points).

    Returns
    -------
    ndarray of int, shape (n,)
        A permutation of ``range(n)``.

    Examples
    --------
    >>> grid = [[x, y] for y in (0.0, 1.0) for x in (0.0, 1.0, 2.0)]
    >>> scan_order(grid).tolist()
    [0, 1, 2, 5, 4, 3]
    """
    x = v.as_inputs(inputs)
    v.choice(method, "scan order method", ("auto", "serpentine", "nearest"))
    s = None if start is None else v.as_array(start, "start")
    if s is not None and s.shape != (2,):
        raise ShapeMismatchError(f"start must be two inputs (X, Y); got shape {s.shape}")
    n = len(x)
    if n <= 2:
        order = np.arange(n)
        if n == 2 and s is not None and np.linalg.norm(x[1] - s) < np.linalg.norm(x[0] - s):
            order = order[::-1]
        return order
    candidates = []
    if method in ("auto", "serpentine"):
        candidates.append(_serpentine(x, s))
    if method == "nearest" or (method == "auto" and n <= 5000):
        if s is None:  # start at a corner: the point of smallest X + Y
            first = int(np.argmin(x[:, 0] + x[:, 1]))
        else:
            first = int(np.argmin(np.sum((x - s) ** 2, axis=1)))
        order = _nearest(x, first)
        candidates.append(_two_opt(x, order) if n <= 1000 else order)

    def cost(o):
        c = path_length(x, o)
        return c + (0.0 if s is None else float(np.linalg.norm(x[o[0]] - s)))

    return min(candidates, key=cost)


# ---------------------------------------------------------------------- scan list
_HEADER = ("order", "point_id", "vx", "vy")


@dataclass(frozen=True)
class ScanList:
    """Ordered scanner inputs for one head, ready for a controller.

    Attributes
    ----------
    point_ids : list of str
        Measurement point of each step, in scan order.
    inputs : ndarray, shape (n, 2)
        Scanner inputs (X, Y) of each step in ``input_unit``.
    input_unit : str
    skipped : dict
        Points left out, mapped to the reason (from :attr:`AimResult.reasons`).
    placement_id : str or None
        The placement it was aimed for (``sldv aim`` records it; ``sldv scan`` refuses another).
    campaign : str or None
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
        """Write :meth:`to_csv` atomically."""

        atomic_write_text(Path(path), self.to_csv())


def make_scan_list(aim_result: AimResult, point_ids=None, *, start=None, method: str = "auto") -> ScanList:
    """The ok points of an :class:`AimResult`, in path order (see :func:`scan_order`).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from sldv_core import Scanner, Pose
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
    """Read a scan list CSV written by :meth:`ScanList.to_csv` (rows are taken in ``order``)."""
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
