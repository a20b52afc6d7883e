"""A head's position from its beams: known synthetic truth, calibrated covariance, named failures."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.exceptions import DegenerateGeometryError, InputError, ShapeMismatchError
from sldv_core.pose import DEFAULT_MAX_MISS_MM, meet_beams


def beams(head, points):
    d = head - points
    return d / np.linalg.norm(d, axis=1)[:, None]


def plate(rng, n=12, size=600.0):
    xy = rng.uniform(0, size, (n, 2))
    return np.column_stack([xy, rng.uniform(-20, 20, n)])


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 40),
    distance=st.floats(300.0, 5000.0),
)
def test_exact_beams_meet_at_the_head(seed, n, distance):
    rng = np.random.default_rng(seed)
    pts = plate(rng, n)
    head = np.array([300.0, 300.0, 0.0]) + distance * np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0])
    m = meet_beams(pts, beams(head, pts), sigma_mm=1.0)
    # A direct 3x3 solve: the error is rounding, a few ulps of the coordinates times the condition of A.
    cond = np.linalg.cond(np.sum(np.eye(3) - np.einsum("ni,nj->nij", beams(head, pts), beams(head, pts)), axis=0))
    assert np.allclose(m.position, head, rtol=0, atol=1e-12 * distance * cond)
    assert np.all(m.miss_mm < 1e-9 * distance * cond)
    np.testing.assert_allclose(m.ranges_mm, np.linalg.norm(head - pts, axis=1), rtol=1e-9)
    assert m.over_tolerance == []


def test_covariance_matches_the_scatter_of_noisy_beams():
    # Lines displaced across the beam by sigma per axis: the stated covariance must match the
    # scatter of 400 repeated estimates. The trace's relative standard error with 400 samples is
    # about sqrt(2/400) = 7 %, so 20 % is 3 standard errors.
    rng = np.random.default_rng(7)
    pts = plate(rng, 8)
    head = np.array([250.0, -400.0, 1800.0])
    sigma = 2.0
    e = beams(head, pts)
    estimates, covs, sigmas = [], [], []
    for _ in range(400):
        shift = rng.normal(0, sigma, pts.shape)
        shift -= np.einsum("ni,ni->n", shift, e)[:, None] * e  # across the beam only
        m = meet_beams(pts + shift, e, max_miss_mm=None)  # keep every beam: plain least squares
        estimates.append(m.position)
        covs.append(m.covariance)
        sigmas.append(m.sigma_mm)
        assert m.sigma_source == "residuals"
    scatter = np.cov(np.array(estimates).T)
    assert np.trace(np.mean(covs, axis=0)) == pytest.approx(np.trace(scatter), rel=0.2)
    # The residual estimate of sigma is unbiased in its square (2n - 3 degrees of freedom).
    assert np.sqrt(np.mean(np.square(sigmas))) == pytest.approx(sigma, rel=0.05)
    assert np.linalg.norm(np.mean(estimates, axis=0) - head) < 3 * np.sqrt(np.trace(scatter) / 400)


def test_a_beam_that_misses_is_named_by_its_point():
    rng = np.random.default_rng(3)
    pts = plate(rng, 10)
    head = np.array([300.0, 300.0, 1500.0])
    aim = np.tile(head, (10, 1))
    aim[6] += [40.0, 0.0, 0.0]  # point P7's beam was recorded 40 mm beside the head
    m = meet_beams(pts, beams(aim, pts), point_ids=[f"P{i + 1}" for i in range(10)])
    assert m.over_tolerance == ["P7"]
    assert m.used.tolist() == [i != 6 for i in range(10)]
    # The others meet at the head, and P7's miss is measured from there: 40 mm across at the
    # head's end becomes 40 * (range of P7 to the head) / (range of P7 to the aim) ~ 40 mm.
    np.testing.assert_allclose(m.position, head, atol=1e-9)
    assert 39.0 < m.miss_mm[6] < 40.0
    assert m.max_miss_mm == DEFAULT_MAX_MISS_MM
    assert "over it: point P7" in m.summary()
    assert "estimated from the misses" in m.summary()
    assert meet_beams(pts, beams(aim, pts), max_miss_mm=100).over_tolerance == []


@pytest.mark.parametrize(
    "change, error, message",
    [
        (lambda p, e: (p[:1], e[:1]), InputError, "at least 2 beams; got 1"),
        (lambda p, e: (p, e * 0.9), InputError, "direction of point 1 is not a unit vector (length 0.9)"),
        (lambda p, e: (p, -e), InputError, "direction of point 1 points away from the head"),
        (lambda p, e: (p, e[:3]), ShapeMismatchError, "different numbers"),
        (lambda p, e: (p, np.tile([0.0, 0.0, 1.0], (len(p), 1))), DegenerateGeometryError, "beams are parallel"),
        (lambda p, e: (p, np.where(np.arange(len(p))[:, None] == 2, np.nan, e)), InputError, "NaN"),
    ],
)
def test_bad_beams_give_one_line_errors(change, error, message):
    rng = np.random.default_rng(0)
    pts = plate(rng, 5)
    p, e = change(pts, beams(np.array([0.0, 0.0, 1000.0]), pts))
    with pytest.raises(error) as info:
        meet_beams(p, e)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_point_ids_are_checked():
    pts = plate(np.random.default_rng(1), 4)
    e = beams(np.array([0.0, 0.0, 900.0]), pts)
    with pytest.raises(InputError, match="point B has more than one beam"):
        meet_beams(pts, e, point_ids=["A", "B", "B", "C"])
    with pytest.raises(ShapeMismatchError, match="point_ids has 3 entries for 4 beams"):
        meet_beams(pts, e, point_ids=["A", "B", "C"])
    with pytest.raises(InputError, match="sigma_mm must be positive"):
        meet_beams(pts, e, sigma_mm=0)
