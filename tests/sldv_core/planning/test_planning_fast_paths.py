"""The planner's cached per-head terms score exactly as the terms computed afresh on every addition did."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.planning import _search as ps
from sldv_core.pose import Scanner
from sldv_core.sim import plate_mesh


def old_plus(ctx, mom, views, k):
    """Moments.plus as it was: e e^T of the chosen heads computed on each call."""
    k = np.asarray(k).reshape(-1)
    ok = views.ok[k].astype(float)
    ee = ps._outer6(views.e[k]) * ok
    w = 1.0 / ctx.ldv_sigma_mm_s**2
    return ps.Moments(mom.n_w + w * ee, mom.b + (w * w) * views.var[k] * ee, mom.n_u + ee, mom.count + ok)


def context(seed: int, sigma: float):
    rng = np.random.default_rng(seed)
    mesh = plate_mesh(nx=6, ny=4, clamp_mm=None)
    pts = np.c_[rng.uniform(20, 280, (30, 2)), np.zeros(30)]
    ctx = ps.Context(
        scanner=Scanner.from_preset("chen-zhu-2016"),
        mesh=mesh,
        points=pts,
        normals=np.tile([0.0, 0.0, 1.0], (30, 1)),
        max_incidence_deg=70.0,
        max_condition=100.0,
        targets=None,
        input_sigma=2e-3,
        ldv_sigma_mm_s=sigma,
        velocity_rms_mm_s=100.0,
        tolerance_mm=None,
        engine="numpy",
    )
    centre = pts.mean(axis=0)
    dirs = rng.normal(size=(12, 3))
    dirs[:, 2] = np.abs(dirs[:, 2]) + 0.5
    cand = centre + 1500.0 * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    return ctx, ps.views_at(ctx, cand, np.broadcast_to(centre, cand.shape))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), sigma=st.floats(0.05, 2.0))
def test_cached_terms_give_the_same_moments_and_scores(seed, sigma):
    ctx, views = context(seed, sigma)
    base = ps.Moments.of(ctx, views, [0, 3])
    pool = np.arange(len(views.poses))
    new = base.plus(ctx, views, pool)
    old = old_plus(
        ctx, old_plus(ctx, old_plus(ctx, ps.Moments.of(ctx, views, []), views, [0]), views, [3]), views, pool
    )
    for a, b in zip(dataclasses.astuple(new), dataclasses.astuple(old)):
        assert np.array_equal(a, b)  # bit for bit
    # a changed LDV noise (another context on the same views) is not served the old weights
    ctx2 = dataclasses.replace(ctx, ldv_sigma_mm_s=2 * sigma)
    again = ps.Moments.of(ctx2, views, [1]).plus(ctx2, views, pool)
    expect = old_plus(ctx2, old_plus(ctx2, ps.Moments.of(ctx2, views, []), views, [1]), views, pool)
    for a, b in zip(dataclasses.astuple(again), dataclasses.astuple(expect)):
        assert np.array_equal(a, b)
    # views taken or joined start afresh and agree with the whole
    part = views.take([2, 5])
    assert np.array_equal(ps.Moments.of(ctx, part, [1]).n_w, ps.Moments.of(ctx, views, [5]).n_w)
    n_cov, mean = ps.batch_scores(ctx, views, base, pool)
    fresh = [ps.score(ctx, old_plus(ctx, base, views, [j])) for j in pool]
    assert n_cov.tolist() == [int(f[0][0]) for f in fresh]
    assert np.array_equal(mean, np.array([f[1][0] for f in fresh]))
