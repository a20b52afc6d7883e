"""Synthetic registration scenes shared by the pose benchmarks.

A scene is a scanner, a true head pose (head to structure) and targets whose
exact scanner inputs follow from the scanner's inverse model; noisy copies of
the inputs are drawn per trial. Everything is seeded.

Also here: pose error measures, the Cramer-Rao bound (computed independently of
``sldv_core``'s own covariance: central differences of the forward prediction),
and a small table printer.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as `python benchmarks/x.py` from a checkout
    sys.path.insert(0, str(ROOT))

from sldv_core import Scanner, estimate_pose, read_targets  # noqa: E402

CHEN_ZHU_CSV = ROOT / "tests" / "data" / "chen_zhu2016_table1.csv"

#: Realistic input noise (1 sigma, per axis) of each preset, in its input unit:
#: 0.001 deg of beam angle either way (chen-zhu: 0.0005 V = 0.0005 deg mechanical).
NOISE = {"zeng-1996": 0.001, "chen-zhu-2016": 0.0005}


@dataclass
class Scene:
    name: str
    scanner: Scanner
    rotation: Rotation  # head to structure
    translation: np.ndarray  # mm, head origin in structure frame
    points: np.ndarray  # (n, 3) structure frame, mm
    inputs: np.ndarray  # (n, 2) exact inputs
    ranges: np.ndarray  # (n,) mm, along each beam from its origin
    sigma: float  # input noise per axis, scanner input unit
    coplanar: bool = False

    @property
    def n(self) -> int:
        return len(self.points)

    def noisy_inputs(self, rng: np.random.Generator) -> np.ndarray:
        return self.inputs + rng.normal(0.0, self.sigma, self.inputs.shape)

    def range_guesses(self, rng: np.random.Generator, relative: float = 0.03) -> np.ndarray:
        """True ranges times (1 + relative * N(0, 1)) per target (a tape measure's worth of error)."""
        return self.ranges * (1.0 + relative * rng.standard_normal(self.n))


def inputs_for_beam_angles(scanner: Scanner, ax_deg, ay_deg) -> np.ndarray:
    """Inputs that give the requested beam deflections (deg) about the home direction."""
    ang = np.stack([np.asarray(ax_deg, float), np.asarray(ay_deg, float)], axis=-1)
    if scanner.preset == "chen-zhu-2016":
        ang = ang / 2.0  # mirror (mechanical) angle: the beam turns twice as far
    return (ang - np.asarray(scanner.offset_deg)) / np.asarray(scanner.gain_deg_per_unit)


def home_direction(scanner: Scanner) -> np.ndarray:
    """Beam direction (head frame) at zero calibrated angle."""
    x0 = inputs_for_beam_angles(scanner, [0.0], [0.0])
    return scanner.rays(x0)[1][0]


def _from_head(name, scanner, R, T, inputs, ranges, sigma, coplanar=False) -> Scene:
    head = scanner.points(inputs, ranges)
    points = T + R.apply(head)
    # exact inputs from the inverse model, so that exactness does not depend on the forward path
    exact, rng_ = scanner.inverse(R.inv().apply(points - T))
    return Scene(name, scanner, R, np.asarray(T, float), points, exact, rng_, sigma, coplanar)


def wide_angle_scene(seed: int = 11) -> Scene:
    """12 targets spread over +-15 deg of beam angle at 1.5-4 m, zeng-1996 scanner (dl 46 mm)."""
    rng = np.random.default_rng(seed)
    sc = Scanner.from_preset("zeng-1996")
    gx, gy = np.meshgrid(np.linspace(-15, 15, 4), np.linspace(-15, 15, 3))
    ax = np.clip(gx.ravel() + rng.uniform(-2.5, 2.5, 12), -15, 15)
    ay = np.clip(gy.ravel() + rng.uniform(-2.5, 2.5, 12), -15, 15)
    x = inputs_for_beam_angles(sc, ax, ay)
    ranges = rng.uniform(1500.0, 4000.0, 12)
    R = Rotation.from_euler("zyx", [35.0, -20.0, 10.0], degrees=True)
    T = np.array([500.0, -2500.0, 800.0])
    return _from_head("wide-angle 3D (12 tg, +-15 deg, 1.5-4 m)", sc, R, T, x, ranges, NOISE["zeng-1996"])


def narrow_planar_scene() -> Scene:
    """9 coplanar targets on a 3x3 grid of +-5 deg, on a plane 3 m in front of the head (zeng-1996)."""
    sc = Scanner.from_preset("zeng-1996")
    gx, gy = np.meshgrid([-5.0, 0.0, 5.0], [-5.0, 0.0, 5.0])
    x = inputs_for_beam_angles(sc, gx.ravel(), gy.ravel())
    s, u = sc.rays(x)
    n = home_direction(sc)
    ranges = (3000.0 - s @ n) / (u @ n)  # plane n . p = 3000 mm
    R = Rotation.from_euler("zyx", [-60.0, 5.0, 80.0], degrees=True)
    T = np.array([-1200.0, 3000.0, 450.0])
    return _from_head("narrow planar (9 tg, 3x3 +-5 deg, 3 m)", sc, R, T, x, ranges, NOISE["zeng-1996"], coplanar=True)


def chen_zhu_scene() -> Scene:
    """The 12 targets of Chen & Zhu's Table 1 at the pose their method gives (tape ranges, all 12).

    Exact inputs are regenerated from that pose, so the published inputs' own
    errors are not part of the benchmark.
    """
    ts = read_targets(CHEN_ZHU_CSV)
    sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    res = estimate_pose(sc, ts.points, ts.inputs, method="chen-zhu-2016", initial_ranges=ts.initial_ranges)
    R, T = res.rotation, res.translation
    exact, rng_ = sc.inverse(R.inv().apply(ts.points - T))
    return Scene("chen-zhu reference object (12 tg)", sc, R, T, ts.points.copy(), exact, rng_, NOISE["chen-zhu-2016"])


def accuracy_scenes() -> list[Scene]:
    return [wide_angle_scene(), narrow_planar_scene(), chen_zhu_scene()]


# ---------------------------------------------------------------------------------------------- random scenes
def random_scene(
    rng: np.random.Generator,
    *,
    sigma_beam_deg: float = 2e-5,
    fov_deg=(3.0, 20.0),
    n_targets=(4, 30),
    coplanar_share: float = 0.3,
    max_tries: int = 200,
) -> Scene:
    """A random scanner, pose, field of view and target set (4-30 targets, ranges 0.3-20 m).

    About 30 % (``coplanar_share``) of the scenes are coplanar (a plane at a
    random tilt). The beam half field is uniform in ``fov_deg``. The input noise
    is ``sigma_beam_deg`` of beam angle, converted to the scanner's unit.
    """
    preset = str(rng.choice(["zeng-1996", "chen-zhu-2016"]))
    sep = rng.uniform(20.0, 80.0) if preset == "zeng-1996" else rng.uniform(10.0, 60.0)
    gains = tuple(rng.uniform(0.5, 2.0, 2))
    offsets = tuple(rng.uniform(-1.0, 1.0, 2))
    sc = Scanner.from_preset(preset, separation_mm=sep, gain_deg_per_unit=gains, offset_deg=offsets)
    n = int(rng.integers(n_targets[0], n_targets[1] + 1))
    coplanar = bool(rng.random() < coplanar_share)
    base = float(np.exp(rng.uniform(np.log(300.0), np.log(20000.0))))
    fov = rng.uniform(*fov_deg)  # beam half field, deg
    home = home_direction(sc)
    if coplanar:
        # plane through the point at `base` on the home beam, normal tilted up to 60 deg from it
        tilt = np.radians(rng.uniform(0.0, 60.0))
        perp = np.cross(home, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        normal = np.cos(tilt) * home + np.sin(tilt) * perp
        c = base * (normal @ home)
    xs, Ls = [], []
    for _ in range(max_tries):
        ax, ay = rng.uniform(-fov, fov, (2, 4 * n))
        x = inputs_for_beam_angles(sc, ax, ay)
        x = x[sc.within_limits(x)]
        if not len(x):
            continue
        s, u = sc.rays(x)
        if coplanar:
            denom = u @ normal
            with np.errstate(divide="ignore", invalid="ignore"):
                L = (c - s @ normal) / denom
            ok = (np.abs(denom) > 0.3) & np.isfinite(L)
        else:
            L = base * rng.uniform(0.6, 1.6, len(x))
            ok = np.ones(len(x), bool)
        ok &= (L >= 300.0) & (L <= 20000.0)
        xs.append(x[ok])
        Ls.append(L[ok])
        if sum(map(len, xs)) >= n:
            break
    x = np.concatenate(xs)[:n]
    L = np.concatenate(Ls)[:n]
    if len(x) < n:  # field too small for the limits: widen the draw (rare)
        return random_scene(
            rng,
            sigma_beam_deg=sigma_beam_deg,
            fov_deg=fov_deg,
            n_targets=n_targets,
            coplanar_share=coplanar_share,
            max_tries=max_tries,
        )
    R = Rotation.random(random_state=rng)
    T = rng.uniform(-5000.0, 5000.0, 3)
    sigma = sigma_beam_deg / (2.0 if preset == "chen-zhu-2016" else 1.0) / float(np.mean(gains))
    kind = "coplanar" if coplanar else "3D"
    name = f"{preset} d={sep:.1f} n={n} {kind} range~{base / 1000:.2f} m fov+-{fov:.1f}"
    return _from_head(name, sc, R, T, x, L, sigma, coplanar)


# ---------------------------------------------------------------------------------------------- errors, bound
def pose_errors(scene: Scene, rotation: Rotation, translation) -> tuple[float, float]:
    """(|T_est - T_true| in mm, rotation angle of R_est R_true^T in rad)."""
    dT = float(np.linalg.norm(np.asarray(translation) - scene.translation))
    dR = float((rotation * scene.rotation.inv()).magnitude())
    return dT, dR


def predicted_inputs(scene: Scene, w, dT) -> np.ndarray:
    """Inputs predicted for the pose (exp([w]x) R_true, T_true + dT): the ml measurement model."""
    R = Rotation.from_rotvec(w) * scene.rotation
    head = R.inv().apply(scene.points - (scene.translation + dT))
    return scene.scanner.inverse(head)[0]


def whitened_cost(scene: Scene, rotation: Rotation, translation, inputs) -> float:
    """Sum of squared input residuals / sigma^2 of a pose on all targets (unscaled if sigma is 0)."""
    head = rotation.inv().apply(scene.points - np.asarray(translation))
    pred = scene.scanner.inverse(head)[0]
    return float(np.sum(((pred - inputs) / (scene.sigma or 1.0)) ** 2))


def cramer_rao(scene: Scene, *, h_rad: float = 1e-6, h_mm: float = 1e-3):
    """CRB of (w rad, T mm) for Gaussian input noise of std ``scene.sigma`` on both axes.

    Numeric Jacobian (central differences) of the predicted inputs with respect to
    the 6 pose parameters at the truth; CRB = sigma^2 (J^T J)^-1.
    Returns (rms T bound mm, rms R bound rad, CRB (6, 6)).
    """
    J = np.empty((2 * scene.n, 6))
    for k in range(6):
        e = np.zeros(6)
        h = h_rad if k < 3 else h_mm
        e[k] = h
        plus = predicted_inputs(scene, e[:3], e[3:])
        minus = predicted_inputs(scene, -e[:3], -e[3:])
        J[:, k] = ((plus - minus) / (2 * h)).ravel()
    crb = scene.sigma**2 * np.linalg.inv(J.T @ J)
    return float(np.sqrt(np.trace(crb[3:, 3:]))), float(np.sqrt(np.trace(crb[:3, :3]))), crb


def rms_with_error(values) -> tuple[float, float]:
    """RMS of the values and its standard error (delta method on the mean square)."""
    v2 = np.asarray(values, float) ** 2
    if len(v2) < 2:
        return float("nan"), float("nan")
    ms = v2.mean()
    rms = float(np.sqrt(ms))
    se = float(v2.std(ddof=1) / np.sqrt(len(v2)) / (2 * rms)) if rms > 0 else 0.0
    return rms, se


def table(headers: list[str], rows: list[list], *, align: str | None = None) -> str:
    """Plain-text table; ``align`` gives 'l' or 'r' per column (default: first left, rest right)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    align = align or "l" + "r" * (len(headers) - 1)
    out = []
    for i, r in enumerate(cells):
        out.append("  ".join(c.ljust(w) if a == "l" else c.rjust(w) for c, w, a in zip(r, widths, align)))
        if i == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- rendering scene
def ods_frame_scene(n_arrows: int = 5000, seed: int = 0):
    """The ODS frame of the rendering benchmark: the simulated plate and clamp re-meshed to 50 620 triangles,
    ``n_arrows`` measurement points on the plate with a seeded bending-and-twist velocity (mm/s).

    Returns (TriangleMesh, points (n, 3) mm, complex velocity (n, 3) mm/s).
    """
    from sldv_core.sim import plate_mesh

    rng = np.random.default_rng(seed)
    points = np.c_[rng.uniform(0, 300, n_arrows), rng.uniform(0, 200, n_arrows), np.zeros(n_arrows)]
    velocity = np.c_[0.1 * points[:, 1], np.zeros(n_arrows), points[:, 0] * (1 + 0.3j)]
    return plate_mesh(nx=155, ny=80), points, velocity
