"""Wall time of one ml pose solve for 6, 12 and 50 targets.

Targets: a wide-angle 3D set (zeng-1996 scanner, +-15 deg, 1.5-4 m) of the given
size. Each repeat draws fresh noisy inputs (0.001 deg; drawn outside the timed
region) and times ``estimate_pose(scanner, points, inputs)`` with time.perf_counter,
exactly as a user calls it (default options: no range guesses, sigma estimated,
outlier detection on). Two informational rows per size show the options that
change the work done (input_sigma given; detect_outliers=False). Run:

    .venv/bin/python benchmarks/pose_speed.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import _scenes
import numpy as np
from _scenes import Scanner, estimate_pose, inputs_for_beam_angles, table
from scipy.spatial.transform import Rotation

from sldv_core import PoseOptions  # importable once _scenes has put the checkout on sys.path


def scene_of_size(n: int, seed: int) -> _scenes.Scene:
    rng = np.random.default_rng([seed, n])
    sc = Scanner.from_preset("zeng-1996")
    ax, ay = rng.uniform(-15.0, 15.0, (2, n))
    x = inputs_for_beam_angles(sc, ax, ay)
    ranges = rng.uniform(1500.0, 4000.0, n)
    R = Rotation.from_euler("zyx", [35.0, -20.0, 10.0], degrees=True)
    return _scenes._from_head(
        f"{n} targets", sc, R, np.array([500.0, -2500.0, 800.0]), x, ranges, _scenes.NOISE["zeng-1996"]
    )


def time_solves(scene, repeats: int, seed: int, **options) -> np.ndarray:
    rng = np.random.default_rng(seed)
    inputs = [scene.noisy_inputs(rng) for _ in range(repeats + 5)]
    for x in inputs[:5]:  # warm-up: imports, caches
        estimate_pose(scene.scanner, scene.points, x, **options)
    out = np.empty(repeats)
    for k, x in enumerate(inputs[5:]):
        t = time.perf_counter()
        estimate_pose(scene.scanner, scene.points, x, **options)
        out[k] = time.perf_counter() - t
    return out


def run(repeats: int, seed: int) -> None:
    print(
        f"ml solve time, {repeats} repeats per row, fresh noisy inputs each (python {platform.python_version()}, "
        f"numpy {np.__version__}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f})\n"
    )
    rows = []
    for n in (6, 12, 50):
        scene = scene_of_size(n, seed)
        for label, opts in (
            ("defaults", {}),
            ("input_sigma given", {"options": PoseOptions(input_sigma=scene.sigma)}),
            ("detect_outliers=False", {"options": PoseOptions(detect_outliers=False)}),
        ):
            t = time_solves(scene, repeats, seed, **opts) * 1e3
            rows.append(
                [
                    str(n) if label == "defaults" else "",
                    label,
                    f"{np.median(t):.2f}",
                    f"{np.percentile(t, 90):.2f}",
                    f"{t.min():.2f}",
                    f"{t.max():.2f}",
                ]
            )
    print(table(["targets", "options", "median ms", "p90 ms", "min ms", "max ms"], rows, align="llrrrr"))
    print("\ntarget: median under 5 ms for 12 targets with defaults")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args()
    run(a.repeats, a.seed)
