"""Placement planning: conditioning and coverage against the demo's rig, predictions against a simulated campaign."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from sldv_core import (
    InputError,
    InputOutOfRangeError,
    PlanOptions,
    Pose,
    PoseOptions,
    SimulatedRig,
    estimate_pose,
    fuse,
    line_of_sight,
    plan_placements,
    pose_direction_covariance,
)
from sldv_core.planning import describe_position
from sldv_core.sim import look_at_pose, plate_mesh

# The demo's plate and clamp, meshed coarsely: the same surfaces (so the same visibility) in fewer triangles,
# which keeps the numpy ray caster quick on Debian's python3 (no VTK).
COARSE = plate_mesh(nx=6, ny=4)
ROOM_ABOVE = [[-2500.0, -2500.0, 300.0], [2800.0, 2700.0, 3000.0]]
FAST = PlanOptions(n_directions=300, max_candidates=250, n_starts=4)


@pytest.fixture(scope="module")
def rig():
    return SimulatedRig.default(seed=0)


@pytest.fixture(scope="module")
def plan(rig):
    return plan_placements(
        COARSE, rig.measurement_points, rig.normals, room=ROOM_ABOVE, targets=rig.targets, options=FAST
    )


@pytest.fixture(scope="module")
def demo_plan(rig):
    # The demo's three heads (120 deg apart, 50 deg up: the naive symmetric placement), evaluated, not searched.
    return plan_placements(COARSE, rig.measurement_points, rig.normals, existing=rig.heads, targets=rig.targets)


def test_room_above_the_plate_gives_near_orthogonal_lines_of_sight_and_full_coverage(plan, demo_plan):
    print(
        f"\nplanned: condition median {plan.condition_median:.3f}, worst {plan.condition_max:.3f}, coverage "
        f"{plan.coverage:.3f}; demo: median {demo_plan.condition_median:.3f}, coverage {demo_plan.coverage:.3f}"
    )
    assert plan.coverage == 1.0
    assert plan.condition_median < 1.25
    assert plan.condition_max < 1.4
    assert 1.70 < demo_plan.condition_median < 1.76  # the demo's 1.73
    assert plan.sigma_median < demo_plan.sigma_median
    room = np.array(ROOM_ABOVE)
    for h in plan.heads:
        assert np.all(h.position_mm >= room[0]) and np.all(h.position_mm <= room[1])
        assert 1000.0 - 1e-6 <= np.linalg.norm(h.position_mm - plan.points.mean(axis=0)) <= 3000.0 + 1e-6
        assert len(h.targets) >= 4 and h.pose_covariance is not None
        lim = np.array([[-10.0, 10.0], [-10.0, 10.0]])
        assert np.all(h.input_range[:, 0] >= lim[:, 0]) and np.all(h.input_range[:, 1] <= lim[:, 1])
    assert np.nanmax(plan.incidence_deg[plan.seen]) <= 70.0


def test_occlusion_planner_keeps_the_points_the_symmetric_placement_loses(plan, demo_plan):
    # The clamp (40 mm above the plate at x < 0) hides the points near it from the demo's head on the -x side.
    planned, naive = int(plan.covered.sum()), int(demo_plan.covered.sum())
    print(f"\npoints covered of {len(plan.points)}: planner {planned}, symmetric (demo) placement {naive}")
    assert naive == 140 and planned == 150
    lost = np.flatnonzero(~demo_plan.covered)
    assert np.all(plan.points[lost, 0] < 40.0)  # the lost ones are the row next to the clamp
    assert demo_plan.seen[lost].sum(axis=1).max() == 2


def test_box_with_points_on_three_faces_is_covered_by_the_plan_not_by_a_symmetric_ring():
    from sldv_core.sim import box_mesh

    box = box_mesh([0, 0, 0], [400.0, 300.0, 200.0], divisions=(2, 2, 2))
    top = [[x, y, 200.0] for x in (100.0, 300.0) for y in (100.0, 200.0)]
    front = [[x, 0.0, z] for x in (100.0, 300.0) for z in (60.0, 140.0)]  # -y face
    side = [[400.0, y, z] for y in (100.0, 200.0) for z in (60.0, 140.0)]  # +x face
    pts = np.array(top + front + side)
    room = [[-2500.0, -2500.0, 0.0], [2900.0, 2800.0, 2500.0]]
    plan = plan_placements(box, pts, room=room, options=dataclasses.replace(FAST, max_incidence_deg=75.0))
    c = pts.mean(axis=0)
    ring = [
        look_at_pose(c + 1800.0 * np.array([np.cos(a), np.sin(a), 0.8]), c) for a in np.radians([90.0, 210.0, 330.0])
    ]
    naive = plan_placements(box, pts, existing=ring, options=PlanOptions(max_incidence_deg=75.0))
    print(
        f"\nbox, {len(pts)} points on 3 faces: planner covers {int(plan.covered.sum())}, "
        f"symmetric ring {int(naive.covered.sum())}"
    )
    assert plan.covered.sum() > naive.covered.sum()
    assert plan.coverage == 1.0


def _campaign_errors(rig, plan, trials, seed):
    """RMS (over trials, x/y/z, real and imaginary parts) of the fused error per point, real estimate_pose + fuse."""
    rehearsal = rig.with_heads(plan)
    gen = np.random.default_rng(seed)
    truth = rig.velocity(rig.measurement_points)
    sq = np.zeros(len(truth))
    n_heads = len(rehearsal.heads)
    for _ in range(trials):
        e = np.empty((len(truth), n_heads, 3))
        los = np.full((len(truth), n_heads), np.nan + 0j)
        e_cov = np.empty((len(truth), n_heads, 3, 3))
        for k in range(n_heads):
            ts = rehearsal.register(k, rng=gen)
            res = estimate_pose(
                rehearsal.scanner,
                ts.points,
                ts.inputs,
                names=ts.names,
                options=PoseOptions(input_sigma=rehearsal.input_sigma),
            )
            inputs, _ = rehearsal.scanner.inverse(res.structure_to_head(rig.measurement_points))
            e[:, k] = line_of_sight(rehearsal.scanner, res, inputs)
            e_cov[:, k] = pose_direction_covariance(res.covariance, e[:, k])
            seen = plan.seen[:, k]
            los[seen, k] = rehearsal.measure_los(k, inputs[seen], rng=gen)
        fused = fuse(e, los, ldv_sigma_mm_s=rig.ldv_sigma_mm_s, e_cov=e_cov)
        assert fused.fused.all()
        err = fused.velocity - truth
        sq += (np.abs(err.real) ** 2 + np.abs(err.imag) ** 2).sum(axis=1)
    return np.sqrt(sq / (6 * trials))


def test_predicted_sigma_matches_a_simulated_campaign_at_the_planned_placements(rig, plan):
    rms = _campaign_errors(rig, plan, trials=60, seed=11)
    ratio = rms / plan.sigma_mm_s
    print(
        f"\nRMS error / predicted 1-sigma over {len(ratio)} points: min {ratio.min():.3f}, median "
        f"{np.median(ratio):.3f}, max {ratio.max():.3f}"
    )
    assert 0.8 <= ratio.min() and ratio.max() <= 1.25
    assert abs(np.median(ratio) - 1.0) < 0.06


def test_existing_two_heads_get_a_third_planned_for_them(rig, plan):
    two = [rig.heads[0], rig.heads[2]]  # the demo's heads that see every point; its third one does not
    third = plan_placements(
        COARSE, rig.measurement_points, rig.normals, room=ROOM_ABOVE, existing=two, targets=rig.targets, options=FAST
    )
    assert [h.existing for h in third.heads] == [True, True, False]
    for h, p in zip(third.heads[:2], two):
        assert np.allclose(h.position_mm, p.translation)
    new = third.heads[2].position_mm
    # Not one of the from-scratch heads: it was chosen to complement the two fixed ones.
    assert min(np.linalg.norm(new - h.position_mm) for h in plan.heads) > 200.0
    # Better than keeping the demo's third head, and much better than a bad third (next to the first one).
    kept = plan_placements(COARSE, rig.measurement_points, rig.normals, existing=rig.heads, targets=rig.targets)
    bad = look_at_pose(rig.heads[0].translation + [300.0, 0.0, 0.0], [150.0, 100.0, 0.0])
    worse = plan_placements(COARSE, rig.measurement_points, rig.normals, existing=two + [bad], targets=rig.targets)
    counts = [int(p.covered.sum()) for p in (third, kept, worse)]
    print(
        f"\nthird planned for two fixed heads: covered {counts[0]}, condition median "
        f"{third.condition_median:.3f}; demo's third {counts[1]}, {kept.condition_median:.3f}; "
        f"bad third {counts[2]}, {worse.condition_median:.3f}"
    )
    assert counts[0] == 150 and counts[0] > counts[1]
    assert third.sigma_median < kept.sigma_median and third.sigma_median < worse.sigma_median
    assert third.condition_median < worse.condition_median


def test_plan_is_deterministic_and_rehearses_on_the_rig(rig, plan):
    lines = []
    again = plan_placements(
        COARSE,
        rig.measurement_points,
        rig.normals,
        room=ROOM_ABOVE,
        targets=rig.targets,
        options=FAST,
        progress=lines.append,
    )
    assert lines[0].startswith("candidates: sampling positions in 1 room box(es), standoff 1000-3000 mm")
    assert lines[-1].startswith("done: coverage 100.0 %, condition median 1.0")
    assert all(np.array_equal(a.position_mm, b.position_mm) for a, b in zip(plan.heads, again.heads))
    moved = rig.with_heads(plan)
    assert [h.translation.tolist() for h in moved.heads] == [h.position_mm.tolist() for h in plan.heads]
    assert all(len(moved.register(k)) == len(h.targets) for k, h in enumerate(plan.heads))


def test_summary_and_dict(plan):
    text = plan.summary()
    assert text.startswith("placement plan: 3 heads, 150/150 points covered (100.0 %)")
    assert "H1" in text and "in front of the" in text and "above the top" in text
    d = plan.to_dict()
    assert {"heads", "coverage", "condition_median", "condition_max"} <= set(d)
    assert len(d["heads"]) == 3 and len(d["heads"][0]["position_mm"]) == 3 and len(d["heads"][0]["aim_mm"]) == 3
    assert d["coverage"] == 1.0 and d["condition_median"] == pytest.approx(plan.condition_median)


def test_plain_words():
    box = [[0.0, 0.0, -5.0], [300.0, 200.0, 0.0]]
    assert (
        describe_position([150.0, 1400.0, 900.0], box)
        == "1.2 m in front of the +Y face, 0.9 m above the top, in line with the centre"
    )
    assert (
        describe_position([1300.0, -300.0, -505.0], box)
        == "1.0 m in front of the +X face, 0.5 m below the bottom, 0.4 m left of centre"
    )


# ---------------------------------------------------------------------------- bad input
def _pts(rig):
    return rig.measurement_points[::10]


def test_room_below_the_plate_cannot_see_the_points(rig):
    with pytest.raises(InputError, match=r"^the room cannot see the points: none of \d+ allowed positions sees"):
        plan_placements(COARSE, _pts(rig), room=[[-800, -800, -2500], [1100, 1000, -600]], options=FAST)


def test_room_out_of_standoff_reach(rig):
    with pytest.raises(InputError, match=r"^the room cannot see the points: no position in it lies 1000-3000 mm"):
        plan_placements(COARSE, _pts(rig), room=[[9000, 9000, 0], [9500, 9500, 500]])


def test_standoff_outside_the_scanners_range(rig):
    with pytest.raises(
        InputOutOfRangeError,
        match=r"standoff_mm \(100, 300\) is outside the scanner's range: .* "
        r"at least \d+ mm",
    ):
        plan_placements(COARSE, rig.measurement_points, options=PlanOptions(standoff_mm=(100, 300)))
    with pytest.raises(InputError, match=r"PlanOptions.standoff_mm must be \(min, max\) with 0 < min <= max"):
        PlanOptions(standoff_mm=(2000, 1000))


@pytest.mark.parametrize("n", [2, 0, -1])
def test_fewer_than_three_heads(rig, n):
    with pytest.raises(
        InputError,
        match=rf"PlanOptions.n_heads must be an integer >= 3 \(fusion needs three lines of sight per "
        rf"point\); got {n}",
    ):
        PlanOptions(n_heads=n)


def test_points_not_on_the_mesh(rig):
    pts = np.vstack([_pts(rig), [[150.0, 100.0, 60.0]]])
    with pytest.raises(
        InputError,
        match=r"points not on the mesh: 1 of 16 are farther than .* \(worst: point in row 16 at "
        r"\[150.0, 100.0, 60.0\], 60 mm away\)",
    ):
        plan_placements(COARSE, pts)
    # by the user's own ids when they are given (a node's label, not a 0-based index)
    ids = [f"N{k + 1}" for k in range(len(pts))]
    with pytest.raises(InputError, match=r"\(worst: point 'N16' at \[150.0, 100.0, 60.0\], 60 mm away\)"):
        plan_placements(COARSE, pts, point_ids=ids)


def test_other_bad_input(rig):
    with pytest.raises(InputError, match=r"PlanOptions.n_heads is 3 but 4 placements are already fixed"):
        plan_placements(COARSE, _pts(rig), existing=rig.heads + rig.heads[:1])
    with pytest.raises(InputError, match=r"room must be a box"):
        plan_placements(COARSE, _pts(rig), room=[1, 2, 3])
    with pytest.raises(InputError, match=r"room box 0 has a max corner below its min corner"):
        plan_placements(COARSE, _pts(rig), room=[[0, 0, 0], [-1, 1, 1]])
    with pytest.raises(InputError, match=r"existing\[0\] must be a Pose"):
        plan_placements(COARSE, _pts(rig), existing=["here"])
    with pytest.raises(InputError, match=r"geometry_or_mesh must be a TriangleMesh"):
        plan_placements("plate.obj", _pts(rig))
    with pytest.raises(InputError, match=r"PlanOptions.max_incidence_deg must be below 90; got 90"):
        PlanOptions(max_incidence_deg=90)
    with pytest.raises(InputError, match=r"PlanOptions.max_candidates must be an integer >= 1; got 0"):
        PlanOptions(max_candidates=0)
    with pytest.raises(InputError, match=r"options must be a PlanOptions; got dict"):
        plan_placements(COARSE, _pts(rig), options={"n_starts": 2})
    with pytest.raises(InputError, match=r"points is empty"):
        plan_placements(COARSE, np.zeros((0, 3)))
    assert isinstance(rig.heads[0], Pose)


# ---------------------------------------------------------------------------- the models behind the prediction
def test_predicted_pose_covariance_is_the_ml_covariance_at_the_planned_pose(rig, plan):
    # Noise-free registration at the planned pose: estimate_pose's covariance (known input sigma) is then
    # (J^T J)^-1 at the true pose, which is what the plan predicts.
    exact = SimulatedRig.default(seed=0, input_sigma=0.0).with_heads(plan)
    for k, h in enumerate(plan.heads):
        ts = exact.register(k)
        assert sorted(ts.names) == sorted(h.targets)
        res = estimate_pose(exact.scanner, ts.points, ts.inputs, names=ts.names, options=PoseOptions(input_sigma=2e-3))
        assert np.allclose(res.translation, h.position_mm, atol=1e-6)
        assert np.allclose(h.pose_covariance, res.covariance, rtol=1e-6, atol=1e-18)


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 5), st.integers(0, 2**31 - 1), st.sampled_from([0.0, 150.0]))
@example(3, 2158627, 0.0)  # a point with condition 4.9e4: the two results differ by 3e-7 relative
def test_predicted_fused_covariance_is_the_fusion_models(n_heads, seed, rms):
    # Heads at random places above a plate (no mesh), each with its own pose covariance: the plan's
    # per-point covariance is the one fuse() reports for the same lines of sight, LDV noise and pose
    # covariances, when the motion is the planner's assumption (isotropic, rms amplitude ``rms``): three
    # lines moving along x, y and z with amplitude ``rms`` each have mean square (rms^2 / 3) I.
    gen = np.random.default_rng(seed)
    pts = np.c_[gen.uniform(0, 300, (8, 2)), np.zeros(8)]
    heads = []
    for _ in range(n_heads):
        az, el, r = gen.uniform(0, 2 * np.pi), gen.uniform(np.radians(30), np.radians(80)), gen.uniform(1200, 2500)
        pos = [150 + r * np.cos(el) * np.cos(az), 100 + r * np.cos(el) * np.sin(az), r * np.sin(el)]
        a = gen.normal(size=(6, 6)) * np.r_[[2e-3] * 3, [0.5] * 3][:, None]
        pose = look_at_pose(pos, [150.0, 100.0, 0.0], roll_deg=gen.uniform(-20, 20))
        heads.append(Pose(pose.rotation, pose.translation, a @ a.T))
    plan = plan_placements(
        None,
        pts,
        np.tile([0, 0, 1.0], (8, 1)),
        existing=heads,
        options=PlanOptions(n_heads=n_heads, max_incidence_deg=89, ldv_sigma_mm_s=0.3, velocity_rms_mm_s=rms),
    )
    assert plan.seen.all()
    from sldv_core import Scanner

    sc = Scanner.from_preset("chen-zhu-2016")
    e = np.stack([line_of_sight(sc, h, sc.inverse(h.structure_to_head(pts))[0]) for h in heads], axis=1)
    e_cov = np.stack([pose_direction_covariance(h.covariance, e[:, k]) for k, h in enumerate(heads)], axis=1)
    motion = rms * np.eye(3)  # line l moves along axis l
    v_los = np.einsum("phi,li->phl", e, motion)  # exact readings, (points, heads, lines)
    ref = fuse(e, v_los, ldv_sigma_mm_s=0.3, e_cov=e_cov if rms > 0 else None)
    assert np.array_equal(plan.covered, ref.fused)
    assert np.allclose(plan.covariance, ref.covariance, rtol=1e-8, atol=1e-15, equal_nan=True)
    # the plan and this test reach the lines of sight by different roads (~1e-11 apart); a condition
    # number moves by about its own size times that, so the tolerance grows with it
    assert np.allclose(plan.condition, ref.condition, rtol=1e-9 * np.maximum(ref.condition, 100.0))
    if rms > 0 and ref.fused.any():  # the pose term is not negligible here
        ldv_only = fuse(e, v_los, ldv_sigma_mm_s=0.3)
        assert np.all(
            np.trace(ref.covariance[ref.fused], axis1=1, axis2=2)
            > 1.05 * np.trace(ldv_only.covariance[ref.fused], axis1=1, axis2=2)
        )


@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_planned_heads_aim_their_zero_input_beam_at_the_aim_point(rig, preset):
    from sldv_core import Scanner, aim

    sc = Scanner.from_preset(preset)
    pts = rig.measurement_points[::5]
    plan = plan_placements(
        COARSE,
        pts,
        rig.normals[::5],
        scanner=sc,
        room=ROOM_ABOVE,
        options=PlanOptions(n_directions=120, max_candidates=100, n_starts=2),
    )
    assert plan.coverage == 1.0
    _, home = sc.rays(np.zeros((1, 2)))
    for k, h in enumerate(plan.heads):
        to_aim = (h.aim_mm - h.position_mm) / np.linalg.norm(h.aim_mm - h.position_mm)
        assert np.dot(h.pose.rotation.apply(home[0]), to_aim) == pytest.approx(1.0, abs=1e-12)
        res = aim(sc, h.pose, pts, normals=rig.normals[::5], mesh=COARSE)
        assert np.array_equal(res.ok, plan.seen[:, k])  # the plan's visibility is aim()'s
        assert np.allclose(res.incidence_deg, plan.incidence_deg[:, k])
