"""Aiming a posed head at structure points, and the scan list that results.

docs/models.md section 3: the inverse scanner model turns a structure point into the
inputs that aim the beam at it for a given pose. :func:`aim` also reports the
beam direction and range, the incidence angle on the surface, whether the
point is inside the scanner's limits and whether the structure hides it (ray
casting with VTK, imported only when a mesh is given). :func:`make_scan_list`
orders the usable points into a path for the controller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from .. import validation as v
from ..exceptions import InputError, ShapeMismatchError
from ..geometry import TriangleMesh, check_mesh, closest_face, default_tolerance_mm, visible_from
from ..pose import Pose, PoseResult, Scanner, pose_parts

__all__ = [
    "AimResult",
    "aim",
    "visible_from",
    "default_tolerance_mm",
    "scan_order",
    "path_length",
]


@dataclass(frozen=True)
class AimResult:
    """Where to point one head, per structure point, as :func:`aim` gives it.

    Parameters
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
    within_limits : ndarray of bool, shape (n,)
        The inputs are inside the scanner's limits.
    visible : ndarray of bool, shape (n,)
        No part of the mesh hides the point from its beam origin (all True without a mesh).
    ok : ndarray of bool, shape (n,)
        ``ok = within_limits & visible & (incidence_deg <= max_incidence_deg)``
        (a NaN incidence does not count against a point; a point at the beam
        origin is never ok).
    reasons : list of str
        Why each point is not ok ("" when it is).
    max_incidence_deg : float
        The incidence limit applied, degrees.
    input_unit : str
        Unit of ``inputs`` (the scanner's: "V" or "deg").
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


#: Points per block of the visibility check (each block reports progress).
_BLOCK = 50_000


def aim(
    scanner: Scanner,
    pose: Pose | PoseResult,
    points: ArrayLike,
    *,
    normals: ArrayLike | None = None,
    mesh: TriangleMesh | None = None,
    max_incidence_deg: float = 75.0,
    tolerance_mm: float | None = None,
    engine: str = "auto",
    progress: Callable[[int, int], None] | None = None,
) -> AimResult:
    """Aim one head at structure points: the inputs, beam geometry and usability of each.

    Parameters
    ----------
    scanner : Scanner
        The head's scanner model, which turns head-frame points into inputs.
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
    progress : callable, optional
        ``progress(k, n)`` after each block of the visibility check (the long part on a large
        list): ``k`` of the ``n`` points done.

    Returns
    -------
    AimResult
        Per point: the inputs, beam origin, direction and range, the incidence, and whether
        (or why not) the point can be measured.

    Raises
    ------
    InputError
        ``max_incidence_deg`` outside 0-90, a malformed pose, points or mesh.
    ShapeMismatchError
        ``normals`` not one row per point.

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
        nrm = mesh.face_normals(faces)  # only the triangles used, not the whole mesh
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
        visible = np.empty(n, dtype=bool)
        for a in range(0, n, _BLOCK):  # in blocks, so that a long list shows its progress
            b = min(a + _BLOCK, n)
            visible[a:b] = visible_from(mesh, origins[a:b], p[a:b], tolerance_mm=tolerance_mm, engine=engine)
            if progress is not None:
                progress(b, n)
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
def path_length(inputs: ArrayLike, order: ArrayLike | None = None) -> float:
    """Compute the length of the mirrors' path through scan points.

    Parameters
    ----------
    inputs : array_like, shape (n, 2)
        Scanner inputs of the points.
    order : array_like of int, shape (n,), optional
        The visiting order, indices into ``inputs`` (as :func:`scan_order` gives); the given
        order when None.

    Returns
    -------
    float
        Sum of the Euclidean steps between consecutive points, in input units.

    Examples
    --------
    >>> path_length([[0, 0], [3, 4], [3, 0]]), path_length([[0, 0], [3, 4], [3, 0]], [0, 2, 1])
    (9.0, 7.0)
    """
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


def scan_order(inputs: ArrayLike, *, start: ArrayLike | None = None, method: str = "auto") -> np.ndarray:
    """Order scan points into a short path in input space.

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
