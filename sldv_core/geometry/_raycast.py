"""Ray casting against a triangle mesh in plain numpy (Moller-Trumbore, and closest points).

The simulated rig's beams use it, and aiming falls back on it when VTK is not
installed. Every ray is tested against every triangle, in chunks that keep the
temporaries near 10 MB: fine for thousands of triangles, slow for 10^5 (VTK's
locator is then the tool).
"""

from __future__ import annotations

import numpy as np

from ._mesh import TriangleMesh

_PAIRS_PER_CHUNK = 400_000


def first_hits(
    origins: np.ndarray, dirs: np.ndarray, mesh: TriangleMesh, *, t_min: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays at a mesh and find the first triangle each hits, in plain numpy (Moller-Trumbore).

    Parameters
    ----------
    origins : ndarray, shape (n, 3)
        Ray origins, mm (finite floats: not checked, for inner loops).
    dirs : ndarray, shape (n, 3)
        Unit ray directions.
    mesh : TriangleMesh
        The triangles to hit, in the frame of the rays.
    t_min : float
        Hits nearer than this along the ray, mm, are ignored (so that a ray leaving a surface
        does not hit it).

    Returns
    -------
    t : ndarray, shape (n,)
        Distance along each ray to its first hit, mm; inf where it hits nothing.
    face : ndarray of int64, shape (n,)
        Index of the triangle hit; -1 where none.

    Examples
    --------
    >>> import numpy as np
    >>> plate = TriangleMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> t, face = first_hits(np.array([[0.5, -0.2, 10.0], [5, 0, 10.0]]), np.array([[0, 0, -1.0]] * 2), plate)
    >>> t.tolist(), face.tolist()
    ([10.0, inf], [0, -1])
    """
    tri = mesh.vertices[mesh.faces]
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n, m = len(origins), len(a)
    t_best = np.full(n, np.inf)
    f_best = np.full(n, -1, dtype=np.int64)
    chunk = max(1, _PAIRS_PER_CHUNK // max(m, 1))
    tol = 1e-10  # barycentric slack so beams aimed at an edge still hit
    for lo in range(0, n, chunk):
        o, d = origins[lo : lo + chunk, None, :], dirs[lo : lo + chunk, None, :]
        p = np.cross(d, e2)
        det = np.einsum("ij,kij->ki", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - a
        uu = np.einsum("kij,kij->ki", s, p) * inv
        q = np.cross(s, e1)
        vv = np.einsum("kij,kij->ki", np.broadcast_to(d, q.shape), q) * inv
        t = np.einsum("ij,kij->ki", e2, q) * inv
        ok &= (uu >= -tol) & (vv >= -tol) & (uu + vv <= 1 + tol) & (t > t_min)
        t = np.where(ok, t, np.inf)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(len(k)), k]
        t_best[lo : lo + chunk] = tk
        f_best[lo : lo + chunk] = np.where(np.isfinite(tk), k, -1)
    return t_best, f_best


def segments_blocked(starts: np.ndarray, ends: np.ndarray, mesh: TriangleMesh) -> np.ndarray:
    """Whether the mesh crosses each segment start -> end (a zero-length segment is never blocked)."""
    seg = ends - starts
    length = np.linalg.norm(seg, axis=1)
    live = length > 0
    dirs = np.where(live[:, None], seg / np.where(live, length, 1.0)[:, None], 0.0)
    t, _ = first_hits(starts, dirs, mesh, t_min=0.0)
    return live & (t <= length)


def closest_faces(mesh: TriangleMesh, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest triangle to each point and the distance (mm), exactly (Ericson's regions)."""
    tri = mesh.vertices[mesh.faces]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, bc = b - a, c - a, c - b
    n, m = len(points), len(a)
    face = np.empty(n, dtype=np.int64)
    dist = np.empty(n)
    chunk = max(1, _PAIRS_PER_CHUNK // max(m, 1))

    def dot(x, y):
        return np.einsum("kij,ij->ki", x, y)

    for lo in range(0, n, chunk):
        p = points[lo : lo + chunk, None, :]
        ap, bp, cp = p - a, p - b, p - c
        d1, d2, d3, d4, d5, d6 = dot(ap, ab), dot(ap, ac), dot(bp, ab), dot(bp, ac), dot(cp, ab), dot(cp, ac)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        with np.errstate(divide="ignore", invalid="ignore"):
            denom = va + vb + vc
            v_in, w_in = vb / denom, vc / denom
            t_ab = d1 / (d1 - d3)
            t_ac = d2 / (d2 - d6)
            t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        # the regions, in the order Ericson tests them: the first that applies wins
        regions = [
            ((d1 <= 0) & (d2 <= 0), a, None, None),
            ((d3 >= 0) & (d4 <= d3), b, None, None),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a, ab, t_ab),
            ((d6 >= 0) & (d5 <= d6), c, None, None),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a, ac, t_ac),
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b, bc, t_bc),
        ]
        closest = a + ab * v_in[..., None] + ac * w_in[..., None]
        for cond, base, edge, t in reversed(regions):
            q = np.broadcast_to(base, closest.shape) if edge is None else base + edge * t[..., None]
            closest = np.where(cond[..., None], q, closest)
        d2s = np.einsum("kij,kij->ki", p - closest, p - closest)
        k = np.argmin(d2s, axis=1)
        face[lo : lo + chunk] = k
        dist[lo : lo + chunk] = np.sqrt(d2s[np.arange(len(k)), k])
    return face, dist
