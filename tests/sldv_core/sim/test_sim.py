"""The simulated rig: meshes, the known ODS, the beam/mesh intersection, the LDV, registration."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sldv_core.exceptions import InputError
from sldv_core.pose import Pose, estimate_pose
from sldv_core.sim import (
    CantileverShape,
    RigidBodyShape,
    SimulatedRig,
    box_mesh,
    look_at_pose,
    plate_mesh,
    stepped_block_mesh,
)

RIG = SimulatedRig.default(seed=0, n_points=60)


def _volume_and_flux(mesh):
    """Divergence theorem on a closed, outward-oriented surface: volume, and the net area vector (0)."""
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    flux = (mesh.face_normals() * mesh.face_areas()[:, None]).sum(axis=0)
    return volume, flux


def test_meshes_are_closed_with_outward_normals():
    vol, flux = _volume_and_flux(plate_mesh(length_mm=300, width_mm=200, thickness_mm=5, clamp_mm=None))
    assert vol == pytest.approx(300 * 200 * 5, rel=1e-12) and np.abs(flux).max() < 1e-9
    vol, flux = _volume_and_flux(stepped_block_mesh(base_mm=200, step_mm=30, height_mm=25, steps=4))
    assert vol == pytest.approx(25 * (200**2 + 140**2 + 80**2 + 20**2), rel=1e-12)
    assert np.abs(flux).max() < 1e-9
    vol, _ = _volume_and_flux(box_mesh([1, 2, 3], [2, 4, 7], divisions=(2, 3, 4)))
    assert vol == pytest.approx(8.0, rel=1e-12)
    with pytest.raises(InputError, match="do not fit"):
        stepped_block_mesh(base_mm=100, step_mm=30, steps=4)


def test_known_ods_has_three_nonzero_components_and_a_still_clamp():
    v = RIG.velocity(RIG.measurement_points)
    assert v.dtype == complex and v.shape == (len(RIG.point_ids), 3)
    for k in range(3):
        assert np.abs(v[:, k]).min() > 0.05, f"component {k} vanishes somewhere on the grid"
    # Phases differ between components (not a real mode shape scaled by one complex number).
    assert np.ptp(np.angle(v[np.abs(v[:, 2]) > 1, 2])) > 0.1
    np.testing.assert_array_equal(RIG.velocity([[-30.0, 50.0, 40.0]]), 0)
    # The bending part: first clamped-free mode, zero slope and value at the clamp, 200 mm/s at the tip centre.
    shape = CantileverShape(length_mm=300.0, width_mm=200.0)
    assert abs(shape([[300.0, 100.0, 0.0]])[0, 2]) == pytest.approx(200.0, rel=1e-12)
    assert abs(shape([[1e-3, 100.0, 0.0]])[0, 2]) < 1e-8
    rb = RigidBodyShape()
    p = np.array([[10.0, 20.0, 30.0]])
    np.testing.assert_allclose(rb(p)[0], np.asarray(rb.v0_mm_s) + np.cross(rb.omega_rad_s, p[0]))


def test_beam_hit_matches_an_independent_plane_intersection():
    for k, head in enumerate(RIG.heads):
        inputs, _ = RIG.scanner.inverse(head.structure_to_head(RIG.measurement_points))
        inputs += np.random.default_rng(k).uniform(-0.05, 0.05, inputs.shape)
        pts, hit = RIG.beam_hit(k, inputs)
        o, d = RIG.beams(k, inputs)
        t = -o[:, 2] / d[:, 2]  # the top face is the plane z = 0
        expect = o + t[:, None] * d
        on_plate = hit & (np.abs(pts[:, 2]) < 1e-9)
        assert on_plate.sum() >= 50
        np.testing.assert_allclose(pts[on_plate], expect[on_plate], atol=1e-9)


def test_beam_that_misses_reads_nan():
    away = RIG.scanner.inverse(RIG.heads[0].structure_to_head([[2000.0, 2000.0, 0.0]]))[0]
    pts, hit = RIG.beam_hit(0, away)
    assert not hit[0] and np.isnan(pts).all()
    assert np.isnan(RIG.measure_los(0, away)).all()


@settings(max_examples=30, deadline=None)
@given(head=st.integers(0, 2), dx=st.floats(-2.0, 2.0), dy=st.floats(-2.0, 2.0))
def test_noise_free_ldv_reads_e_dot_v_at_the_hit_point(head, dx, dy):
    rig = SimulatedRig.default(seed=0, n_points=4, ldv_sigma_mm_s=0.0)
    inputs = np.array([[dx, dy]])
    pts, hit = rig.beam_hit(head, inputs)
    los = rig.measure_los(head, inputs)
    if not hit[0]:
        assert np.isnan(los[0])
        return
    _, u = rig.scanner.rays(inputs)
    e = -rig.heads[head].rotation.apply(u)  # from the point toward the head
    assert los[0] == pytest.approx(e[0] @ rig.velocity(pts)[0], abs=1e-12)


def test_ldv_noise_has_the_stated_sigma():
    inputs = np.repeat(RIG.scanner.inverse(RIG.heads[1].structure_to_head(RIG.measurement_points[:1]))[0], 2000, 0)
    los = RIG.measure_los(1, inputs, rng=5)
    clean = SimulatedRig.default(seed=0, n_points=4, ldv_sigma_mm_s=0.0).measure_los(1, inputs[:1])[0]
    noise = los - clean
    assert np.std(noise.real) == pytest.approx(RIG.ldv_sigma_mm_s, rel=0.06)
    assert np.std(noise.imag) == pytest.approx(RIG.ldv_sigma_mm_s, rel=0.06)
    assert abs(np.mean(noise)) < 0.02


def test_deterministic_with_a_seed():
    a, b, c = (SimulatedRig.default(seed=s, n_points=20) for s in (3, 3, 4))
    x = np.zeros((5, 2))
    for rig in (a, b, c):
        rig.ts = rig.register(0)
        rig.los = rig.measure_los(2, x)
    np.testing.assert_array_equal(a.ts.inputs, b.ts.inputs)
    np.testing.assert_array_equal(a.los, b.los)
    assert not np.array_equal(a.ts.inputs, c.ts.inputs) and not np.array_equal(a.los, c.los)
    np.testing.assert_array_equal(a.measurement_points, c.measurement_points)
    # An explicit rng makes one call reproducible regardless of what came before.
    np.testing.assert_array_equal(a.measure_los(0, x, rng=9), c.measure_los(0, x, rng=9))


def test_registration_targets_and_exact_pose_recovery():
    assert len(RIG.targets) >= 6
    centred = RIG.targets.points - RIG.targets.points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    assert sv[2] > 10.0, "registration targets must not be coplanar"
    exact = SimulatedRig.default(seed=0, n_points=4, input_sigma=0.0)
    for k, true in enumerate(exact.heads):
        ts = exact.register(k)
        assert len(ts) >= 6
        assert exact.scanner.within_limits(ts.inputs).all()
        res = estimate_pose(exact.scanner, ts.points, ts.inputs, names=ts.names)
        np.testing.assert_allclose(res.translation, true.translation, atol=1e-6)
        assert (res.rotation * true.rotation.inv()).magnitude() < 1e-9
    # Three placements well spread: the lines of sight at the plate centre are far from coplanar.
    e = np.array([look.rotation.apply([1.0, 0, 0]) for look in RIG.heads])  # -beam = head x' axis
    assert np.linalg.cond(e) < 3


def test_look_at_pose_and_bad_heads():
    pose = look_at_pose([100.0, -1500.0, 400.0], [0.0, 0.0, 0.0], roll_deg=-12)
    inputs, ranges = RIG.scanner.inverse(pose.structure_to_head([[0.0, 0.0, 0.0]]))
    assert np.abs(inputs).max() < 1e-9 and ranges[0] == pytest.approx(np.linalg.norm([100, 1500, 400]), abs=1e-9)
    with pytest.raises(InputError, match="head must be a Pose or an index 0..2"):
        RIG.beam_hit(3, [[0.0, 0.0]])
    other = Pose(Rotation.identity(), [0.0, 0.0, 0.0])
    assert RIG.beam_hit(other, [[0.0, 0.0]])[0].shape == (1, 3)


@pytest.mark.parametrize("factory", [SimulatedRig.default, SimulatedRig.stepped_reference])
def test_noise_free_rig_fuses_back_to_the_known_ods(factory):
    """Registration, aiming and the LDV are consistent: fusion recovers the truth to 1e-9 without noise."""
    from sldv_core.fusion import fuse, line_of_sight

    rig = factory(seed=0, input_sigma=0.0, ldv_sigma_mm_s=0.0)
    n, h = len(rig.point_ids), len(rig.heads)
    e = np.empty((n, h, 3))
    v_los = np.empty((n, h), dtype=complex)
    for k in range(h):
        ts = rig.register(k)
        assert len(ts) >= 6
        pose = estimate_pose(rig.scanner, ts.points, ts.inputs, names=ts.names).pose
        inputs, _ = rig.scanner.inverse(pose.structure_to_head(rig.measurement_points))
        hits, hit = rig.beam_hit(k, inputs)
        visible = hit & (np.linalg.norm(np.nan_to_num(hits - rig.measurement_points, nan=1e9), axis=1) < 1e-6)
        e[:, k] = line_of_sight(rig.scanner, pose, inputs)
        v_los[:, k] = np.where(visible, rig.measure_los(k, inputs), np.nan)
    res = fuse(e, v_los)
    assert res.fused.sum() >= 0.9 * n
    truth = rig.velocity(rig.measurement_points)
    np.testing.assert_allclose(res.velocity[res.fused], truth[res.fused], atol=1e-9)
