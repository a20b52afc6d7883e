"""Global initialisation of a head pose without range guesses.

The head is a non-central camera, so the classical P3P does not apply as is.
For a triple of targets (i, j, k) we search the range ``t`` of target i along
its ray: for each ``t`` the ranges of j and k follow from the two known
distances (each a quadratic, so two branches), and the third distance must
match. That leaves a 1-D root-finding problem on an interval that the
discriminants fix exactly, solved for many triples at once by sampling and
vectorised bisection. Every root gives a pose (Kabsch on the three points);
the candidate that explains the most targets best (a trimmed cost, so bad
targets do not vote) wins.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
from itertools import combinations

import numpy as np

_GRID = 96
_BISECT = 8
_MAX_TRIPLES = 16


@lru_cache(maxsize=64)
def _triple_pool(n: int, seed: int) -> np.ndarray:
    """All triples for few targets, else up to 64 distinct random ones (fixed per n and seed)."""
    if n <= 8:
        return np.array(list(combinations(range(n), 3)))
    rng = np.random.default_rng(seed)
    tri = np.sort(np.argsort(rng.random((200, n)), axis=1)[:, :3], axis=1)
    _, first = np.unique((tri[:, 0] * n + tri[:, 1]) * n + tri[:, 2], return_index=True)
    pool = tri[np.sort(first)][:64]
    pool.flags.writeable = False
    return pool


def choose_triples(points: np.ndarray, *, max_triples: int = _MAX_TRIPLES, seed: int = 0) -> np.ndarray:
    """Well-shaped, varied triples of target indices, shape (m, 3)."""
    tri = _triple_pool(len(points), seed)
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max(
        np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1), np.linalg.norm(c - b, axis=1)]), axis=0
    )
    shape = area / np.maximum(longest**2, 1e-300)  # 0 for collinear, 0.43 for equilateral
    keep = shape > 0.02 * shape.max()
    tri, shape = tri[keep], shape[keep]
    if len(tri) > max_triples:
        best = int(np.argmax(shape))
        rest = [k for k in range(len(tri)) if k != best][: max_triples - 1]
        tri = tri[[best] + rest]
    return tri


@dataclass(frozen=True)
class _Triples:
    """What the root search of each target triple (i, j, k) needs: the three rays and the three distances.

    ``s*`` are the ray origins and ``u*`` the unit directions of targets i, j
    and k in the head frame, shape (m, 3); ``D*`` the distances between the
    targets' coordinates, shape (m,). One object instead of nine arrays passed
    side by side through every stage of the search.
    """

    si: np.ndarray
    ui: np.ndarray
    sj: np.ndarray
    uj: np.ndarray
    sk: np.ndarray
    uk: np.ndarray
    Dij: np.ndarray
    Dik: np.ndarray
    Djk: np.ndarray

    def take(self, rows) -> _Triples:
        """The triples ``rows`` (indices, repeated or not), in that order."""
        return _Triples(*(getattr(self, f.name)[rows] for f in fields(self)))


def _interval(a0: np.ndarray, ui: np.ndarray, sb: np.ndarray, ub: np.ndarray, D: np.ndarray):
    """Interval of t where the point a0 + t ui lies within distance D of ray (sb, ub)."""
    w0 = a0 - sb
    # |w|^2 - (w.ub)^2 <= D^2 with w = w0 + t ui, a quadratic in t
    uu = 1.0 - np.einsum("...j,...j->...", ui, ub) ** 2
    wu = np.einsum("...j,...j->...", w0, ui) - np.einsum("...j,...j->...", w0, ub) * np.einsum("...j,...j->...", ui, ub)
    ww = np.einsum("...j,...j->...", w0, w0) - np.einsum("...j,...j->...", w0, ub) ** 2 - D**2
    disc = wu**2 - uu * ww
    ok = (disc >= 0) & (uu > 1e-14)
    root = np.sqrt(np.where(ok, disc, 0.0))
    uu_safe = np.where(uu > 1e-14, uu, 1.0)
    return (-wu - root) / uu_safe, (-wu + root) / uu_safe, ok


def _third_distance(t, tr: _Triples):
    """f(t) on the four branches, shape t.shape + (4,), with validity mask."""
    A = tr.si[..., None, :] + t[..., None] * tr.ui[..., None, :]
    out = []
    pts = []
    valid = []
    for sb, ub, D in ((tr.sj, tr.uj, tr.Dij), (tr.sk, tr.uk, tr.Dik)):
        w = A - sb[..., None, :]
        wu = np.einsum("...j,...j->...", w, ub[..., None, :])
        disc = wu**2 - np.einsum("...j,...j->...", w, w) + D[..., None] ** 2
        root = np.sqrt(np.maximum(disc, 0.0))
        Ls = (wu - root, wu + root)
        pts.append([sb[..., None, :] + L[..., None] * ub[..., None, :] for L in Ls])
        valid.append([(disc >= -1e-9 * D[..., None] ** 2) & (L > 0) for L in Ls])
    for bj in range(2):
        for bk in range(2):
            d = pts[0][bj] - pts[1][bk]
            out.append(np.einsum("...j,...j->...", d, d) - tr.Djk[..., None] ** 2)
    f = np.stack(out, axis=-1)
    ok = np.stack([valid[0][bj] & valid[1][bk] for bj in range(2) for bk in range(2)], axis=-1)
    return f, ok, A, pts


def _on_branch(t, sign_j, sign_k, tr: _Triples):
    """f(t) on one branch per root (t, signs and ``tr`` of m roots), with the three head points."""
    A = tr.si + t[:, None] * tr.ui
    out = []
    for sb, ub, D, sign in ((tr.sj, tr.uj, tr.Dij, sign_j), (tr.sk, tr.uk, tr.Dik, sign_k)):
        w = A - sb
        wu = np.einsum("ij,ij->i", w, ub)
        disc = wu**2 - np.einsum("ij,ij->i", w, w) + D**2
        L = wu + sign * np.sqrt(np.maximum(disc, 0.0))
        out.append(sb + L[:, None] * ub)
    d = out[0] - out[1]
    return np.einsum("ij,ij->i", d, d) - tr.Djk**2, A, out[0], out[1]


_REFINE = 25  # odd: the midpoint (a branch join at the ends) is always sampled


def _near_zero_extrema(f):
    """Interior samples where |f| has a local minimum that could dip through zero between samples."""
    d = np.diff(f, axis=1)
    c = f[:, 1:-1]
    same = (np.sign(f[:, :-2]) == np.sign(c)) & (np.sign(f[:, 2:]) == np.sign(c))
    ext = (np.sign(d[:, :-1]) != np.sign(d[:, 1:])) & same
    ext &= np.abs(c) < np.minimum(np.abs(f[:, :-2]), np.abs(f[:, 2:]))
    # between samples f cannot stray much further than it moves across them
    return ext & (np.abs(c) <= 2.0 * np.maximum(np.abs(d[:, :-1]), np.abs(d[:, 1:])))


def _refine(lo, hi, evaluate, scale, *, levels: int = 3):
    """Brackets of the sign changes of f inside [lo, hi] per item, found by resampling.

    ``evaluate(x, items)`` gives f at points x of the given items. Every sampled
    extremum of |f| that may hide a pair of roots is zoomed into; one that touches
    zero (|f| below 1e-9 of ``scale``) counts as a double root.
    Returns (items, a, b, f(a)).
    """
    out = []
    items = np.arange(len(lo))
    tau = np.linspace(0.0, 1.0, _REFINE)
    for _ in range(levels):
        if len(items) == 0:
            break
        x = lo[:, None] + (hi - lo)[:, None] * tau
        f = evaluate(x.ravel(), np.repeat(items, _REFINE)).reshape(x.shape)
        r, c = np.nonzero(np.sign(f[:, :-1]) != np.sign(f[:, 1:]))
        out.append((items[r], x[r, c], x[r, c + 1], f[r, c]))
        r, c = np.nonzero(_near_zero_extrema(f))
        c = c + 1
        touch = np.abs(f[r, c]) <= 1e-9 * scale[items[r]]
        out.append((items[r[touch]], x[r[touch], c[touch]], x[r[touch], c[touch]], f[r[touch], c[touch]]))
        r, c = r[~touch], c[~touch]
        lo, hi, items = x[r, c - 1], x[r, c + 1], items[r]
    if not out:
        return (np.empty(0, int),) + (np.empty(0),) * 3
    return tuple(np.concatenate([o[k] for o in out]) for k in range(4))


def _close_root_pairs(t, f, ok, triples: _Triples, ends):
    """Brackets (triple, branch, a, b, f(a)) for pairs of roots that no sign change shows.

    Inside the interval they sit around an extremum of f between samples. At an
    end where a discriminant vanishes two branches join; in sigma = sqrt(|t - end|),
    signed by branch, f is smooth across the join, so the same search runs there,
    always (brackets found twice only add a duplicate candidate). All regions are
    searched in one vectorised pass: an item maps its coordinate x to t = x
    (inside) or t = t_end + direction * x^2 (at a join, branch by the sign of x).
    """
    tri, br_pos, br_neg, t_end, direc, lo, hi = [], [], [], [], [], [], []
    ext = _near_zero_extrema(f) & ok[:, :-2] & ok[:, 1:-1] & ok[:, 2:]
    te, ce, be = np.nonzero(ext)
    tri.append(te), br_pos.append(be), br_neg.append(be), t_end.append(np.zeros(len(te)))
    direc.append(np.zeros(len(te))), lo.append(t[te, ce]), hi.append(t[te, ce + 2])
    for end, inner, ray_code in ends:
        for a_br, b_br in ((0, 2), (1, 3), (0, 1), (2, 3)):
            flips_j = (a_br, b_br) in ((0, 2), (1, 3))
            k = np.nonzero((ray_code == int(flips_j)) & ok[:, end, a_br] & ok[:, inner, a_br] & ok[:, inner, b_br])[0]
            s1 = np.sqrt(np.abs(t[k, inner] - t[k, end]))
            tri.append(k), br_pos.append(np.full(len(k), a_br)), br_neg.append(np.full(len(k), b_br))
            t_end.append(t[k, end]), direc.append(np.full(len(k), 1.0 if end == 0 else -1.0))
            lo.append(-s1), hi.append(s1)
    tri, br_pos, br_neg, t_end, direc, lo, hi = map(np.concatenate, (tri, br_pos, br_neg, t_end, direc, lo, hi))
    if len(tri) == 0:
        return None
    join = direc != 0
    sub = triples.take(tri)

    def to_t_branch(x, rows):
        tt = np.where(join[rows], t_end[rows] + direc[rows] * x * x, x)
        br = np.where(join[rows] & (x < 0), br_neg[rows], br_pos[rows])
        return tt, br

    def evaluate(x, rows):
        tt, br = to_t_branch(x, rows)
        return _on_branch(tt, np.where(br // 2 == 0, -1.0, 1.0), np.where(br % 2 == 0, -1.0, 1.0), sub.take(rows))[0]

    r, xa, xb, fa = _refine(lo, hi, evaluate, triples.Djk[tri] ** 2)
    # a bracket that straddles a join is cut there, to lie on one branch
    cross = join[r] & (xa < 0) & (xb > 0)
    if cross.any():
        f_join = evaluate(np.zeros(int(cross.sum())), r[cross])
        left = np.sign(f_join) != np.sign(fa[cross])
        xb[cross] = np.where(left, 0.0, xb[cross])
        fa[cross] = np.where(left, fa[cross], f_join)
        xa[cross] = np.where(left, xa[cross], 0.0)
    ta, br = to_t_branch(xa, r)
    tb, br_b = to_t_branch(xb, r)
    br = np.where(xa == 0, br_b, br)  # a bracket starting at the join takes the branch of its other end
    return tri[r], br, ta, tb, fa


def _batch_kabsch(head: np.ndarray, struct: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mh, ms = head.mean(axis=1), struct.mean(axis=1)
    H = np.einsum("mki,mkj->mij", head - mh[:, None], struct - ms[:, None])
    U, _, Vt = np.linalg.svd(H)
    det = np.linalg.det(np.einsum("mji,mkj->mik", Vt, U))
    D = np.ones((len(head), 3))
    D[:, 2] = np.sign(det) + (det == 0)
    R = np.einsum("mji,mj,mkj->mik", Vt, D, U)
    T = ms - np.einsum("mij,mj->mi", R, mh)
    return R, T


def candidate_poses(
    origins: np.ndarray, directions: np.ndarray, points: np.ndarray, triples: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All poses (R (m,3,3), T (m,3)) consistent with the given target triples."""
    i, j, k = triples.T
    si, ui, sj, uj, sk, uk = origins[i], directions[i], origins[j], directions[j], origins[k], directions[k]
    pi, pj, pk = points[i], points[j], points[k]
    Dij = np.linalg.norm(pi - pj, axis=1)
    Dik = np.linalg.norm(pi - pk, axis=1)
    Djk = np.linalg.norm(pj - pk, axis=1)
    lo1, hi1, ok1 = _interval(si, ui, sj, uj, Dij)
    lo2, hi2, ok2 = _interval(si, ui, sk, uk, Dik)
    lo = np.maximum(np.maximum(lo1, lo2), 0.0)
    hi = np.minimum(hi1, hi2)
    good = ok1 & ok2 & (hi > lo)
    if not good.any():
        return np.empty((0, 3, 3)), np.empty((0, 3))
    idx = np.nonzero(good)[0]
    lo, hi = lo[idx], hi[idx]
    triples = _Triples(si, ui, sj, uj, sk, uk, Dij, Dik, Djk).take(idx)
    # cosine spacing crowds the samples near the ends, where the branches join
    tau = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, _GRID)))
    t = lo[:, None] + (hi - lo)[:, None] * tau[None, :]
    f, ok, _, _ = _third_distance(t, triples)
    change = (np.sign(f[:, :-1]) != np.sign(f[:, 1:])) & ok[:, :-1] & ok[:, 1:]
    tr, cell, br = np.nonzero(change)
    a, b = t[tr, cell], t[tr, cell + 1]
    fa = f[tr, cell, br]
    ends = []
    for end, inner, bound_j, bound_k in ((0, 1, lo1, lo2), (-1, -2, hi1, hi2)):
        which_j = bound_j[idx] >= bound_k[idx] if end == 0 else bound_j[idx] <= bound_k[idx]
        joined = (lo > 0) if end == 0 else np.ones(len(idx), bool)
        ends.append((end, inner, np.where(joined, which_j.astype(int), -1)))
    extra = _close_root_pairs(t, f, ok, triples, ends)
    if extra is not None:
        tr, br = np.r_[tr, extra[0]], np.r_[br, extra[1]]
        a, b, fa = np.r_[a, extra[2]], np.r_[b, extra[3]], np.r_[fa, extra[4]]
    if len(tr) == 0:
        return np.empty((0, 3, 3)), np.empty((0, 3))
    sub = triples.take(tr)
    sign_j = np.where(br // 2 == 0, -1.0, 1.0)
    sign_k = np.where(br % 2 == 0, -1.0, 1.0)
    for _ in range(_BISECT):
        m = 0.5 * (a + b)
        fm = _on_branch(m, sign_j, sign_k, sub)[0]
        left = np.sign(fm) == np.sign(fa)
        a = np.where(left, m, a)
        fa = np.where(left, fm, fa)
        b = np.where(left, b, m)
    fb = _on_branch(b, sign_j, sign_k, sub)[0]
    # one secant step on the bracket finishes what bisection started
    denom = fb - fa
    root = np.where(denom != 0, a - fa * (b - a) / np.where(denom != 0, denom, 1.0), 0.5 * (a + b))
    root = np.clip(root, np.minimum(a, b), np.maximum(a, b))
    _, A, Pj, Pk = _on_branch(root, sign_j, sign_k, sub)
    head = np.stack([A, Pj, Pk], axis=1)
    struct = np.stack([pi[idx][tr], pj[idx][tr], pk[idx][tr]], axis=1)
    return _batch_kabsch(head, struct)


def trimmed_size(n: int) -> int:
    """Targets that must agree with a candidate: tolerates floor((n-4)/2) bad ones."""
    return max(4, n - (n - 4) // 2) if n >= 4 else n


def best_candidate(scanner, points: np.ndarray, inputs: np.ndarray, weights: np.ndarray):
    """Global initial pose (R, T) and the per-target residual norms under it."""
    s, u = scanner.unchecked_rays(inputs)
    triples = choose_triples(points)
    R, T = candidate_poses(s, u, points, triples)
    if len(R) == 0:
        return None
    q = np.einsum("mni,mij->mnj", points[None] - T[:, None], R)
    pred, _ = scanner.unchecked_inverse(q)
    r2 = np.sum(((pred - inputs[None]) * weights[None]) ** 2, axis=-1)
    r2 = np.where(np.isfinite(r2), r2, np.inf)
    h = trimmed_size(len(points))
    score = np.sort(r2, axis=1)[:, :h].sum(axis=1)
    best = int(np.argmin(score))
    return R[best], T[best], r2[best]
