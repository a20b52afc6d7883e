"""Property: a noise-free scene's pose is recovered by ml from no guesses, every time."""

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sldv_core import Scanner, estimate_pose


@st.composite
def scenes(draw):
    preset = draw(st.sampled_from(["zeng-1996", "chen-zhu-2016"]))
    sc = Scanner.from_preset(
        preset,
        separation_mm=draw(st.floats(0.0, 80.0)),
        gain_deg_per_unit=(draw(st.floats(0.5, 1.5)), draw(st.floats(0.5, 1.5))),
        offset_deg=(draw(st.floats(-1, 1)), draw(st.floats(-1, 1))),
    )
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(4, 30))
    span = draw(st.floats(0.05, 0.9))
    lim = np.array(sc.input_limits)
    x = rng.uniform(lim[:, 0] * span, lim[:, 1] * span, (n, 2))
    s, u = sc.rays(x)
    if draw(st.booleans()):  # coplanar targets: the beams hit one plane
        centre = np.exp(rng.uniform(np.log(300), np.log(20000))) * u.mean(axis=0)
        normal = rng.normal(size=3)
        normal = normal / np.linalg.norm(normal) - 2.0 * u.mean(axis=0)
        L = ((centre - s) @ normal) / (u @ normal)
        keep = (L > 300) & (L < 20000)
        x, s, u, L = x[keep], s[keep], u[keep], L[keep]
        assume(len(x) >= 4)
    else:
        L = np.exp(rng.uniform(np.log(300), np.log(20000), len(x)))
    q = s + L[:, None] * u
    centred = q - q.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    assume(sv[1] > 1e-3 * sv[0])  # not collinear
    R = Rotation.from_quat(
        draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
    )
    T = np.array(draw(st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3)))
    return sc, T + R.apply(q), x, R, T


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(scene=scenes())
def test_ml_recovers_any_noise_free_pose_without_guesses(scene):
    sc, P, X, R, T = scene
    res = estimate_pose(sc, P, X)
    assert res.excluded == []
    np.testing.assert_allclose(res.translation, T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.R, R.as_matrix(), rtol=0, atol=1e-6)
