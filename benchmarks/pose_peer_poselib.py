"""Peer comparison: sldv_core's ml pose vs PoseLib's generalized absolute pose, same noisy data.

PoseLib (https://github.com/PoseLib/PoseLib, ``pip install poselib``; benchmark
environment only, not a project dependency) sees the scanning head as a
generalized camera: each beam is its own pinhole camera (focal 1, principal
point (0, 0)) with its centre at the beam origin and its optical axis (+z)
along the beam direction, both from the scanner model in the head frame, and
one observation at (0, 0). PoseLib's convention: a CameraPose maps world to
camera, ``x_cam = R X + t``; in the generalized problem camera k sees
``R_k (R X + t) + t_k`` with ``camera_ext[k] = (R_k, t_k)`` mapping the rig
(head) frame to camera k and the estimated pose mapping the structure to the
head. So ``R_head_to_structure = R^T`` and ``T = -R^T t`` (PoseLib's
``pose.center()``).

Timing covers what a user would do per solve: for PoseLib, the rays from the
scanner model, the per-beam CameraPose objects, the camera and point lists,
the call and the conversion back; for ml, one ``estimate_pose`` call. Run with
the benchmark venv (see README):

    ../bench-venv/bin/python benchmarks/pose_peer_poselib.py [--trials N]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _scenes import (
    chen_zhu_scene,
    cramer_rao,
    estimate_pose,
    pose_errors,
    rms_with_error,
    table,
    wide_angle_scene,
)
from scipy.spatial.transform import Rotation

from sldv_core import PoseOptions  # importable once _scenes has put the checkout on sys.path

try:
    import poselib
except ImportError:  # pragma: no cover - depends on the environment
    raise SystemExit(
        "this benchmark needs PoseLib: see benchmarks/README.md (pip install poselib in a separate venv)"
    ) from None

THRESHOLD_SIGMAS = 5.0  # RANSAC inlier threshold, in angular noise standard deviations


def beam_angle_sigma_rad(scene) -> float:
    """Angular noise of the beam direction per axis, rad (0.001 deg in both benchmark presets)."""
    g = float(np.mean(scene.scanner.gain_deg_per_unit))
    beam_deg = scene.sigma * g * (2.0 if scene.scanner.preset == "chen-zhu-2016" else 1.0)
    return np.radians(beam_deg)


_CAMERA = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
_ORIGIN_2D = np.zeros((1, 2))


def poselib_pose(scanner, points, inputs, ransac_opt, bundle_opt):
    """Head-to-structure (Rotation, T mm) from PoseLib, each beam as its own camera."""
    s, u = scanner.rays(inputs)
    # camera axes: rows (e1, e2, u), right-handed, e1 any unit vector normal to the beam
    helper = np.where(np.abs(u[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(u, e1)
    Rk = np.stack([e1, e2, u], axis=1)  # head -> camera k
    tk = -np.einsum("kij,kj->ki", Rk, s)
    exts = []
    for k in range(len(points)):
        p = poselib.CameraPose()
        p.R = Rk[k]
        p.t = tk[k]
        exts.append(p)
    n = len(points)
    pose, info = poselib.estimate_generalized_absolute_pose(
        [_ORIGIN_2D] * n, [points[k : k + 1] for k in range(n)], exts, [_CAMERA] * n, ransac_opt, bundle_opt
    )
    Rp = np.asarray(pose.R)
    return Rotation.from_matrix(Rp.T), -Rp.T @ np.asarray(pose.t), info


def run(trials: int, seed: int) -> None:
    print(
        f"peer comparison with PoseLib {poselib.__version__}: {trials} trials per scene, same noisy inputs "
        f"for every solver, seed {seed}"
    )
    print(
        f"PoseLib: estimate_generalized_absolute_pose, one pinhole camera (focal 1, pp 0) per beam; RANSAC "
        f"max_reproj_error = {THRESHOLD_SIGMAS:g} x the angular noise (normalized image units ~ rad), other "
        "options default (min 1000 RANSAC iterations; bundle loss CAUCHY, scale 0.5 x threshold), and again "
        "with bundle loss TRIVIAL (plain least squares)"
    )
    print("ml: estimate_pose(scanner, points, inputs) with defaults, and with input_sigma given")
    print("time = median wall time per solve including building PoseLib's inputs (time.perf_counter)\n")
    rows = []
    for s_idx, scene in enumerate((chen_zhu_scene(), wide_angle_scene())):
        crb_T, crb_R, _ = cramer_rao(scene)
        sig = beam_angle_sigma_rad(scene)
        thr = THRESHOLD_SIGMAS * sig
        solvers = {
            "ml (defaults)": lambda x: _ml(scene, x),
            "ml (input_sigma)": lambda x: _ml(scene, x, options=PoseOptions(input_sigma=scene.sigma)),
            "poselib (CAUCHY)": lambda x: poselib_pose(scene.scanner, scene.points, x, {"max_reproj_error": thr}, {})[
                :2
            ],
            "poselib (TRIVIAL)": lambda x: poselib_pose(
                scene.scanner, scene.points, x, {"max_reproj_error": thr}, {"loss_type": "TRIVIAL"}
            )[:2],
        }
        errs = {k: [] for k in solvers}
        times = {k: [] for k in solvers}
        fails = {k: 0 for k in solvers}
        rng = np.random.default_rng([seed, s_idx])
        for x in [scene.noisy_inputs(rng) for _ in range(3)]:  # warm-up
            for f in solvers.values():
                f(x)
        for trial in range(trials):
            x = scene.noisy_inputs(rng)
            order = list(solvers)
            if trial % 2:  # alternate the call order so cache effects do not favour one solver
                order.reverse()
            for k in order:
                t = time.perf_counter()
                try:
                    R, T = solvers[k](x)
                except Exception:  # noqa: BLE001 - counted
                    fails[k] += 1
                    continue
                finally:
                    times[k].append(time.perf_counter() - t)
                errs[k].append(pose_errors(scene, R, T))
        for k in solvers:
            e = np.array(errs[k]).reshape(-1, 2)
            (rT, seT), (rR, seR) = rms_with_error(e[:, 0]), rms_with_error(e[:, 1])
            rows.append(
                [
                    scene.name if k == "ml (defaults)" else "",
                    k,
                    f"{rT:.4f}",
                    f"{np.degrees(rR) * 1e3:.3f}",
                    f"{rT / crb_T:.3f} +- {seT / crb_T:.3f}",
                    f"{rR / crb_R:.3f} +- {seR / crb_R:.3f}",
                    f"{np.median(times[k]) * 1e3:.2f}",
                    f"{np.percentile(times[k], 90) * 1e3:.2f}",
                    str(fails[k]),
                ]
            )
        rows.append(
            [
                "",
                f"(bound; threshold {thr:.3g})",
                f"{crb_T:.4f}",
                f"{np.degrees(crb_R) * 1e3:.3f}",
                "1",
                "1",
                "",
                "",
                "",
            ]
        )
    print(
        table(
            ["scene", "solver", "RMS T mm", "RMS R mdeg", "T / CRB", "R / CRB", "median ms", "p90 ms", "exc"],
            rows,
            align="llrrrrrrr",
        )
    )


def _ml(scene, x, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pose(scene.scanner, scene.points, x, **kw)
    return res.rotation, res.translation


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args()
    run(a.trials, a.seed)
