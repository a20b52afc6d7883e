"""Without an LDV noise, fusion estimates it from the residuals of points measured by more than 3 heads."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.fusion import LineFuser, beam_check, fuse


def _directions(rng, n_points, n_heads):
    e = rng.normal(size=(n_points, n_heads, 3))
    return e / np.linalg.norm(e, axis=2, keepdims=True)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_heads=st.integers(4, 7), n_lines=st.integers(1, 5))
def test_the_estimate_is_the_pooled_residual_sum_of_squares_of_explicit_least_squares(seed, n_heads, n_lines):
    rng = np.random.default_rng(seed)
    n = 6
    e = _directions(rng, n, n_heads)
    y = rng.normal(size=(n, n_heads, n_lines)) + 1j * rng.normal(size=(n, n_heads, n_lines))
    y[0, 0] = np.nan  # a head that did not measure point 0: it counts n_heads - 4 there
    res = fuse(e, y, max_condition=1e9)
    rss = dof = 0
    for i in range(n):
        if not res.fused[i]:
            continue
        m = np.isfinite(y[i, :, 0])
        if m.sum() <= 3:
            continue
        for part in (y[i][m].real, y[i][m].imag):
            v, *_ = np.linalg.lstsq(e[i][m], part, rcond=None)
            rss += ((part - e[i][m] @ v) ** 2).sum()
            dof += (m.sum() - 3) * n_lines
    if dof == 0:
        assert res.ldv_noise == "none" and res.ldv_sigma_estimate_mm_s is None
        return
    assert res.ldv_noise == "estimated" and res.ldv_sigma_dof == dof
    assert res.ldv_sigma_estimate_mm_s == pytest.approx(np.sqrt(rss / dof), rel=1e-9)
    # used: the covariance is that noise through (E^T E)^-1
    i = int(np.flatnonzero(res.fused)[0])
    m = np.isfinite(y[i, :, 0])
    want = res.ldv_sigma_estimate_mm_s**2 * np.linalg.inv(e[i][m].T @ e[i][m])
    np.testing.assert_allclose(res.covariance[i], want, rtol=1e-9, atol=1e-12)
    assert (
        "estimated from the least squares residuals" in res.notes[0] and f"({dof} degrees of freedom)" in res.notes[0]
    )


def test_blocks_fused_in_place_pool_the_same_estimate_as_all_lines_at_once():
    rng = np.random.default_rng(5)
    e = _directions(rng, 40, 5)
    y = rng.normal(size=(40, 5, 9)) + 1j * rng.normal(size=(40, 5, 9))
    whole = fuse(e, y, max_condition=1e9)
    fz = LineFuser(e, np.ones((40, 5), bool), max_condition=1e9)
    for a in (0, 1, 4):  # a one-line block (its own path) and wider ones, each over its readings
        b = {0: 1, 1: 4, 4: 9}[a]
        fz.apply(np.ascontiguousarray(y[:, :, a:b]), in_place=True)
    assert fz.noise_estimate()[1] == whole.ldv_sigma_dof == 40 * 2 * 2 * 9
    assert fz.noise_estimate()[0] == pytest.approx(whole.ldv_sigma_estimate_mm_s, rel=1e-12)


def test_a_given_noise_or_three_heads_estimate_nothing():
    rng = np.random.default_rng(1)
    e = _directions(rng, 5, 4)
    y = rng.normal(size=(5, 4))
    given_ = fuse(e, y, ldv_sigma_mm_s=0.3, max_condition=1e9)
    assert given_.ldv_noise == "given" and given_.ldv_sigma_estimate_mm_s is None and given_.notes == ()
    three = fuse(e[:, :3], y[:, :3], max_condition=1e9)
    assert three.ldv_noise == "none" and three.covariance is None and three.ldv_sigma_dof == 0
    off = fuse(e, y, max_condition=1e9, estimate_noise=False)
    assert off.ldv_noise == "none" and off.covariance is None


def test_beam_check_tolerance_grows_with_the_pose_covariance_and_has_a_floor():
    from scipy.spatial.transform import Rotation

    from sldv_core import Pose, Scanner

    sc = Scanner.from_preset("chen-zhu-2016")
    pose = Pose(Rotation.identity(), [1600.0, 0, 0])
    pts = np.array([[0.0, 0, 0], [0, 50.0, 0]])
    x, _ = sc.inverse(pose.structure_to_head(pts))
    miss, tol = beam_check(sc, pose, x, pts)
    assert miss.max() < 1e-9 and tol.tolist() == [2.0, 2.0]
    # 1 mrad rotation sd about z at 1.6 m: the beam moves 1.6 mm sd across itself; 5 sigma = 8 mm
    cov = np.diag([0.0, 0.0, 1e-6, 0.0, 0.0, 0.0])
    miss, tol = beam_check(sc, Pose(pose.rotation, pose.translation, cov), x, pts)
    assert tol[0] == pytest.approx(5 * 1.6, rel=1e-6)
    miss, tol = beam_check(sc, pose, x[::-1], pts, tolerance_mm=10.0)
    assert tol.tolist() == [10.0, 10.0] and miss.min() > 45
