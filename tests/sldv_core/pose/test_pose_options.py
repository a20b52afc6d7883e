"""PoseOptions: checked when made (by type and message), frozen, and each setting reaching the fit's result."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sldv_core as sldv
from sldv_core import ConvergenceError, InputError, PoseOptions, ShapeMismatchError


@pytest.fixture
def chen(data_dir):
    return sldv.read_targets(data_dir / "chen_zhu2016_table1.csv"), sldv.Scanner.from_preset(
        "chen-zhu-2016", separation_mm=34.5
    )


@pytest.fixture
def zeng(data_dir):
    return sldv.read_targets(data_dir / "zeng1996_table2_simulated.csv"), sldv.Scanner.from_preset("zeng-1996")


def test_defaults_and_normalised_values():
    opt = PoseOptions()
    assert (opt.input_sigma, opt.detect_outliers, opt.outlier_alpha, opt.calibrate, opt.max_iterations) == (
        None,
        True,
        1e-3,
        (),
        200,
    )
    opt = PoseOptions(
        input_sigma=np.float32(0.5),
        detect_outliers=np.bool_(False),
        outlier_alpha=np.float64(0.01),
        calibrate=["gain_x", "separation"],
        max_iterations=np.int64(7),
    )
    assert type(opt.input_sigma) is float and opt.input_sigma == 0.5
    assert opt.detect_outliers is False and type(opt.outlier_alpha) is float
    assert opt.calibrate == ("gain_x", "separation") and type(opt.max_iterations) is int
    assert PoseOptions(calibrate="gain_y").calibrate == ("gain_y",)
    assert PoseOptions(input_sigma=[2e-3]).input_sigma == 2e-3
    assert PoseOptions(input_sigma=np.array([1e-3, 2e-3])).input_sigma == (1e-3, 2e-3)


def test_frozen_hashable_and_replace_checks_again():
    opt = PoseOptions(calibrate=["gain_x"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.max_iterations = 5
    assert opt == PoseOptions(calibrate=("gain_x",)) and hash(opt) == hash(PoseOptions(calibrate="gain_x"))
    assert dataclasses.replace(opt, max_iterations=5).max_iterations == 5
    with pytest.raises(InputError, match=r"^PoseOptions.max_iterations must be an integer >= 1; got 0$"):
        dataclasses.replace(opt, max_iterations=0)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(input_sigma=0), InputError, "PoseOptions.input_sigma must be positive and finite; got 0"),
        (dict(input_sigma=-1e-3), InputError, "PoseOptions.input_sigma must be positive and finite; got -0.001"),
        (dict(input_sigma=float("nan")), InputError, "PoseOptions.input_sigma must be positive and finite; got nan"),
        (
            dict(input_sigma=(1e-3, 0.0)),
            InputError,
            "PoseOptions.input_sigma must be positive and finite; got (0.001, 0.0)",
        ),
        (dict(input_sigma=True), InputError, "PoseOptions.input_sigma must be a positive number or two; got True"),
        (dict(input_sigma="1e-3"), InputError, "PoseOptions.input_sigma must be a positive number or two; got '1e-3'"),
        (
            dict(input_sigma=[1e-3, 1e-3, 1e-3]),
            ShapeMismatchError,
            "PoseOptions.input_sigma must be one number or one per axis (X, Y); got shape (3,)",
        ),
        (dict(detect_outliers=1), InputError, "PoseOptions.detect_outliers must be True or False; got 1"),
        (dict(detect_outliers="no"), InputError, "PoseOptions.detect_outliers must be True or False; got 'no'"),
        (dict(outlier_alpha=0), InputError, "PoseOptions.outlier_alpha must be a number in (0, 1); got 0"),
        (dict(outlier_alpha=1.0), InputError, "PoseOptions.outlier_alpha must be a number in (0, 1); got 1.0"),
        (dict(outlier_alpha=float("inf")), InputError, "PoseOptions.outlier_alpha must be a number in (0, 1); got inf"),
        (dict(outlier_alpha="0.01"), InputError, "PoseOptions.outlier_alpha must be a number in (0, 1); got '0.01'"),
        (dict(outlier_alpha=None), InputError, "PoseOptions.outlier_alpha must be a number in (0, 1); got None"),
        (
            dict(calibrate=["focus"]),
            InputError,
            "PoseOptions.calibrate: unknown calibration parameter 'focus'; "
            "choose one of separation, gain_x, gain_y, offset_x, offset_y",
        ),
        (
            dict(calibrate=("gain_x", "gain_x")),
            InputError,
            "PoseOptions.calibrate: calibration parameter gain_x is named twice",
        ),
        (
            dict(calibrate=3),
            InputError,
            "PoseOptions.calibrate must be a parameter name or a sequence of them; got 3",
        ),
        (
            dict(calibrate=None),
            InputError,
            "PoseOptions.calibrate must be a parameter name or a sequence of them; got None",
        ),
        (dict(max_iterations=0), InputError, "PoseOptions.max_iterations must be an integer >= 1; got 0"),
        (dict(max_iterations=10.0), InputError, "PoseOptions.max_iterations must be an integer >= 1; got 10.0"),
        (dict(max_iterations=True), InputError, "PoseOptions.max_iterations must be an integer >= 1; got True"),
    ],
)
def test_bad_values_are_named(kwargs, error, message):
    with pytest.raises(error) as exc:
        PoseOptions(**kwargs)
    assert str(exc.value) == message


def test_options_must_be_pose_options(chen):
    t, sc = chen
    with pytest.raises(InputError, match=r"^options must be a PoseOptions; got dict$"):
        sldv.estimate_pose(sc, t.points, t.inputs, options={"input_sigma": 1e-3})
    with pytest.raises(TypeError, match="input_sigma"):  # the settings are no longer keywords of their own
        sldv.estimate_pose(sc, t.points, t.inputs, input_sigma=1e-3)


def test_no_options_is_the_default_options(chen):
    t, sc = chen
    a = sldv.estimate_pose(sc, t.points, t.inputs, names=t.names)
    b = sldv.estimate_pose(sc, t.points, t.inputs, names=t.names, options=PoseOptions())
    assert a.excluded == b.excluded == ["1", "3"]
    assert np.array_equal(a.translation, b.translation) and np.array_equal(a.covariance, b.covariance)


def test_calibrate_takes_effect(chen):
    # Chen & Zhu's corner targets 1 and 3 disagree with the nominal X gain: freeing it keeps them (docs/guide.md)
    t, sc = chen
    res = sldv.estimate_pose(sc, t.points, t.inputs, names=t.names, options=PoseOptions(calibrate="gain_x"))
    assert res.excluded == [] and list(res.calibration) == ["gain_x"]
    g = res.calibration["gain_x"]
    assert g["value"] == pytest.approx(0.990, abs=5e-4) and g["std"] == pytest.approx(0.00084, abs=5e-5)
    assert res.scanner.gain_deg_per_unit[0] == pytest.approx(g["value"], rel=1e-12)
    with pytest.raises(InputError, match="self-calibration is available with method='ml' only"):
        sldv.estimate_pose(
            sc, t.points, t.inputs, method="zeng-1996", initial_ranges=2000.0, options=PoseOptions(calibrate="gain_x")
        )


def test_max_iterations_takes_effect(zeng):
    t, sc = zeng
    every = PoseOptions(detect_outliers=False)
    res = sldv.estimate_pose(sc, t.points, t.inputs, options=every)
    assert res.iterations == 11
    assert (
        sldv.estimate_pose(sc, t.points, t.inputs, options=dataclasses.replace(every, max_iterations=11)).iterations
        == 11
    )
    with pytest.raises(ConvergenceError, match="did not converge in 10 iterations"):
        sldv.estimate_pose(sc, t.points, t.inputs, options=dataclasses.replace(every, max_iterations=10))


def test_detect_outliers_and_alpha_take_effect(zeng, chen):
    t, sc = zeng
    assert sldv.estimate_pose(sc, t.points, t.inputs, names=t.names).excluded == ["5"]
    kept = sldv.estimate_pose(sc, t.points, t.inputs, names=t.names, options=PoseOptions(detect_outliers=False))
    assert kept.excluded == [] and not kept.outlier.any()
    t, sc = chen
    excluded = {
        alpha: sldv.estimate_pose(
            sc, t.points, t.inputs, names=t.names, options=PoseOptions(outlier_alpha=alpha)
        ).excluded
        for alpha in (1e-6, 1e-3, 0.3)
    }
    assert excluded == {1e-6: [], 1e-3: ["1", "3"], 0.3: ["1", "3", "8", "9"]}


def test_input_sigma_takes_effect(chen):
    # a known input noise is reported as given and scales the covariance by its square (no scale estimated)
    t, sc = chen
    one, two = (
        sldv.estimate_pose(sc, t.points, t.inputs, options=PoseOptions(input_sigma=s, detect_outliers=False))
        for s in (1e-3, 2e-3)
    )
    free = sldv.estimate_pose(sc, t.points, t.inputs, options=PoseOptions(detect_outliers=False))
    assert one.input_sigma == pytest.approx(1e-3, rel=1e-12) and two.input_sigma == pytest.approx(2e-3, rel=1e-12)
    assert free.input_sigma == pytest.approx(free.rms_residual_input * np.sqrt(24 / free.dof), rel=0.05)
    np.testing.assert_allclose(one.translation, two.translation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(two.covariance, 4 * one.covariance, rtol=1e-6)


def test_one_options_object_serves_every_placement():
    rig = sldv.SimulatedRig.default(seed=2, n_points=4)
    fit = PoseOptions(input_sigma=rig.input_sigma)
    for k in range(len(rig.heads)):
        ts = rig.register(k)
        res = sldv.estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names, options=fit)
        assert res.input_sigma == pytest.approx(rig.input_sigma, rel=1e-12)
        assert np.linalg.norm(res.translation - rig.heads[k].translation) < 5.0  # mm, at metres of standoff
