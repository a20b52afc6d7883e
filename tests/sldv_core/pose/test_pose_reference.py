"""The two published methods reproduce their papers' numbers."""

import numpy as np
import pytest

from sldv_core import MissingRangesError, Scanner, estimate_pose, read_targets

CZ_T = np.array([-1013.7, 63.6, 1515.5])
CZ_R = np.array([[-0.3815, 0.9243, 0.0105], [0.0103, -0.0071, 0.9999], [0.9243, 0.3816, -0.0069]])
CZ_POINT_ERRORS_UM = np.array([173, 79, 466, 309])

ZENG_T = np.array([5000.0, 8000.0, 10000.0])
ZENG_R = np.array([[0.171010, -0.613092, -0.771281], [0.296198, -0.714610, 0.633718], [-0.939693, -0.336824, 0.059391]])


def test_chen_zhu_reproduces_table_2_and_3(data_dir):
    t = read_targets(data_dir / "chen_zhu2016_table1.csv").subset(["1", "2", "5", "9"])
    sc = Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)
    res = estimate_pose(sc, t.points, t.inputs, names=t.names, method="chen-zhu-2016", initial_ranges=t.initial_ranges)
    np.testing.assert_allclose(res.translation, CZ_T, atol=0.2)
    np.testing.assert_allclose(res.R, CZ_R, atol=0.001)
    np.testing.assert_allclose(res.point_error_mm * 1000, CZ_POINT_ERRORS_UM, atol=5)
    assert res.covariance is None and res.excluded == []


def test_zeng_method_recovers_the_simulated_pose_from_consistent_rows(data_dir):
    t = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    good = t.subset([n for n in t.names if n != "5"])
    sc = Scanner.from_preset("zeng-1996", separation_mm=46.0)
    res = estimate_pose(sc, good.points, good.inputs, method="zeng-1996", initial_ranges=2000.0)
    np.testing.assert_allclose(res.translation, ZENG_T, atol=0.05)
    np.testing.assert_allclose(res.R, ZENG_R, atol=2e-5)
    np.testing.assert_allclose(res.ranges_mm, 2500.0, atol=0.01)


def test_zeng_method_is_pulled_by_the_inconsistent_row(data_dir):
    # the reference methods average a bad row in: the reason for the ml method's outlier search
    t = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    sc = Scanner.from_preset("zeng-1996")
    res = estimate_pose(sc, t.points, t.inputs, names=t.names, method="zeng-1996", initial_ranges=2000.0)
    assert np.linalg.norm(res.translation - ZENG_T) > 10.0


@pytest.mark.parametrize("method", ["zeng-1996", "chen-zhu-2016"])
def test_reference_methods_need_range_guesses(method, data_dir):
    t = read_targets(data_dir / "zeng1996_table2_simulated.csv")
    with pytest.raises(MissingRangesError, match="needs initial_ranges"):
        estimate_pose(Scanner.from_preset("zeng-1996"), t.points, t.inputs, method=method)


def test_zeng_method_with_a_target_on_the_centroid():
    # a 3x3 grid: the centre target has no direction from the centroid and must not vote
    from scipy.spatial.transform import Rotation

    sc = Scanner.from_preset("zeng-1996")
    g = np.linspace(-260.0, 260.0, 3)
    head = np.array([[x, y, 3000.0] for x in g for y in g])  # on a plane facing the head
    R = Rotation.from_euler("xyz", [170, 20, -30], degrees=True)
    T = np.array([200.0, -100.0, 3000.0])
    P = T + R.apply(head)  # rounding leaves the centre target 1e-13 mm off the centroid
    X, L = sc.inverse(head)
    res = estimate_pose(sc, P, X, method="zeng-1996", initial_ranges=L)
    np.testing.assert_allclose(res.translation, T, atol=1e-6)
    np.testing.assert_allclose(res.R, R.as_matrix(), atol=1e-9)
