"""Benchmark: fusion of 10 000 points x 3 placements x 1600 frequency lines (target < 1 s).

Prints the wall time of :func:`sldv_core.fusion.fuse` on complex amplitudes
(with and without the covariance), and on real time series of the same size.
Run: ``python benchmarks/fusion_speed.py``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation

from sldv_core.fusion import fuse, pose_direction_covariance

N_POINTS, N_HEADS, N_LINES = 10_000, 3, 1600


def _setup(rng):
    heads = np.array([[-800.0, 0.0, 1500.0], [800.0, 0.0, 1500.0], [0.0, 900.0, 1400.0]])
    pts = np.c_[rng.uniform(-300, 300, (N_POINTS, 2)), np.zeros(N_POINTS)]
    e = heads[None, :, :] - pts[:, None, :]
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    return e


def _best(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    e = _setup(rng)
    vel = (rng.standard_normal((N_POINTS, 3, N_LINES)) + 1j * rng.standard_normal((N_POINTS, 3, N_LINES)))
    v_los = np.einsum("phi,pil->phl", e, vel)
    del vel
    cov6 = np.diag([1e-6] * 3 + [1.0] * 3)
    e_cov = np.stack([pose_direction_covariance(cov6, e[:, k]) for k in range(N_HEADS)], axis=1)
    print(f"fusion benchmark: {N_POINTS} points x {N_HEADS} placements x {N_LINES} lines "
          f"(v_los {v_los.nbytes / 1e6:.0f} MB complex128)")
    t = _best(lambda: fuse(e, v_los))
    print(f"  complex, no covariance          : {t:.3f} s (target < 1 s)")
    t = _best(lambda: fuse(e, v_los, v_sigma=0.1, e_cov=e_cov))
    print(f"  complex, with covariance        : {t:.3f} s")
    v_los[::7, 1, ::3] = np.nan  # some points not measured by head 1: the copy path
    t = _best(lambda: fuse(e, v_los))
    print(f"  complex, with NaN (unmeasured)  : {t:.3f} s")
    real = np.ascontiguousarray(v_los.real)
    del v_los
    real[np.isnan(real)] = 0.0
    t = _best(lambda: fuse(e, real, v_sigma=0.1))
    print(f"  real time series, with covariance: {t:.3f} s")


if __name__ == "__main__":
    main()
