"""Monte-Carlo accuracy of the pose methods against the Cramer-Rao bound.

For each of three scenes (wide-angle 3D, narrow-field planar, Chen & Zhu's
reference object) and each method, draws TRIALS sets of noisy scanner inputs
(Gaussian, known sigma per axis, seeded), estimates the pose and prints the RMS
errors of T (mm, norm of the error vector) and R (angle of R_est R_true^T,
mdeg), the Cramer-Rao bound of both (numeric Jacobian of the predicted inputs
at the truth, CRB = sigma^2 (J^T J)^-1, RMS bound = sqrt(trace) of its T and
rotation blocks) and their ratio. Run:

    .venv/bin/python benchmarks/pose_accuracy.py [--trials N] [--seed S]
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections import Counter

import numpy as np
from _scenes import accuracy_scenes, cramer_rao, estimate_pose, pose_errors, rms_with_error, table

from sldv_core import PoseOptions  # importable once _scenes has put the checkout on sys.path

METHODS = ("ml", "zeng-1996", "chen-zhu-2016")
RANGE_ERROR = 0.03  # reference methods get true ranges x (1 + 0.03 N(0,1))
GROSS = 10.0  # an error above GROSS x its RMS bound counts as a gross failure


def run(trials: int, seed: int) -> None:
    print(f"pose accuracy: {trials} Monte-Carlo trials per scene, seed {seed}")
    print(
        "noise: Gaussian on both inputs, sigma = 0.001 deg (zeng-1996 scenes) / 0.0005 V = 0.001 deg of beam "
        "(chen-zhu scene); ml is told input_sigma"
    )
    print(
        f"reference methods get range guesses = true ranges x (1 + {RANGE_ERROR:g} N(0,1)) per target, "
        "redrawn each trial"
    )
    print(
        "ml is called with its defaults otherwise (outlier detection on): 'excl' counts trials where it "
        "excluded a (good) target"
    )
    print(
        f"RMS over all trials that returned; 'gross' = error > {GROSS:g} x the bound; ratio = RMS / bound "
        "(+- one standard error of the Monte-Carlo RMS)\n"
    )
    rows = []
    failures = []
    t0 = time.perf_counter()
    for s_idx, scene in enumerate(accuracy_scenes()):
        crb_T, crb_R, _ = cramer_rao(scene)
        rng = np.random.default_rng([seed, s_idx])
        errs = {m: [] for m in METHODS}
        fails = {m: Counter() for m in METHODS}
        excl = 0
        times = {m: 0.0 for m in METHODS}
        for _ in range(trials):
            x = scene.noisy_inputs(rng)
            guesses = scene.range_guesses(rng, RANGE_ERROR)
            for m in METHODS:
                kw = {"options": PoseOptions(input_sigma=scene.sigma)} if m == "ml" else {"initial_ranges": guesses}
                t = time.perf_counter()
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        res = estimate_pose(scene.scanner, scene.points, x, method=m, **kw)
                except Exception as exc:  # noqa: BLE001 - counted and reported by type
                    fails[m][type(exc).__name__] += 1
                    continue
                finally:
                    times[m] += time.perf_counter() - t
                errs[m].append(pose_errors(scene, res.rotation, res.translation))
                if m == "ml" and res.outlier.any():
                    excl += 1
        for m in METHODS:
            e = np.array(errs[m]).reshape(-1, 2)
            (rT, seT), (rR, seR) = rms_with_error(e[:, 0]), rms_with_error(e[:, 1])
            gross = int(np.sum((e[:, 0] > GROSS * crb_T) | (e[:, 1] > GROSS * crb_R)))
            nfail = sum(fails[m].values())
            rows.append(
                [
                    scene.name if m == "ml" else "",
                    m,
                    f"{rT:.4f}",
                    f"{np.degrees(rR) * 1e3:.3f}",
                    f"{crb_T:.4f}",
                    f"{np.degrees(crb_R) * 1e3:.3f}",
                    f"{rT / crb_T:.3f} +- {seT / crb_T:.3f}",
                    f"{rR / crb_R:.3f} +- {seR / crb_R:.3f}",
                    str(nfail),
                    str(gross),
                    str(excl) if m == "ml" else "-",
                    f"{times[m] / trials * 1e3:.1f}",
                ]
            )
            if nfail:
                failures.append(f"{scene.name} / {m}: " + ", ".join(f"{k} x{v}" for k, v in fails[m].items()))
    headers = [
        "scene",
        "method",
        "RMS T mm",
        "RMS R mdeg",
        "CRB T mm",
        "CRB R mdeg",
        "T / bound",
        "R / bound",
        "exc",
        "gross",
        "excl",
        "ms/solve",
    ]
    print(table(headers, rows, align="llrrrrrrrrrr"))
    print("\nexceptions by kind: " + ("; ".join(failures) if failures else "none"))
    print(f"(total wall time {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args()
    run(a.trials, a.seed)
