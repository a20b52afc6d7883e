"""Bad input gets an SLDVError subclass whose message names the problem."""

import numpy as np
import pytest

from sldv_core import (
    ConvergenceError,
    DegenerateGeometryError,
    DuplicateTargetsError,
    InputError,
    InputOutOfRangeError,
    NonFiniteError,
    PoseOptions,
    Scanner,
    ShapeMismatchError,
    SLDVError,
    TooFewTargetsError,
    estimate_pose,
    read_targets,
)


@pytest.fixture
def zeng(data_dir):
    t = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    return Scanner.from_preset("zeng-1996"), t


def test_fewer_than_four_targets(zeng):
    sc, t = zeng
    with pytest.raises(TooFewTargetsError, match="at least 4 registration targets; got 3"):
        estimate_pose(sc, t.points[:3], t.inputs[:3])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_values(zeng, bad):
    sc, t = zeng
    P = t.points.copy()
    P[2, 1] = bad
    with pytest.raises(NonFiniteError, match=r"points contains NaN or infinity \(first at index \(2, 1\)\)"):
        estimate_pose(sc, P, t.inputs)
    X = t.inputs.copy()
    X[4, 0] = bad
    with pytest.raises(NonFiniteError, match="inputs contains NaN"):
        estimate_pose(sc, t.points, X)


def test_mismatched_lengths(zeng):
    sc, t = zeng
    with pytest.raises(ShapeMismatchError, match="different numbers of targets.*points: 9, inputs: 8"):
        estimate_pose(sc, t.points, t.inputs[:8])
    with pytest.raises(ShapeMismatchError, match=r"inputs must have shape \(n, 2\)"):
        estimate_pose(sc, t.points, np.c_[t.inputs, t.inputs[:, :1]])
    with pytest.raises(ShapeMismatchError, match="names has 2 entries for 9 targets"):
        estimate_pose(sc, t.points, t.inputs, names=["a", "b"])


def test_duplicate_targets(zeng):
    sc, t = zeng
    P = t.points.copy()
    P[3] = P[1]
    with pytest.raises(DuplicateTargetsError, match="target '4' and target '24' have the same coordinates"):
        estimate_pose(sc, P, t.inputs, names=t.names)
    X = t.inputs.copy()
    X[3] = X[1]
    with pytest.raises(DuplicateTargetsError, match="same scanner inputs"):
        estimate_pose(sc, t.points, X, names=t.names)


def test_collinear_targets(zeng):
    sc, _ = zeng
    P = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0], [350, 0, 0], [500, 0, 0.0]])
    X = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0.0]])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        estimate_pose(sc, P, X)


def test_inputs_outside_the_limits(zeng):
    sc, t = zeng
    X = t.inputs.copy()
    X[5, 1] = 40.0
    with pytest.raises(InputOutOfRangeError, match=r"target '18': inputs \(6.25, 40\) deg are outside"):
        estimate_pose(sc, t.points, X, names=t.names)


def test_a_fit_that_does_not_converge(zeng):
    sc, t = zeng
    with pytest.raises(ConvergenceError, match="did not converge in 1 iterations"):
        estimate_pose(sc, t.points, t.inputs + 0.3, options=PoseOptions(max_iterations=1, detect_outliers=False))


def test_unknown_method_and_options(zeng):
    sc, t = zeng
    with pytest.raises(InputError, match="unknown pose method 'dlt'"):
        estimate_pose(sc, t.points, t.inputs, method="dlt")
    with pytest.raises(InputError, match="unknown calibration parameter 'focus'"):
        estimate_pose(sc, t.points, t.inputs, options=PoseOptions(calibrate=["focus"]))
    with pytest.raises(InputError, match="input_sigma must be positive"):
        estimate_pose(sc, t.points, t.inputs, options=PoseOptions(input_sigma=-1))
    with pytest.raises(InputError, match="scanner must be a Scanner"):
        estimate_pose("zeng-1996", t.points, t.inputs)
    with pytest.raises(InputError, match="self-calibration is available with method='ml' only"):
        estimate_pose(
            sc, t.points, t.inputs, method="zeng-1996", initial_ranges=2000, options=PoseOptions(calibrate=["gain_x"])
        )


def test_errors_are_also_builtin_value_errors(zeng):
    sc, t = zeng
    with pytest.raises(ValueError):
        estimate_pose(sc, t.points[:2], t.inputs[:2])
    assert issubclass(TooFewTargetsError, SLDVError)
