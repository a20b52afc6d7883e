"""The search behind :func:`sldv_core.planning.plan_placements`: candidates, views, scores, exchange.

A *view* is what one head at one position, aimed at one point, would see of
the measurement points: which points it can measure (inside the scanner's
limits, not hidden by the mesh, within the incidence limit), the line of
sight ``e`` to each, the predicted pose covariance from the registration
targets it can see, and the resulting variance of each reading (LDV noise
plus the pose term of the fusion model, :mod:`sldv_core.fusion`).

A *set* of views is scored per point exactly as :func:`sldv_core.fuse`
propagates uncertainty: ``A = (E^T W E)^-1 E^T W`` with ``W`` the LDV weights,
covariance ``A diag(var) A^T``. The score is lexicographic (docs/planning.md):
points covered first (seen by >= 3 heads, condition <= max_condition), then
the mean predicted 1-sigma over the covered points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry import visible_from
from ..pose import Pose, Scanner, pose_crb

MIN_TARGETS = 4


# ---------------------------------------------------------------------------- poses
def look_at(scanner: Scanner, position: np.ndarray, aim: np.ndarray) -> Pose:
    """Pose of a head at ``position`` whose zero-input beam points at ``aim``, upright (no roll).

    The head frame's "up" is chosen so that the zero-input beam is turned
    without roll: for the chen-zhu-2016 preset this is the head's z' axis
    kept in the vertical plane through the beam.
    """
    _, u0 = scanner.rays(np.zeros((1, 2)))
    u0 = u0[0]
    b = aim - position
    b = b / np.linalg.norm(b)

    # A frame (x = -b, y horizontal, z up-ish) in the structure, and the same built on -u0 in the head.
    def frame(fwd, up):
        x = -fwd
        y = np.cross(up, fwd)
        if np.linalg.norm(y) < 1e-9:
            y = np.cross([0.0, 1.0, 0.0], fwd)
        y /= np.linalg.norm(y)
        return np.stack([x, y, np.cross(x, y)], axis=1)

    up_s = np.array([0.0, 0.0, 1.0])
    # The head's "up" for its home beam: z' for chen-zhu (beam -x'), -y for zeng (beam +z; y is down-ish).
    up_h = np.array([0.0, 0.0, 1.0]) if abs(u0[2]) < 0.99 else np.array([0.0, -1.0, 0.0])
    rot = frame(b, up_s) @ frame(u0, up_h).T
    return Pose(Rotation.from_matrix(rot), np.asarray(position, float).copy())


def half_field_of_view_deg(scanner: Scanner) -> float:
    """Smallest angle between the zero-input beam and the beam at the middle of each input limit."""
    lim = np.asarray(scanner.input_limits)
    probes = np.array([[lim[0, 0], 0.0], [lim[0, 1], 0.0], [0.0, lim[1, 0]], [0.0, lim[1, 1]]])
    probes = np.clip(probes, lim[:, 0], lim[:, 1])
    _, u = scanner.rays(np.vstack([np.clip([[0.0, 0.0]], lim[:, 0], lim[:, 1]), probes]))
    cos = np.clip(u[1:] @ u[0], -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).min())


# ---------------------------------------------------------------------------- context
@dataclass
class Context:
    scanner: Scanner
    mesh: object  # TriangleMesh or None
    points: np.ndarray
    normals: np.ndarray | None
    max_incidence_deg: float
    max_condition: float
    targets: np.ndarray | None  # (m, 3)
    input_sigma: float
    ldv_sigma_mm_s: float
    velocity_rms_mm_s: float
    tolerance_mm: float | None
    engine: str
    n_evaluated: int = 0


@dataclass
class Views:
    """Per head (rows) and point (columns)."""

    poses: list
    aims: np.ndarray  # (M, 3)
    ok: np.ndarray  # (M, n) bool
    e: np.ndarray  # (M, n, 3) unit, point toward head
    incidence: np.ndarray  # (M, n) deg (NaN without normals)
    inputs: np.ndarray  # (M, n, 2)
    reason: np.ndarray  # (M, n) int code: 0 ok, 1 limits, 2 hidden, 3 grazing, 4 at origin
    var: np.ndarray  # (M, n) variance of each reading (mm/s)^2
    pose_cov: list  # (6, 6) or None per head
    targets_seen: list  # index arrays into ctx.targets
    target_inputs: list  # (k, 2) per head

    def take(self, idx) -> Views:
        idx = list(idx)
        return Views(
            [self.poses[i] for i in idx],
            self.aims[idx],
            self.ok[idx],
            self.e[idx],
            self.incidence[idx],
            self.inputs[idx],
            self.reason[idx],
            self.var[idx],
            [self.pose_cov[i] for i in idx],
            [self.targets_seen[i] for i in idx],
            [self.target_inputs[i] for i in idx],
        )

    @staticmethod
    def concat(parts) -> Views:
        parts = [p for p in parts if len(p.poses)]
        return Views(
            sum((p.poses for p in parts), []),
            np.concatenate([p.aims for p in parts]),
            np.concatenate([p.ok for p in parts]),
            np.concatenate([p.e for p in parts]),
            np.concatenate([p.incidence for p in parts]),
            np.concatenate([p.inputs for p in parts]),
            np.concatenate([p.reason for p in parts]),
            np.concatenate([p.var for p in parts]),
            sum((p.pose_cov for p in parts), []),
            sum((p.targets_seen for p in parts), []),
            sum((p.target_inputs for p in parts), []),
        )


def _sees(ctx: Context, poses, pts: np.ndarray, normals):
    """Inputs, directions, incidence, reason codes for each pose and point (one visibility call)."""
    m, n = len(poses), len(pts)
    inputs = np.empty((m, n, 2))
    origins = np.empty((m, n, 3))
    dirs = np.empty((m, n, 3))
    ranges = np.empty((m, n))
    for k, pose in enumerate(poses):
        q = pose.rotation.inv().apply(pts - pose.translation)
        x, r = ctx.scanner.inverse(q)
        s, u = ctx.scanner.rays(x)
        inputs[k], ranges[k] = x, r
        origins[k] = pose.translation + pose.rotation.apply(s)
        dirs[k] = pose.rotation.apply(u)
    within = ctx.scanner.within_limits(inputs.reshape(-1, 2)).reshape(m, n)
    if normals is not None:
        cos = np.clip(np.abs(np.einsum("nj,knj->kn", normals, dirs)), 0.0, 1.0)
        inc = np.degrees(np.arccos(cos))
        grazing = inc > ctx.max_incidence_deg
    else:
        inc = np.full((m, n), np.nan)
        grazing = np.zeros((m, n), bool)
    ahead = ranges > 0
    reason = np.zeros((m, n), np.int8)
    reason[grazing] = 3
    reason[~within] = 1
    reason[~ahead] = 4
    visible = np.ones((m, n), bool)
    test = reason == 0
    if ctx.mesh is not None and test.any():
        visible[test] = visible_from(
            ctx.mesh,
            origins[test],
            np.broadcast_to(pts, (m, n, 3))[test],
            tolerance_mm=ctx.tolerance_mm,
            engine=ctx.engine,
        )
        reason[~visible] = 2
    return inputs, -dirs, inc, reason


def reading_variance(ctx: Context, e: np.ndarray, pose_cov) -> np.ndarray:
    """LDV variance plus the pose term ``v^T Cov(e) v`` for isotropic motion of the given rms."""
    var = np.full(e.shape[:-1], ctx.ldv_sigma_mm_s**2)
    if pose_cov is not None and ctx.velocity_rms_mm_s > 0:
        cw = pose_cov[:3, :3]
        # trace([e]x Cw [e]x^T) = tr(Cw) - e^T Cw e for a unit e; motion M = (a^2 / 3) I.
        tr = np.trace(cw) - np.einsum("...i,ij,...j->...", e, cw, e)
        var = var + ctx.velocity_rms_mm_s**2 / 3.0 * tr
    return var


def views_for_poses(ctx: Context, poses, aims, pose_covs=None) -> Views:
    """Views of heads at the given poses; pose covariance predicted unless given (None: predict)."""
    ctx.n_evaluated += len(poses)
    inputs, e, inc, reason = _sees(ctx, poses, ctx.points, ctx.normals)
    m = len(poses)
    seen, t_inputs, covs = [], [], []
    if ctx.targets is not None and m:
        t_in, _, _, t_reason = _sees(ctx, poses, ctx.targets, None)
        for k in range(m):
            idx = np.flatnonzero(t_reason[k] == 0)
            seen.append(idx)
            t_inputs.append(t_in[k, idx])
    else:
        seen = [np.zeros(0, np.int64)] * m
        t_inputs = [np.zeros((0, 2))] * m
    var = np.empty(inc.shape)
    for k in range(m):
        cov = None if pose_covs is None else pose_covs[k]
        if cov is None and ctx.targets is not None and len(seen[k]) >= MIN_TARGETS:
            cov = pose_crb(ctx.scanner, poses[k], ctx.targets[seen[k]], t_inputs[k], ctx.input_sigma)
        covs.append(cov)
        var[k] = reading_variance(ctx, e[k], cov)
    return Views(
        list(poses),
        np.asarray(aims, float).reshape(m, 3),
        reason == 0,
        e,
        inc,
        inputs,
        reason,
        var,
        covs,
        seen,
        t_inputs,
    )


def views_at(ctx: Context, positions: np.ndarray, aims: np.ndarray) -> Views:
    poses = [look_at(ctx.scanner, p, a) for p, a in zip(positions, aims)]
    return views_for_poses(ctx, poses, aims)


def feasible(ctx: Context, views: Views) -> np.ndarray:
    """Heads that see at least one point and, with targets, can be registered (>= 4 targets)."""
    ok = views.ok.any(axis=1)
    if ctx.targets is not None:
        ok &= np.array([c is not None for c in views.pose_cov], bool)
    return ok


# ---------------------------------------------------------------------------- scoring
# Symmetric 3x3 matrices are kept as their 6 components (xx, yy, zz, xy, xz, yz) on the first axis,
# shape (6, sets, points): contiguous planes make the batched algebra several times faster than
# (sets, points, 3, 3) stacks through LAPACK.
XX, YY, ZZ, XY, XZ, YZ = range(6)


def _outer6(e: np.ndarray) -> np.ndarray:
    """e e^T of unit vectors (..., 3) as (6, ...)."""
    x, y, z = e[..., 0], e[..., 1], e[..., 2]
    return np.stack([x * x, y * y, z * z, x * y, x * z, y * z])


def full3(a6: np.ndarray) -> np.ndarray:
    """(6, ...) components to (..., 3, 3) matrices."""
    out = np.empty(a6.shape[1:] + (3, 3))
    for (i, j), c in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)), range(6)):
        out[..., i, j] = out[..., j, i] = a6[c]
    return out


@dataclass
class Moments:
    """Per-point sums over a set of heads: sum ok e e^T / s^2, sum ok var e e^T / s^4, unweighted, counts.

    Arrays have shape (6, sets, n) (``count``: (sets, n)): one set from :meth:`of`, a batch from :meth:`plus`
    with an index array.
    """

    n_w: np.ndarray
    b: np.ndarray
    n_u: np.ndarray
    count: np.ndarray

    @staticmethod
    def of(ctx: Context, views: Views, idx) -> Moments:
        n = views.ok.shape[1]
        m = Moments(np.zeros((6, 1, n)), np.zeros((6, 1, n)), np.zeros((6, 1, n)), np.zeros((1, n)))
        for k in idx:
            m = m.plus(ctx, views, [k])
        return m

    def plus(self, ctx: Context, views: Views, k) -> Moments:
        """Add the heads ``k`` (index array, one per set of the result) to this set (or these sets)."""
        k = np.asarray(k).reshape(-1)
        ok = views.ok[k].astype(float)  # (P, n)
        ee = _outer6(views.e[k]) * ok  # (6, P, n)
        w = 1.0 / ctx.ldv_sigma_mm_s**2
        return Moments(self.n_w + w * ee, self.b + (w * w) * views.var[k] * ee, self.n_u + ee, self.count + ok)


def _det6(a) -> np.ndarray:
    return (
        a[XX] * (a[YY] * a[ZZ] - a[YZ] ** 2)
        - a[XY] * (a[XY] * a[ZZ] - a[YZ] * a[XZ])
        + a[XZ] * (a[XY] * a[YZ] - a[YY] * a[XZ])
    )


def _inv6(a) -> np.ndarray:
    """Inverse of symmetric 3x3 matrices by cofactors, in components."""
    inv = np.stack(
        [
            a[YY] * a[ZZ] - a[YZ] ** 2,
            a[XX] * a[ZZ] - a[XZ] ** 2,
            a[XX] * a[YY] - a[XY] ** 2,
            a[XZ] * a[YZ] - a[XY] * a[ZZ],
            a[XY] * a[YZ] - a[XZ] * a[YY],
            a[XY] * a[XZ] - a[XX] * a[YZ],
        ]
    )
    return inv / _det6(a)


def _eig_extremes(a) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest eigenvalue of symmetric 3x3 matrices in components (closed form, trigonometric)."""
    q = (a[XX] + a[YY] + a[ZZ]) / 3.0
    p1 = a[XY] ** 2 + a[XZ] ** 2 + a[YZ] ** 2
    p2 = (a[XX] - q) ** 2 + (a[YY] - q) ** 2 + (a[ZZ] - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b = np.stack([(a[XX] - q) / safe, (a[YY] - q) / safe, (a[ZZ] - q) / safe, a[XY] / safe, a[XZ] / safe, a[YZ] / safe])
    r = np.clip(_det6(b) / 2.0, -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    hi = np.where(p > 0, q + 2.0 * p * np.cos(phi), q)
    lo = np.where(p > 0, q + 2.0 * p * np.cos(phi + 2.0 * math.pi / 3.0), q)
    return lo, hi


def coverage(ctx: Context, mom: Moments):
    """Per set and point: covered (>= 3 heads, condition <= max_condition) and the condition number."""
    cnt = mom.count
    lo, hi = _eig_extremes(mom.n_u)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.sqrt(np.where(lo > 1e-12 * hi, hi / lo, np.inf))
    cond = np.where(cnt >= 3, cond, np.inf)
    return (cnt >= 3) & (cond <= ctx.max_condition), cond


def _sigma(mom: Moments, covered: np.ndarray):
    """Inverse of the weighted normal matrix and the predicted sigma: sqrt(trace(N^-1 B N^-1) / 3)."""
    eye = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]).reshape((6,) + (1,) * covered.ndim)
    inv = _inv6(np.where(covered, mom.n_w, eye))
    i, b = inv, mom.b
    # trace(I B I) = sum of (I I) o B, both symmetric
    tr = (
        (i[XX] ** 2 + i[XY] ** 2 + i[XZ] ** 2) * b[XX]
        + (i[XY] ** 2 + i[YY] ** 2 + i[YZ] ** 2) * b[YY]
        + (i[XZ] ** 2 + i[YZ] ** 2 + i[ZZ] ** 2) * b[ZZ]
        + 2.0
        * (
            (i[XX] * i[XY] + i[XY] * i[YY] + i[XZ] * i[YZ]) * b[XY]
            + (i[XX] * i[XZ] + i[XY] * i[YZ] + i[XZ] * i[ZZ]) * b[XZ]
            + (i[XY] * i[XZ] + i[YY] * i[YZ] + i[YZ] * i[ZZ]) * b[YZ]
        )
    )
    sigma = np.where(covered, np.sqrt(np.clip(tr, 0.0, None) / 3.0), np.nan)
    return inv, sigma


def evaluate(ctx: Context, mom: Moments):
    """For one set: covered (n,), condition (n,), covariance (n, 3, 3), sigma (n,)."""
    covered, cond = coverage(ctx, mom)
    inv, sigma = _sigma(mom, covered)
    i3, b3 = full3(inv[:, 0]), full3(mom.b[:, 0])
    cov = i3 @ b3 @ i3
    return covered[0], cond[0], cov, sigma[0]


def score(ctx: Context, mom: Moments, key: str = "sigma") -> tuple[np.ndarray, np.ndarray]:
    """(covered count, second key), batched over leading axes; smaller second keys are better.

    ``key="sigma"``: the mean predicted sigma over the covered points (the objective's second
    term). ``key="seen"``: minus the (point, head) sightings counted up to 3 per point, the
    search's first phase: it climbs towards coverage where the count of covered points is flat
    (no single exchange covers a point that needs two more heads).
    """
    covered, _ = coverage(ctx, mom)
    if key == "seen":
        return covered.sum(axis=-1), -np.minimum(mom.count, 3).sum(axis=-1).astype(float)
    _, sigma = _sigma(mom, covered)
    n_cov = covered.sum(axis=-1)
    with np.errstate(invalid="ignore"):
        mean = np.where(n_cov > 0, np.nansum(sigma, axis=-1) / np.maximum(n_cov, 1), np.inf)
    return n_cov, mean


def better(a: tuple, b: tuple, rel: float = 1e-9) -> bool:
    """Lexicographic: more points covered, then a smaller second key (beyond a relative tolerance)."""
    if a[0] != b[0]:
        return a[0] > b[0]
    return a[1] < b[1] - rel * abs(b[1])


def best_in_batch(n_cov: np.ndarray, mean: np.ndarray) -> int:
    order = np.lexsort((mean, -n_cov))
    return int(order[0])


# ---------------------------------------------------------------------------- candidates
def fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (1.0 + 5**0.5) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def in_rooms(p: np.ndarray, rooms: np.ndarray) -> np.ndarray:
    """rooms: (r, 2, 3) boxes."""
    inside = (p[:, None, :] >= rooms[None, :, 0]) & (p[:, None, :] <= rooms[None, :, 1])
    return inside.all(axis=2).any(axis=1)


def candidates(
    centre, standoff, rooms, structure_box, *, n_directions: int, n_radii: int, n_grid: int, max_candidates: int, rng
) -> np.ndarray:
    """Positions inside the rooms, at a standoff in range from ``centre``, outside the structure's box."""
    smin, smax = standoff
    radii = np.linspace(smin, smax, n_radii) if smax > smin else np.array([smin])
    dirs = fibonacci_sphere(n_directions)
    shell = (centre + radii[:, None, None] * dirs[None]).reshape(-1, 3)
    grids = []
    for lo, hi in rooms:
        span = hi - lo
        vol = np.prod(np.where(span > 0, span, 1.0))
        h = (vol / max(n_grid, 1)) ** (1.0 / max(int((span > 0).sum()), 1))
        axes = [
            np.linspace(lo[i], hi[i], max(1, int(round(span[i] / h)) + 1)) if span[i] > 0 else np.array([lo[i]])
            for i in range(3)
        ]
        grids.append(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3))
    pos = np.concatenate([shell] + grids)
    d = np.linalg.norm(pos - centre, axis=1)
    keep = (d >= smin * (1 - 1e-9)) & (d <= smax * (1 + 1e-9)) & in_rooms(pos, rooms)
    keep &= ~np.all((pos >= structure_box[0]) & (pos <= structure_box[1]), axis=1)
    pos = pos[keep]
    if len(pos) > max_candidates:
        pos = pos[np.sort(rng.choice(len(pos), max_candidates, replace=False))]
    return pos


def spread_subset(points: np.ndarray, normals, k: int, bounds: np.ndarray):
    """Indices of ``k`` points spread by farthest-point sampling over position and normal; None if n <= k."""
    n = len(points)
    if k <= 0 or n <= k:
        return None
    diag = float(np.linalg.norm(bounds[1] - bounds[0])) or 1.0
    feat = points if normals is None else np.hstack([points, 0.5 * diag * normals])
    chosen = np.empty(k, np.int64)
    chosen[0] = 0
    d = np.linalg.norm(feat - feat[0], axis=1)
    for i in range(1, k):
        j = int(np.argmax(d))
        chosen[i] = j
        d = np.minimum(d, np.linalg.norm(feat - feat[j], axis=1))
    return np.sort(chosen)


# ---------------------------------------------------------------------------- search
def spread_start(views: Views, pool: np.ndarray, centre: np.ndarray, k: int, fixed_dirs) -> list:
    """Farthest-point sampling of directions from the centre: a well-spread first guess."""
    dirs = views.aims[pool] * 0 + np.array([p.translation for p in (views.poses[i] for i in pool)]) - centre
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    chosen = []
    ref = list(fixed_dirs)
    seen = views.ok[pool].sum(axis=1)
    for _ in range(k):
        if ref:
            sep = np.min(np.stack([np.arccos(np.clip(dirs @ r, -1, 1)) for r in ref]), axis=0)
        else:
            sep = seen.astype(float)
        sep[chosen] = -np.inf
        j = int(np.argmax(sep))
        chosen.append(j)
        ref.append(dirs[j])
    return [int(pool[j]) for j in chosen]


def exchange(
    ctx: Context,
    views: Views,
    fixed_mom: Moments,
    start: list,
    pool: np.ndarray,
    max_rounds: int = 12,
    key: str = "sigma",
) -> tuple[list, tuple]:
    """1-exchange local search over the candidate pool: each slot in turn takes the best candidate."""
    cur = list(start)
    n_cov, mean = score(ctx, _mom_of(ctx, views, fixed_mom, cur), key)
    cur_score = (int(n_cov[0]), float(mean[0]))
    for _ in range(max_rounds):
        improved = False
        for s in range(len(cur)):
            others = cur[:s] + cur[s + 1 :]
            base = _mom_of(ctx, views, fixed_mom, others)
            n_cov, mean = batch_scores(ctx, views, base, pool, key)
            mask = np.isin(pool, others)
            n_cov = np.where(mask, -1, n_cov)
            j = best_in_batch(n_cov, mean)
            cand = (int(n_cov[j]), float(mean[j]))
            if int(pool[j]) != cur[s] and better(cand, cur_score):
                cur[s] = int(pool[j])
                cur_score = cand
                improved = True
        if not improved:
            break
    return cur, cur_score


def batch_scores(ctx: Context, views: Views, base: Moments, pool: np.ndarray, key: str = "sigma"):
    """Scores of ``base`` plus each head of ``pool``, in chunks that keep the temporaries small."""
    n = views.ok.shape[1]
    chunk = max(1, 100_000 // max(n, 1))
    n_cov = np.empty(len(pool), np.int64)
    mean = np.empty(len(pool))
    for lo in range(0, len(pool), chunk):
        part = pool[lo : lo + chunk]
        n_cov[lo : lo + chunk], mean[lo : lo + chunk] = score(ctx, base.plus(ctx, views, part), key)
    return n_cov, mean


def _mom_of(ctx, views, fixed_mom: Moments, idx) -> Moments:
    m = fixed_mom
    for k in idx:
        m = m.plus(ctx, views, [k])
    return m


def refine(ctx, fixed_mom, chosen, centre, standoff, rooms, bounds, step: float, max_halvings: int) -> list:
    """Pattern search on each new head's position (6 axis moves, step halved when none helps), then re-aim."""
    smin, smax = standoff
    moves = np.vstack([np.eye(3), -np.eye(3)])

    def others_mom(skip):
        m = fixed_mom
        for j, vw in enumerate(chosen):
            if j != skip:
                m = m.plus(ctx, vw, [0])
        return m

    def total_score():
        n_cov, mean = score(ctx, others_mom(-1))
        return int(n_cov[0]), float(mean[0])

    cur = total_score()
    halvings, passes = 0, 0
    while halvings <= max_halvings and passes < 60:
        passes += 1
        improved = False
        for k in range(len(chosen)):
            pos = chosen[k].poses[0].translation
            trial = pos + step * moves
            d = np.linalg.norm(trial - centre, axis=1)
            keep = (d >= smin) & (d <= smax) & in_rooms(trial, rooms)
            keep &= ~np.all((trial >= bounds[0]) & (trial <= bounds[1]), axis=1)
            if not keep.any():
                continue
            trial = trial[keep]
            vw = views_at(ctx, trial, np.broadcast_to(chosen[k].aims[0], trial.shape))
            okh = np.flatnonzero(feasible(ctx, vw))
            if not len(okh):
                continue
            n_cov, mean = batch_scores(ctx, vw, others_mom(k), okh)
            j = best_in_batch(n_cov, mean)
            cand = (int(n_cov[j]), float(mean[j]))
            if better(cand, cur):
                chosen[k] = vw.take([okh[j]])
                cur = cand
                improved = True
        if not improved:
            step /= 2
            halvings += 1
    # Aim each new head at the middle of what it sees: the inputs then straddle zero.
    for k in range(len(chosen)):
        ok = chosen[k].ok[0]
        if not ok.any():
            continue
        aim = ctx.points[ok].mean(axis=0)
        vw = views_at(ctx, chosen[k].poses[0].translation[None], aim[None])
        if not feasible(ctx, vw)[0]:
            continue
        n_cov, mean = batch_scores(ctx, vw, others_mom(k), np.array([0]))
        cand = (int(n_cov[0]), float(mean[0]))
        if not better(cur, cand):
            chosen[k] = vw
            cur = cand
    return chosen
