"""Benchmark: fusion speed, each figure beside a lower bound measured in the same run.

1. Single-line fusion of 100 000 points x 3 placements (target: within 2x the bound),
   beside a batched ``numpy.linalg.solve`` of the same 3x3 systems (the bound), and
   the batched SVD that fusion used to spend half its time on.
2. 10 000 points x 3 placements x 1600 frequency lines held in memory (target < 1 s):
   :func:`sldv_core.fusion.fuse` on complex amplitudes (with and without the
   covariance), with unmeasured readings, and on real time series, beside one
   batched matrix product ``A v`` of the same size.

Run: ``python benchmarks/fusion_speed.py``.
"""

from __future__ import annotations

import time

import numpy as np

from sldv_core.fusion import fuse, pose_direction_covariance

N_POINTS, N_HEADS, N_LINES = 10_000, 3, 1600
N_SINGLE = 100_000


def _setup(rng, n=N_POINTS):
    heads = np.array([[-800.0, 0.0, 1500.0], [800.0, 0.0, 1500.0], [0.0, 900.0, 1400.0]])
    pts = np.c_[rng.uniform(-300, 300, (n, 2)), np.zeros(n)]
    e = heads[None, :, :] - pts[:, None, :]
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    return e


def _best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _paired(fn, bound_fn, repeat=7):
    """Best times of ``fn`` and of its bound, run alternately (so a busy machine slows both alike)."""
    t, b = [], []
    for _ in range(repeat):
        b.append(_best(bound_fn, repeat=1))
        t.append(_best(fn, repeat=1))
    return min(t), min(b)


def _row(label, t, bound=None, note=""):
    extra = "" if bound is None else f"   lower bound {bound * 1e3:8.1f} ms  (x{t / bound:.2f})"
    print(f"  {label:<44s} {t * 1e3:8.1f} ms{extra}  {note}")


def single_line() -> None:
    rng = np.random.default_rng(1)
    e = _setup(rng, N_SINGLE)
    vel = rng.standard_normal((N_SINGLE, 3)) + 1j * rng.standard_normal((N_SINGLE, 3))
    y = np.einsum("phi,pi->ph", e, vel)
    cov6 = np.diag([1e-6] * 3 + [1.0] * 3)
    e_cov = np.stack([pose_direction_covariance(cov6, e[:, k]) for k in range(N_HEADS)], axis=1)
    print(f"single-line fusion: {N_SINGLE} points x {N_HEADS} placements (target: within 2x the bound)")
    res = fuse(e, y)
    assert np.allclose(res.velocity, vel, atol=1e-9)

    def solve():
        return np.linalg.solve(e, y[:, :, None])

    for label, fn in (
        ("fuse(e, v_los)", lambda: fuse(e, y)),
        ("fuse(e, v_los, ldv_sigma_mm_s=0.1)", lambda: fuse(e, y, ldv_sigma_mm_s=0.1)),
        ("fuse(..., ldv_sigma_mm_s, e_cov): with pose covariance", lambda: fuse(e, y, ldv_sigma_mm_s=0.1, e_cov=e_cov)),
    ):
        t, bound = _paired(fn, solve)
        _row(label, t, bound, "(bound: batched numpy.linalg.solve)")
    _row("batched SVD of E (what the condition cost before)", _best(lambda: np.linalg.svd(e, compute_uv=False)))


def main() -> None:
    single_line()
    rng = np.random.default_rng(0)
    e = _setup(rng)
    vel = rng.standard_normal((N_POINTS, 3, N_LINES)) + 1j * rng.standard_normal((N_POINTS, 3, N_LINES))
    v_los = np.einsum("phi,pil->phl", e, vel)
    del vel
    cov6 = np.diag([1e-6] * 3 + [1.0] * 3)
    e_cov = np.stack([pose_direction_covariance(cov6, e[:, k]) for k in range(N_HEADS)], axis=1)
    print(
        f"fusion benchmark: {N_POINTS} points x {N_HEADS} placements x {N_LINES} lines "
        f"(v_los {v_los.nbytes / 1e6:.0f} MB complex128)"
    )
    a = np.ascontiguousarray(fuse(e, v_los[:, :, :1])._estimator)
    pairs = v_los.view(np.float64).reshape(N_POINTS, N_HEADS, 2 * N_LINES)  # the fastest A v: real (re, im) pairs
    bound = _best(lambda: np.matmul(a, pairs), repeat=3)
    t = _best(lambda: fuse(e, v_los), repeat=3)
    print(f"  complex, no covariance          : {t:.3f} s (target < 1 s; bound: A v alone {bound:.3f} s)")
    t = _best(lambda: fuse(e, v_los, ldv_sigma_mm_s=0.1, e_cov=e_cov), repeat=3)
    print(f"  complex, with covariance        : {t:.3f} s")
    v_los[::7, 1, ::3] = np.nan  # some points not measured by head 1: the copy path
    t = _best(lambda: fuse(e, v_los), repeat=3)
    print(f"  complex, with NaN (unmeasured)  : {t:.3f} s")
    real = np.ascontiguousarray(v_los.real)
    v_los = None  # frees it (the closures above ran already)
    real[np.isnan(real)] = 0.0
    t = _best(lambda: fuse(e, real, ldv_sigma_mm_s=0.1), repeat=3)
    print(f"  real time series, with covariance: {t:.3f} s")


if __name__ == "__main__":
    main()
