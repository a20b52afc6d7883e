"""The maximum-likelihood method: outliers, agreement, uncertainty, calibration."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sldv_core import CalibrationWarning, PoseOptions, Scanner, estimate_pose, read_targets
from sldv_core.pose import calibrate_scanner

ZENG_T = np.array([5000.0, 8000.0, 10000.0])
ZENG_R = np.array([[0.171010, -0.613092, -0.771281], [0.296198, -0.714610, 0.633718], [-0.939693, -0.336824, 0.059391]])


def test_zeng_table_names_exactly_the_inconsistent_row(data_dir):
    t = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    res = estimate_pose(Scanner.from_preset("zeng-1996"), t.points, t.inputs, names=t.names)
    assert res.excluded == ["5"]
    k = res.names.index("5")
    assert res.outlier_sigma[k] > 1000  # far beyond the rounding noise of the table
    assert res.residual_mm[k] > 10
    np.testing.assert_allclose(res.translation, ZENG_T, atol=0.01)
    np.testing.assert_allclose(res.R, ZENG_R, atol=1e-5)
    assert "OUTLIER" in res.summary()


def test_ml_without_ranges_agrees_with_chen_zhu_with_tape_ranges(data_dir):
    t = read_targets(data_dir / "chen_zhu2016_table1.csv")
    sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    cz = estimate_pose(sc, t.points, t.inputs, method="chen-zhu-2016", initial_ranges=t.initial_ranges)
    ml = estimate_pose(sc, t.points, t.inputs, names=t.names, options=PoseOptions(detect_outliers=False))
    assert ml.excluded == [] and len(ml.names) == 12
    dw = (cz.rotation * ml.rotation.inv()).as_rotvec()
    dT = cz.translation - ml.translation
    std = ml.std
    assert np.all(np.abs(dw) <= 2 * std[:3]), (dw, std[:3])
    assert np.all(np.abs(dT) <= 2 * std[3:]), (dT, std[3:])


def test_chen_zhu_data_reveal_an_x_gain_error(data_dir):
    # The corner targets 1 and 3 (the extremes of the X voltage) disagree with the rest
    # unless the X gain is freed: the ml fit finds a ~1 % gain error instead of blaming targets.
    t = read_targets(data_dir / "chen_zhu2016_table1.csv")
    sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    res = estimate_pose(sc, t.points, t.inputs, names=t.names, options=PoseOptions(calibrate=["gain_x"]))
    assert res.excluded == []
    gx = res.calibration["gain_x"]
    assert gx["determined"] and abs(gx["value"] - 0.990) < 0.003 and gx["std"] < 0.002
    plain = estimate_pose(sc, t.points, t.inputs, options=PoseOptions(detect_outliers=False))
    assert res.rms_residual_input < 0.5 * plain.rms_residual_input
    # without calibration the default fit sets the corners aside, and says why they may disagree
    default = estimate_pose(sc, t.points, t.inputs, names=t.names)
    assert default.excluded == ["1", "3"]
    hint = [w for w in default.warnings if "targets 1, 3 agree with the others if the scanner's gain_x " in w]
    assert len(hint) == 1
    assert abs(float(hint[0].split("gain_x ")[1].split()[0]) - 0.990) < 0.003
    assert "try PoseOptions(calibrate=['gain_x'])" in default.summary()


def _scene(rng, n=12, preset="chen-zhu-2016", sigma=0.0, span=8.0, lo=1500, hi=4000):
    sc = Scanner.from_preset(preset)
    x = rng.uniform(-span, span, (n, 2))
    q = sc.points(x, rng.uniform(lo, hi, n))
    R = Rotation.random(random_state=int(rng.integers(1 << 31)))
    T = rng.uniform(-3000, 3000, 3)
    return sc, T + R.apply(q), x + rng.normal(0, sigma, x.shape) if sigma else x, R, T


def test_covariance_matches_the_monte_carlo_spread(rng):
    sc, P, X0, R, T = _scene(rng, sigma=0.0)
    sigma = 0.002
    errs, covs = [], []
    for _ in range(300):
        X = X0 + rng.normal(0, sigma, X0.shape)
        res = estimate_pose(sc, P, X, options=PoseOptions(input_sigma=sigma, detect_outliers=False))
        errs.append(np.r_[(R * res.rotation.inv()).as_rotvec(), T - res.translation])
        covs.append(res.covariance)
    errs = np.array(errs)
    C = np.mean(covs, axis=0)
    # normalised squared errors follow chi2(6): mean 6
    nees = np.einsum("ni,ij,nj->n", errs, np.linalg.inv(C), errs)
    assert 5.0 < nees.mean() < 7.0
    np.testing.assert_allclose(np.sqrt(np.diag(np.cov(errs.T))), np.sqrt(np.diag(C)), rtol=0.15)


def test_estimated_noise_scale(rng):
    sc, P, X, R, T = _scene(rng, n=30, sigma=0.003)
    res = estimate_pose(sc, P, X)
    assert res.input_sigma == pytest.approx(0.003, rel=0.25)
    assert res.excluded == []


def test_a_typo_in_a_coordinate_is_found_and_named(rng):
    sc, P, X, R, T = _scene(rng, n=10, sigma=0.0005)
    names = [f"T{k}" for k in range(10)]
    P = P.copy()
    P[6, 2] += 25.0  # a slip of the pen, 25 mm
    res = estimate_pose(sc, P, X, names=names, options=PoseOptions(input_sigma=0.0005))
    assert res.excluded == ["T6"]
    assert res.residual_mm[6] == pytest.approx(25.0, rel=0.5)
    assert np.linalg.norm(res.translation - T) < 1.0


def test_target_coordinate_uncertainty_widens_the_covariance(rng):
    sc, P, X, R, T = _scene(rng, n=12, sigma=0.0005)
    a = estimate_pose(sc, P, X, options=PoseOptions(input_sigma=0.0005, detect_outliers=False))
    b = estimate_pose(sc, P, X, target_sigma_mm=1.0, options=PoseOptions(input_sigma=0.0005, detect_outliers=False))
    assert np.all(b.std > a.std)
    assert np.linalg.norm(b.translation - T) < 10


def test_self_calibration_recovers_separation_and_gains():
    rng = np.random.default_rng(7)
    true = Scanner.from_preset("zeng-1996", separation_mm=52.0, gain_deg_per_unit=(1.02, 0.97))
    placements = []
    for k in range(3):
        x = rng.uniform(-20, 20, (25, 2))
        q = true.points(x, rng.uniform(300, 900, 25))  # close range: the separation shows
        R = Rotation.from_euler("xyz", rng.uniform(-180, 180, 3), degrees=True)
        placements.append((R.apply(q) + rng.uniform(-500, 500, 3), x + rng.normal(0, 1e-4, x.shape)))
    nominal = Scanner.from_preset("zeng-1996")
    res = calibrate_scanner(nominal, placements, input_sigma=1e-4)
    assert not res.warnings
    p = res.parameters
    assert abs(p["separation"]["value"] - 52.0) < 4 * p["separation"]["std"] < 2.0
    assert abs(p["gain_x"]["value"] - 1.02) < 4 * p["gain_x"]["std"]
    assert abs(p["gain_y"]["value"] - 0.97) < 4 * p["gain_y"]["std"]
    assert res.scanner.separation_mm == pytest.approx(p["separation"]["value"])


def test_undeterminable_separation_warns_and_keeps_nominal(rng):
    # narrow field at long range: the separation is invisible in the data
    sc, P, X, R, T = _scene(rng, n=9, sigma=0.0005, span=0.5, lo=8000, hi=9000)
    with pytest.warns(CalibrationWarning, match="cannot determine the scanner's separation"):
        res = estimate_pose(sc, P, X, options=PoseOptions(input_sigma=0.0005, calibrate=["separation"]))
    assert res.calibration["separation"]["determined"] is False
    assert res.scanner.separation_mm == sc.separation_mm


def test_every_undeterminable_parameter_is_dropped(rng):
    sc, P, X, R, T = _scene(rng, n=9, sigma=0.0005, span=0.5, lo=8000, hi=9000)
    with pytest.warns(CalibrationWarning) as record:
        res = estimate_pose(
            sc, P, X, options=PoseOptions(input_sigma=0.0005, calibrate=["separation", "offset_x", "offset_y"])
        )
    assert len(record) == 3
    assert res.scanner == sc
    assert np.linalg.norm(res.translation - T) < 50
