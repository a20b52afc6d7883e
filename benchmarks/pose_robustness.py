"""Share of random scenes solved without range guesses (ml) vs chen-zhu-2016 from a 2 m guess.

Each scene (see ``_scenes.random_scene``): random preset, separation, gains
(0.5-2 per axis) and offsets (+-1 deg), random orientation and position, 4-30
targets at 0.3-20 m over a random field of +-3..20 deg, about 30 % coplanar, with
small input noise (2e-5 deg of beam angle). A scene counts as solved when the
rotation error is below TOL_DEG and the translation error below TOL_REL of the
median target range. Failures are sorted by kind:

- an exception (by type),
- "local minimum": a wrong pose that fits the inputs worse than the truth does
  (the solver's fault),
- "ambiguous": a wrong pose that fits at least as well as the truth (the data's
  fault: the noise alone could explain it).

Run:

    .venv/bin/python benchmarks/pose_robustness.py [--scenes N] [--seed S]
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections import Counter

import numpy as np
from _scenes import estimate_pose, pose_errors, random_scene, table, whitened_cost

TOL_DEG = 0.1
TOL_REL = 0.01
GUESS_MM = 2000.0


def scene_for(seed: int, k: int, **scene_options):
    """Scene k of a run with this seed (and these ``random_scene`` options), and its noisy inputs."""
    rng = np.random.default_rng([seed, k])
    scene = random_scene(rng, **scene_options)
    return scene, scene.noisy_inputs(rng)


def _attempt(scene, x, method):
    kw = {} if method == "ml" else {"initial_ranges": GUESS_MM}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return estimate_pose(scene.scanner, scene.points, x, method=method, **kw)


def run(n_scenes: int, seed: int, verbose: bool, **scene_options) -> None:
    methods = ("ml", "chen-zhu-2016")
    solved = Counter()
    kinds = {m: Counter() for m in methods}
    examples = {m: [] for m in methods}
    by_group = {m: Counter() for m in methods}
    group_n = Counter()
    ml_excl = 0
    t0 = time.perf_counter()
    for k in range(n_scenes):
        # one generator per scene, so scene k alone is reproducible: see scene_for()
        scene, x = scene_for(seed, k, **scene_options)
        truth_cost = whitened_cost(scene, scene.rotation, scene.translation, x)
        group = (scene.scanner.preset, "coplanar" if scene.coplanar else "3D")
        group_n[group] += 1
        Lmed = float(np.median(scene.ranges))
        for m in methods:
            try:
                res = _attempt(scene, x, m)
            except Exception as exc:  # noqa: BLE001 - counted by type
                kind = f"{type(exc).__name__}"
                kinds[m][kind] += 1
                examples[m].append((k, kind, scene.name, str(exc)[:90]))
                continue
            dT, dR = pose_errors(scene, res.rotation, res.translation)
            if m == "ml" and res.outlier.any():
                ml_excl += 1
            if np.degrees(dR) < TOL_DEG and dT < TOL_REL * Lmed:
                solved[m] += 1
                by_group[m][group] += 1
                continue
            cost = whitened_cost(scene, res.rotation, res.translation, x)
            kind = (
                "local minimum (fits worse than truth)"
                if cost > truth_cost * (1 + 1e-9) + 1e-9
                else "ambiguous (fits as well as truth)"
            )
            if m == "ml" and res.outlier.any():
                kind += f", {int(res.outlier.sum())} excluded"
            kinds[m][kind] += 1
            examples[m].append(
                (
                    k,
                    kind,
                    scene.name,
                    f"dR {np.degrees(dR):.3g} deg, dT {dT:.3g} mm ({dT / Lmed:.2%} of range), "
                    f"cost {cost:.3g} vs truth {truth_cost:.3g}",
                )
            )
    wall = time.perf_counter() - t0
    print(
        f"pose robustness: {n_scenes} random scenes (seed {seed}); solved = rotation error < {TOL_DEG} deg "
        f"and T error < {TOL_REL:.0%} of the median range"
    )
    if scene_options:
        print("scene options: " + ", ".join(f"{k}={v}" for k, v in scene_options.items()))
    print(
        "ml: no range guesses, defaults (input_sigma not given). chen-zhu-2016: initial_ranges=2000 mm for "
        "every target\n"
    )
    rows = []
    for m in methods:
        fails = n_scenes - solved[m]
        rows.append([m, f"{solved[m]}/{n_scenes}", f"{solved[m] / n_scenes:.2%}", str(fails)])
    print(table(["method", "solved", "share", "failed"], rows))
    print("\nsolved by scene group (preset, geometry):")
    grows = []
    for g in sorted(group_n):
        grows.append([f"{g[0]} {g[1]}", str(group_n[g])] + [f"{by_group[m][g] / group_n[g]:.2%}" for m in methods])
    print(table(["group", "scenes"] + list(methods), grows))
    print("\nfailures by kind:")
    krows = [[m, kind, str(c)] for m in methods for kind, c in kinds[m].most_common()]
    print(table(["method", "kind", "count"], krows) if krows else "none")
    print(f"\nml excluded at least one (good) target as an outlier in {ml_excl} scenes")
    for m in methods:
        shown = examples[m] if verbose else examples[m][:8]
        if shown:
            print(
                f"\nfirst {len(shown)} {m} failures "
                "(reproduce: `scene, x = scene_for(seed, k, **options)` in this module):"
            )
            for k, kind, name, detail in shown:
                print(f"  k={k:4d} {kind}: {name}: {detail}")
    print(f"\n(total wall time {wall:.0f} s)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--verbose", action="store_true", help="list every failure")
    ap.add_argument("--noise", type=float, help="input noise, deg of beam angle (default 2e-5; 0 allowed)")
    ap.add_argument("--targets", type=int, nargs=2, metavar=("MIN", "MAX"), help="target count range (4 30)")
    ap.add_argument("--fov", type=float, nargs=2, metavar=("MIN", "MAX"), help="beam half field, deg (3 20)")
    ap.add_argument("--coplanar-share", type=float, help="share of coplanar scenes (0.3)")
    a = ap.parse_args()
    opts = {
        k: v
        for k, v in (
            ("sigma_beam_deg", a.noise),
            ("n_targets", a.targets),
            ("fov_deg", a.fov),
            ("coplanar_share", a.coplanar_share),
        )
        if v is not None
    }
    run(a.scenes, a.seed, a.verbose, **opts)
