"""A campaign's fusion checks each measurement's beam against its point, and estimates a noise not given."""

from __future__ import annotations

import numpy as np
import pytest

from sldv_core import Campaign, SimulatedRig, aim, estimate_pose
from sldv_core.campaign import beam_misses, campaign_result, fuse_campaign
from sldv_core.sim import look_at_pose

N_LINES = 8


def _rig(n_heads: int, seed: int = 2, n_points: int = 150) -> SimulatedRig:
    rig = SimulatedRig.default(seed=seed, n_points=n_points)
    c = rig.measurement_points.mean(axis=0)
    extra = [look_at_pose(c + [300, 200, 1500], c), look_at_pose(c + [-400, 500, 1400], c)]
    return rig.with_heads(rig.heads + extra[: n_heads - 3])


def _campaign(rig, path=None, *, registered=False, inputs_of=None, meta=None) -> Campaign:
    """Every head measures every point on N_LINES lines; ``inputs_of[k]``: the head whose scan list head k ran."""
    kw = dict(point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals, meta=meta or {})
    c = Campaign.create(path, **kw) if path is not None else Campaign(**kw)
    rng = np.random.default_rng(7)
    for k, head in enumerate(rig.heads):
        if registered:
            ts = rig.register(k, rng=rng)
            pose = estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names)
        else:
            pose = head
        pid = c.add_placement(rig.scanner, pose=pose)
        src = k if inputs_of is None else inputs_of.get(k, k)
        x = aim(rig.scanner, rig.heads[src], rig.measurement_points).inputs
        vals = np.stack([rig.measure_los(src, x, rng=rng) for _ in range(N_LINES)], axis=1)
        c.append_measurements(pid, rig.point_ids, vals, frequency_hz=40.0 + np.arange(N_LINES), inputs=x)
    return c


def test_the_noise_estimated_from_four_heads_matches_the_simulated_ldv_noise():
    rig = _rig(4)
    c = _campaign(rig)  # the true poses: the residuals are the LDV noise alone
    res = fuse_campaign(c, lines_per_block=3)  # pooled over three blocks
    dof = len(rig.point_ids) * (4 - 3) * 2 * N_LINES
    assert res.ldv_noise == "estimated" and res.ldv_sigma_dof == dof == 2400
    # sigma^2 * dof / truth^2 is chi-square(dof): sd of sigma_hat / sigma = 1 / sqrt(2 dof) = 1.4 %; 4 sd
    assert res.ldv_sigma_estimate_mm_s == pytest.approx(rig.ldv_sigma_mm_s, rel=4 / np.sqrt(2 * dof))
    assert res.info["ldv_noise"] == {"source": "estimated", "sigma_mm_s": res.ldv_sigma_estimate_mm_s, "dof": dof}
    # used for the uncertainty: the truth falls in the 95 % ellipsoids about 95 % of the time
    err = res.velocity[:, :, 0] - rig.velocity(rig.measurement_points)
    d2 = np.einsum("pi,pij,pj->p", err.real, np.linalg.inv(res.covariance), err.real)
    assert 0.88 < np.mean(d2 <= 7.815) < 0.995
    # with the same noise given, the estimate is not made and the result is the same
    given = fuse_campaign(c, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    assert given.ldv_noise == "given" and given.info["ldv_noise"]["source"] == "given"
    np.testing.assert_allclose(given.velocity, res.velocity, rtol=1e-12, atol=1e-12)


def test_stored_the_estimate_comes_back_with_its_covariance_and_its_note(tmp_path):
    rig = _rig(5, n_points=30)
    c = _campaign(rig, tmp_path / "run.sldv")
    from sldv_core.campaign import fuse_campaign_blocks

    stored = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=2))  # streamed: the estimate is complete at commit
    memory = fuse_campaign(c)
    assert stored.ldv_sigma_estimate_mm_s == pytest.approx(memory.ldv_sigma_estimate_mm_s, rel=1e-9)
    back = campaign_result(c)
    assert back.ldv_noise == "estimated" and back.ldv_sigma_dof == 30 * 2 * 2 * N_LINES
    np.testing.assert_allclose(back.covariance, memory.covariance, rtol=1e-9)
    assert len(back.notes) == 1 and back.notes[0].startswith("LDV noise not given: estimated from the least squares")
    assert f"sigma {memory.ldv_sigma_estimate_mm_s:.3g} mm/s ({back.ldv_sigma_dof} degrees of freedom)" in back.notes[0]
    c.store_fusion(memory)  # stored whole: its variances are kept without the estimate, which comes back once
    np.testing.assert_allclose(campaign_result(c).covariance, memory.covariance, rtol=1e-12)
    c.close()


def test_three_heads_without_noise_say_the_uncertainty_is_the_pose_term_only():
    rig = _rig(3, n_points=10)
    c = _campaign(rig)
    res = campaign_result(c)
    assert res.ldv_noise == "none" and any("uncertainty holds the pose term only" in n for n in res.notes)


def test_the_measurements_of_another_heads_scan_list_are_named_and_a_correct_campaign_names_none():
    rig = _rig(3, n_points=40)
    good = _campaign(rig, registered=True)  # estimated poses with their covariances
    assert beam_misses(good) == []
    res = fuse_campaign(good)
    assert res.info["beam_check"]["n_checked"] == 120 and res.info["beam_check"]["n_misses"] == 0
    assert not any("miss" in n for n in campaign_result(good).notes)
    # P1's readings were taken with P2's scan list: every beam of P1 misses its point, by far
    bad = _campaign(rig, registered=True, inputs_of={0: 1})
    misses = beam_misses(bad)
    assert {m.placement_id for m in misses} == {"P1"} and sorted(m.point_id for m in misses) == sorted(rig.point_ids)
    assert min(m.miss_mm for m in misses) > 10 * max(m.tolerance_mm for m in misses)
    res = fuse_campaign(bad)
    assert res.fused.all()  # well conditioned all the same: which is why the check is needed
    check = res.info["beam_check"]
    assert check["n_misses"] == 40 and [m[:2] for m in check["misses"]] == [["P1", m.point_id] for m in misses]
    note = [n for n in campaign_result(bad).notes if "miss the points" in n]
    assert len(note) == 1 and note[0].startswith("the beams of 40 of 120 measurements miss the points")
    assert f"P1 {misses[0].point_id}: {misses[0].miss_mm:.3g} mm > " in note[0] and "and 35 more" in note[0]
