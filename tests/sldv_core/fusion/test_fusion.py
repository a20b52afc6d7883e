"""3D fusion of line-of-sight velocities: exactness, uncertainty coverage, equivariance, reporting, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sldv_core.aiming import aim
from sldv_core.exceptions import InputError, NonFiniteError, ShapeMismatchError
from sldv_core.fusion import SIGN_CONVENTION, fuse, line_of_sight, pose_direction_covariance
from sldv_core.pose import Pose, Scanner

CHI2_3_95 = 7.814727903251178  # chi-square quantile, 3 dof, 0.95

# Head positions (mm) around a plate in z = 0, all looking at its centre.
HEAD_POSITIONS = np.array(
    [
        [-900.0, -300.0, 1400.0],
        [900.0, -250.0, 1450.0],
        [0.0, 1000.0, 1300.0],
        [-500.0, 800.0, 1600.0],
        [600.0, 700.0, 1200.0],
    ]
)


def look_at(position, target=(0.0, 0.0, 0.0), *, preset="zeng-1996") -> Rotation:
    """Head-to-structure rotation that points the home beam from position toward target."""
    fwd = np.asarray(target, float) - np.asarray(position, float)
    fwd /= np.linalg.norm(fwd)
    side = np.cross([0.0, 0.0, 1.0], fwd)
    side /= np.linalg.norm(side)
    up = np.cross(fwd, side)
    if preset == "zeng-1996":  # home beam along head +z
        cols = [side, up, fwd]
    else:  # chen-zhu-2016: home beam along head -x'
        cols = [-fwd, up, np.cross(-fwd, up)]
    return Rotation.from_matrix(np.column_stack(cols))


def rig(n_heads, *, preset="zeng-1996", covariances=None):
    sc = Scanner.from_preset(preset)
    poses = []
    for k in range(n_heads):
        cov = None if covariances is None else covariances[k]
        poses.append(Pose(look_at(HEAD_POSITIONS[k], preset=preset), HEAD_POSITIONS[k], cov))
    return sc, poses


def plate_points(n, rng):
    return np.c_[rng.uniform(-200, 200, (n, 2)), rng.uniform(-5, 5, n)]


def directions(sc, poses, pts):
    e = []
    for pose in poses:
        res = aim(sc, pose, pts)
        e.append(line_of_sight(sc, pose, res.inputs))
    return np.stack(e, axis=1)


def random_cov6(rng, rot_sigma_rad, trans_sigma_mm):
    a = rng.standard_normal((6, 6))
    c = a @ a.T / 6 + 0.2 * np.eye(6)
    d = np.r_[[rot_sigma_rad] * 3, [trans_sigma_mm] * 3]
    return c / np.sqrt(np.outer(np.diag(c), np.diag(c))) * np.outer(d, d)


# ---------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("n_heads", [3, 5])
@pytest.mark.parametrize("kind", ["complex-lines", "complex-single", "real-series"])
@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_noise_free_ods_is_recovered(n_heads, kind, preset):
    rng = np.random.default_rng(11 + n_heads)
    sc, poses = rig(n_heads, preset=preset)
    pts = plate_points(60, rng)
    e = directions(sc, poses, pts)
    if kind == "complex-lines":
        truth = rng.standard_normal((60, 3, 7)) * 50 + 1j * rng.standard_normal((60, 3, 7)) * 50
    elif kind == "complex-single":
        truth = rng.standard_normal((60, 3)) * 80 + 1j * rng.standard_normal((60, 3)) * 20
    else:
        t = np.linspace(0.0, 0.05, 200)
        amp = rng.standard_normal((60, 3, 1)) * 100
        truth = amp * np.sin(2 * np.pi * 110.0 * t + rng.uniform(0, 6, (60, 3, 1)))
    v_los = np.einsum("phi,pi...->ph...", e, truth)
    res = fuse(e, v_los)
    assert res.fused.all() and res.velocity.shape == truth.shape
    assert np.iscomplexobj(res.velocity) == np.iscomplexobj(truth)
    rel = np.abs(res.velocity - truth).max() / np.abs(truth).max()
    assert rel < 1e-9
    assert np.all(res.n_heads == n_heads)
    assert np.all((res.condition >= 1) & (res.condition < 100))
    assert res.reason == [""] * 60


def test_three_heads_is_the_inverse_of_e():
    rng = np.random.default_rng(3)
    sc, poses = rig(3)
    e = directions(sc, poses, plate_points(5, rng))
    v_los = rng.standard_normal((5, 3))
    res = fuse(e, v_los)
    expected = np.linalg.solve(e, v_los[:, :, None])[:, :, 0]
    assert np.allclose(res.velocity, expected, rtol=1e-12, atol=1e-12)
    assert np.allclose(res.condition, np.linalg.cond(e), rtol=1e-9)


def test_sign_setting_per_head():
    rng = np.random.default_rng(4)
    sc, poses = rig(4)
    pts = plate_points(10, rng)
    e = directions(sc, poses, pts)
    truth = rng.standard_normal((10, 3)) + 1j * rng.standard_normal((10, 3))
    sign = np.array([1.0, -1.0, 1.0, -1.0])
    v_los = sign * np.einsum("phi,pi->ph", e, truth)  # two instruments read the other way round
    res = fuse(e, v_los, sign=sign)
    assert np.allclose(res.velocity, truth, rtol=0, atol=1e-12)
    assert res.sign.tolist() == sign.tolist()
    assert res.convention == SIGN_CONVENTION and "motion toward the head reads positive" in SIGN_CONVENTION
    wrong = fuse(e, v_los)  # ignoring the setting gives a different, wrong answer
    assert np.abs(wrong.velocity - truth).max() > 0.1


# ---------------------------------------------------------------------------- coverage
def _coverage_trials(rng, *, n_heads, complex_data, trials, n_points):
    """Monte-Carlo trials of the whole chain; returns the fusion result and the errors against the truth.

    Each trial draws, per head, the true rotation ``exp([w]x) R_est`` with ``w ~ N(0, C_w)`` from the
    head's stated 6x6 pose covariance (so the error is shared by all points of that head in a trial),
    and LDV noise per reading from the stated ``ldv_sigma_mm_s``; fusion gets the estimated directions.
    """
    covs = [random_cov6(rng, 1.5e-3, 2.0) for _ in range(n_heads)]
    sc, poses = rig(n_heads, covariances=covs)
    pts = plate_points(n_points, rng)
    e_est = directions(sc, poses, pts)  # (p, h, 3)
    e_cov = np.stack([pose_direction_covariance(p.covariance, e_est[:, k]) for k, p in enumerate(poses)], axis=1)
    ldv_sigma_mm_s = np.linspace(0.05, 0.15, n_heads)  # mm/s, per head
    truth = rng.uniform(-120, 120, (n_points, 3))
    if complex_data:
        truth = truth + 1j * rng.uniform(-120, 120, (n_points, 3))
    e_true = np.empty((trials, n_points, n_heads, 3))
    for k, c in enumerate(covs):
        w = rng.multivariate_normal(np.zeros(3), c[:3, :3], size=trials)  # (t, 3) rad, structure frame
        m = Rotation.from_rotvec(w).as_matrix()  # (t, 3, 3)
        e_true[:, :, k] = np.einsum("tij,pj->tpi", m, e_est[:, k])
    noise = rng.standard_normal((trials, n_points, n_heads)) * ldv_sigma_mm_s
    if complex_data:
        noise = noise + 1j * rng.standard_normal((trials, n_points, n_heads)) * ldv_sigma_mm_s
    v_los = np.einsum("tphi,pi->tph", e_true, truth) + noise
    tile = (trials, 1, 1)
    res = fuse(
        np.tile(e_est, tile),
        v_los.reshape(-1, n_heads),
        ldv_sigma_mm_s=ldv_sigma_mm_s,
        e_cov=np.tile(e_cov, tile + (1,)),
    )
    err = res.velocity - np.tile(truth, (trials, 1))
    return res, err


def _inside(err, cov):
    d2 = np.einsum("pi,pij,pj->p", err, np.linalg.inv(cov), err)
    return d2 <= CHI2_3_95


@pytest.mark.parametrize("n_heads", [3, 4])
def test_95_percent_ellipsoids_cover_truth_real(n_heads):
    rng = np.random.default_rng(2026 + n_heads)
    res, err = _coverage_trials(rng, n_heads=n_heads, complex_data=False, trials=800, n_points=8)
    assert res.fused.all() and res.covariance_imag is None
    frac = _inside(err, res.covariance).mean()
    assert 0.93 <= frac <= 0.97, frac


def test_95_percent_ellipsoids_cover_truth_complex_parts():
    rng = np.random.default_rng(77)
    res, err = _coverage_trials(rng, n_heads=3, complex_data=True, trials=700, n_points=8)
    assert res.covariance_imag is not None
    frac_re = _inside(err.real, res.covariance).mean()
    frac_im = _inside(err.imag, res.covariance_imag).mean()
    assert 0.93 <= frac_re <= 0.97, frac_re
    assert 0.93 <= frac_im <= 0.97, frac_im


def test_pose_term_matters_for_coverage():
    rng = np.random.default_rng(5)
    res, err = _coverage_trials(rng, n_heads=3, complex_data=False, trials=500, n_points=8)
    a = res._estimator
    ldv_only = np.einsum("pih,ph,pjh->pij", a, res._var_v, a)
    assert _inside(err, ldv_only).mean() < 0.85  # so the e_cov term is what makes coverage right


def test_line_covariance_matches_single_line_fusion():
    rng = np.random.default_rng(8)
    covs = [random_cov6(rng, 1e-3, 1.0) for _ in range(3)]
    sc, poses = rig(3, covariances=covs)
    pts = plate_points(6, rng)
    e = directions(sc, poses, pts)
    e_cov = np.stack([pose_direction_covariance(c, e[:, k]) for k, c in enumerate(covs)], axis=1)
    v_los = rng.standard_normal((6, 3, 4)) * 50 + 1j * rng.standard_normal((6, 3, 4)) * 30
    many = fuse(e, v_los, ldv_sigma_mm_s=0.1, e_cov=e_cov)
    one = fuse(e, v_los[:, :, 2], ldv_sigma_mm_s=0.1, e_cov=e_cov)
    re, im = many.line_covariance(2)
    assert np.allclose(re, one.covariance, rtol=1e-12) and np.allclose(im, one.covariance_imag, rtol=1e-12)
    # The stored covariance is the mean over lines (mean-square motion in the pose term).
    mean_re = np.mean([many.line_covariance(k)[0] for k in range(4)], axis=0)
    assert np.allclose(many.covariance, mean_re, rtol=1e-12)
    # -1 (once the last line, silently) and 4 are no line; the message names the count
    for line in (-1, 4):
        with pytest.raises(InputError, match=rf"^line {line} does not exist: the fusion result has 4 lines$"):
            many.line_covariance(line)


# ---------------------------------------------------------------------------- equivariance
quaternions = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(lambda q: np.linalg.norm(q) > 0.2)
shifts = st.tuples(*[st.floats(-3000, 3000, allow_nan=False)] * 3)


@settings(max_examples=30, deadline=None)
@given(q=quaternions, shift=shifts, seed=st.integers(0, 2**31 - 1), n_heads=st.sampled_from([3, 4, 5]))
def test_fusion_is_equivariant_under_rigid_motion_of_the_rig(q, shift, seed, n_heads):
    rng = np.random.default_rng(seed)
    covs = [random_cov6(rng, 1e-3, 1.0) for _ in range(n_heads)]
    sc, poses = rig(n_heads, covariances=covs)
    pts = plate_points(12, rng)
    v_los = rng.standard_normal((12, n_heads)) * 40 + 1j * rng.standard_normal((12, n_heads)) * 40

    def run(poses, pts):
        inputs = [aim(sc, p, pts).inputs for p in poses]
        e = np.stack([line_of_sight(sc, p, x) for p, x in zip(poses, inputs)], axis=1)
        e_cov = np.stack([pose_direction_covariance(p.covariance, e[:, k]) for k, p in enumerate(poses)], axis=1)
        return np.stack(inputs), fuse(e, v_los, ldv_sigma_mm_s=0.2, e_cov=e_cov)

    Q = Rotation.from_quat(q)
    t = np.asarray(shift)
    q6 = np.kron(np.eye(2), Q.as_matrix())  # w and T both rotate with the rig
    moved = [Pose(Q * p.rotation, Q.apply(p.translation) + t, q6 @ p.covariance @ q6.T) for p in poses]
    x0, r0 = run(poses, pts)
    x1, r1 = run(moved, Q.apply(pts) + t)
    assert np.allclose(x1, x0, rtol=0, atol=1e-9)  # the same mirror inputs hit the moved points
    scale = np.abs(r0.velocity).max()
    qm = Q.as_matrix()
    assert np.abs(r1.velocity - r0.velocity @ qm.T).max() <= 1e-9 * scale
    assert np.allclose(r1.condition, r0.condition, rtol=1e-9)
    rotated = qm @ r0.covariance @ qm.T
    assert np.abs(r1.covariance - rotated).max() <= 1e-9 * np.abs(rotated).max()
    assert np.abs(r1.covariance_imag - qm @ r0.covariance_imag @ qm.T).max() <= 1e-9 * np.abs(rotated).max()


# ---------------------------------------------------------------------------- reporting
def test_points_seen_by_too_few_heads_or_ill_conditioned_are_reported():
    rng = np.random.default_rng(9)
    sc, poses = rig(4)
    pts = plate_points(5, rng)
    e = directions(sc, poses, pts)
    # Point 3: three of the directions nearly coplanar (condition number large); the fourth head missing.
    a = np.array([1.0, 0.0, 0.2])
    b = np.array([0.0, 1.0, 0.2])
    c = (a + b) / 2 + np.array([0.0, 0.0, 2e-3])
    e[3, :3] = [x / np.linalg.norm(x) for x in (a, b, c)]
    # Point 4: exactly coplanar.
    e[4, :3] = [x / np.linalg.norm(x) for x in (a, b, (a + b) / 2)]
    truth = rng.standard_normal((5, 3, 3)) + 1j * rng.standard_normal((5, 3, 3))
    v_los = np.einsum("phi,pil->phl", e, truth)
    v_los[0, 3] = np.nan  # 3 of 4 heads: still fused, exactly
    v_los[1, 1:3] = np.nan  # 2 of 4 heads
    v_los[2, :, 1] = np.nan  # NaN on one line only: those heads count as not measured
    v_los[2, 0, :] = 1.0 + 0j  # ... except head 0, finite on every line
    v_los[3:, 3] = np.nan
    res = fuse(e, v_los, ldv_sigma_mm_s=0.1, max_condition=100.0)
    assert res.fused.tolist() == [True, False, False, False, False]
    assert res.n_heads.tolist() == [3, 2, 1, 3, 3]
    assert np.allclose(res.velocity[0], truth[0], atol=1e-10)
    assert np.all(np.isnan(res.velocity[1:])) and np.all(np.isnan(res.covariance[1:]))
    assert res.reason[0] == ""
    assert res.reason[1] == "seen by 2 of 4 heads (need 3)"
    assert res.reason[2] == "seen by 1 of 4 heads (need 3)"
    assert res.reason[3].startswith("condition number ") and "> max_condition 100" in res.reason[3]
    assert 100 < res.condition[3] < 1e5
    assert res.reason[4] == "directions of the heads are coplanar (E is singular)"
    assert np.isinf(res.condition[4])
    # Relaxing the threshold fuses the ill-conditioned point (as exactly as its conditioning allows).
    relaxed = fuse(e, v_los, max_condition=1e6)
    assert relaxed.fused[3] and np.allclose(relaxed.velocity[3], truth[3], atol=1e-6)


def test_in_plane_out_of_plane_split():
    rng = np.random.default_rng(12)
    sc, poses = rig(3)
    pts = plate_points(20, rng)
    e = directions(sc, poses, pts)
    truth = rng.standard_normal((20, 3, 2)) + 1j * rng.standard_normal((20, 3, 2))
    res = fuse(e, np.einsum("phi,pil->phl", e, truth), ldv_sigma_mm_s=0.1)
    normals = rng.standard_normal((20, 3)) * 3
    inp, out = res.in_plane_out_of_plane(normals)
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    assert out.shape == (20, 2) and inp.shape == (20, 3, 2)
    assert np.allclose(out, np.einsum("pi,pil->pl", n, truth), atol=1e-10)
    assert np.allclose(np.einsum("pi,pil->pl", n, inp), 0, atol=1e-10)
    assert np.allclose(inp + n[:, :, None] * out[:, None, :], truth, atol=1e-10)
    sd_re, sd_im = res.out_of_plane_sigma(normals)
    assert np.allclose(sd_re**2, np.einsum("pi,pij,pj->p", n, res.covariance, n))
    # z-normal on a plate: out-of-plane is v_z.
    inp, out = fuse(e, np.einsum("phi,pi->ph", e, truth[:, :, 0])).in_plane_out_of_plane(np.tile([0, 0, 1.0], (20, 1)))
    assert np.allclose(out, truth[:, 2, 0]) and np.allclose(inp[:, 2], 0)


def test_pose_direction_covariance_is_first_order_of_the_rotation():
    rng = np.random.default_rng(13)
    cov6 = random_cov6(rng, 1e-4, 1.0)
    e = rng.standard_normal((4, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    c = pose_direction_covariance(cov6, e)
    w = rng.multivariate_normal(np.zeros(3), cov6[:3, :3], size=200000)
    for i in range(4):
        de = Rotation.from_rotvec(w).apply(e[i]) - e[i]
        emp = de.T @ de / len(w)
        assert np.allclose(emp, c[i], rtol=0, atol=0.02 * np.abs(c[i]).max())
        assert np.allclose(c[i] @ e[i], 0, atol=1e-20)  # the direction stays unit: no variance along itself


def test_line_of_sight_points_from_the_point_to_the_beam_origin():
    rng = np.random.default_rng(14)
    sc, poses = rig(3, preset="chen-zhu-2016")
    pts = plate_points(10, rng)
    for pose in poses:
        res = aim(sc, pose, pts)
        e = line_of_sight(sc, pose, res.inputs)
        toward = res.origins - pts
        assert np.allclose(e, toward / np.linalg.norm(toward, axis=1, keepdims=True), atol=1e-12)
        assert np.allclose(e, -res.directions, atol=1e-15)


# ---------------------------------------------------------------------------- bad inputs
E3 = np.tile(np.eye(3), (2, 1, 1))
V3 = np.ones((2, 3))


@pytest.mark.parametrize(
    "e, v_los, kwargs, error, match",
    [
        (np.ones((2, 3)), V3, {}, ShapeMismatchError, r"e must have shape \(n_points, n_heads, 3\)"),
        (np.tile(np.eye(3)[:2], (2, 1, 1)), np.ones((2, 2)), {}, InputError, r"at least 3 heads .* e has 2"),
        (np.where(np.arange(3) == 1, np.nan, E3), V3, {}, NonFiniteError, r"e contains NaN"),
        (2 * E3, V3, {}, InputError, r"unit vectors; e\[0, 0\] has length 2"),
        (E3, np.ones((2, 4)), {}, ShapeMismatchError, r"v_los must have shape \(2, 3\) or \(2, 3, n_lines\)"),
        (E3, np.ones((3, 3)), {}, ShapeMismatchError, r"v_los must have shape"),
        (E3, np.array([[1, np.inf, 1], [1, np.nan, 1]]), {}, NonFiniteError, r"v_los contains infinity .*\(0, 1\)"),
        (E3, [["a", "b", "c"]] * 2, {}, InputError, r"v_los must be numeric"),
        (E3, V3, {"sign": 2}, InputError, r"sign must be \+1 or -1"),
        (E3, V3, {"sign": [1, -1]}, ShapeMismatchError, r"sign must be .* shape \(3,\)"),
        (E3, V3, {"ldv_sigma_mm_s": -0.1}, InputError, r"ldv_sigma_mm_s must be positive"),
        (E3, V3, {"ldv_sigma_mm_s": [0.1, 0.2]}, ShapeMismatchError, r"ldv_sigma_mm_s must have shape"),
        (E3, V3, {"ldv_sigma_mm_s": np.nan}, NonFiniteError, r"ldv_sigma_mm_s contains NaN"),
        (E3, V3, {"e_cov": np.zeros((3, 3))}, ShapeMismatchError, r"e_cov must have shape \(3, 3, 3\)"),
        (E3, V3, {"max_condition": 0}, InputError, r"max_condition must be positive"),
    ],
)
def test_bad_inputs_raise_named_errors(e, v_los, kwargs, error, match):
    with pytest.raises(error, match=match):
        fuse(e, v_los, **kwargs)


def test_bad_direction_covariance_and_poses():
    with pytest.raises(ShapeMismatchError, match=r"pose_covariance must have shape \(6, 6\)"):
        pose_direction_covariance(np.eye(3), [0, 0, 1.0])
    with pytest.raises(InputError, match="pose_covariance is not symmetric"):
        pose_direction_covariance(np.triu(np.ones((6, 6))), [0, 0, 1.0])
    with pytest.raises(ShapeMismatchError, match=r"e must have shape \(n, 3\)"):
        pose_direction_covariance(np.eye(6), [[0, 1.0]])
    sc = Scanner.from_preset("zeng-1996")
    with pytest.raises(InputError, match=r"pose must have \.rotation and \.translation"):
        line_of_sight(sc, object(), [[0.0, 0.0]])
    with pytest.raises(NonFiniteError, match="inputs contains NaN"):
        line_of_sight(sc, Pose(Rotation.identity(), [0, 0, 0.0]), [[np.nan, 0.0]])
    res = fuse(E3, V3)
    with pytest.raises(InputError, match="no covariance"):
        res.line_covariance(0)
    with pytest.raises(ShapeMismatchError, match="normals has 1 rows for 2 points"):
        res.in_plane_out_of_plane([[0, 0, 1.0]])


def _registered_chain(seed, *, trials, n_points, input_sigma=2e-3, ldv_sigma_mm_s=0.05):
    """Whole chain per trial: noisy registration -> estimate_pose (ml) -> aim -> LDV readings -> fuse."""
    from sldv_core.pose import PoseOptions, estimate_pose

    rng = np.random.default_rng(seed)
    sc, true_poses = rig(3, preset="chen-zhu-2016")
    targets = np.c_[rng.uniform(-250, 250, (8, 2)), rng.uniform(-40, 40, 8)]
    target_inputs = [aim(sc, p, targets).inputs for p in true_poses]
    pts = plate_points(n_points, rng)
    truth = rng.uniform(-300, 300, (n_points, 3)) + 1j * rng.uniform(-300, 300, (n_points, 3))
    e_est = np.empty((trials, n_points, 3, 3))
    e_cov = np.empty((trials, n_points, 3, 3, 3))
    v_los = np.empty((trials, n_points, 3), dtype=complex)
    for t in range(trials):
        for k, true in enumerate(true_poses):
            noisy = target_inputs[k] + rng.normal(0.0, input_sigma, target_inputs[k].shape)
            est = estimate_pose(sc, targets, noisy, options=PoseOptions(input_sigma=input_sigma, detect_outliers=False))
            inputs = aim(sc, est, pts).inputs  # aimed with the estimated pose
            e_est[t, :, k] = line_of_sight(sc, est, inputs)
            e_cov[t, :, k] = pose_direction_covariance(est.covariance, e_est[t, :, k])
            e_true = line_of_sight(sc, true, inputs)  # where the beam really points
            noise = rng.normal(0, ldv_sigma_mm_s, (n_points, 2)) @ [1, 1j]
            v_los[t, :, k] = np.einsum("pi,pi->p", e_true, truth) + noise
    res = fuse(
        e_est.reshape(-1, 3, 3), v_los.reshape(-1, 3), ldv_sigma_mm_s=ldv_sigma_mm_s, e_cov=e_cov.reshape(-1, 3, 3, 3)
    )
    return res, res.velocity - np.tile(truth, (trials, 1))


@pytest.mark.slow
def test_coverage_with_pose_covariances_from_estimate_pose():
    res, err = _registered_chain(31, trials=400, n_points=10)
    a = res._estimator
    ldv_only = np.einsum("pih,ph,pjh->pij", a, res._var_v, a)
    assert _inside(err.real, ldv_only).mean() < 0.8  # the pose term dominates here
    frac_re = _inside(err.real, res.covariance).mean()
    frac_im = _inside(err.imag, res.covariance_imag).mean()
    assert 0.93 <= frac_re <= 0.97, frac_re
    assert 0.93 <= frac_im <= 0.97, frac_im


def test_line_fuser_writes_into_a_given_array():
    from sldv_core.fusion import LineFuser

    gen = np.random.default_rng(11)
    e = gen.normal(size=(20, 3, 3))
    e /= np.linalg.norm(e, axis=2, keepdims=True)
    y = gen.normal(size=(20, 3, 5)) + 1j * gen.normal(size=(20, 3, 5))
    e_cov = np.tile(np.eye(3) * 1e-6, (20, 3, 1, 1))
    a, b = (LineFuser(e, np.ones((20, 3), bool), ldv_sigma_mm_s=0.2, e_cov=e_cov) for _ in range(2))
    want = a.apply(y)
    out = np.full((20, 3, 5), 7.0 + 7j)
    got = b.apply(y, out=out)
    assert np.shares_memory(got, out) and got.tobytes() == want.tobytes()
    np.testing.assert_array_equal(b.result(got).covariance, a.result(want).covariance)
    for bad in (np.empty((20, 3, 4), complex), np.empty((20, 3, 5)), np.empty((20, 5, 3), complex).transpose(0, 2, 1)):
        with pytest.raises(
            ShapeMismatchError,
            match=r"^out must be a writeable C-contiguous complex128 array of "
            r"shape \(20, 3, 5\); got ",
        ):
            b.apply(y, out=bad)


@settings(max_examples=25, deadline=None)
@given(
    n_heads=st.integers(3, 5), n_lines=st.integers(1, 6), seed=st.integers(0, 2**31 - 1), chunk_rows=st.integers(1, 40)
)
def test_line_fuser_in_place_is_the_same_fusion_over_the_readings(n_heads, n_lines, seed, chunk_rows):
    """In place (a few points at a time, over the first 3 heads' readings) = the ordinary product, bit for bit."""
    from sldv_core.fusion import LineFuser
    from sldv_core.fusion import _kernels as _fusion_core

    gen = np.random.default_rng(seed)
    n = 30
    e = gen.normal(size=(n, n_heads, 3))
    e /= np.linalg.norm(e, axis=2, keepdims=True)
    measured = gen.random((n, n_heads)) < 0.85
    y = gen.normal(size=(n, n_heads, n_lines)) + 1j * gen.normal(size=(n, n_heads, n_lines))
    y[~measured] = np.nan  # what a stack holds where a head did not measure
    e_cov = np.tile(np.eye(3) * 1e-6, (n, n_heads, 1, 1))
    a, b = (LineFuser(e, measured, ldv_sigma_mm_s=0.2, e_cov=e_cov) for _ in range(2))
    want = a.apply(y)
    readings = y.copy()
    old = _fusion_core.IN_PLACE_CHUNK_BYTES
    _fusion_core.IN_PLACE_CHUNK_BYTES = chunk_rows * n_heads * n_lines * 16  # chunks of chunk_rows points
    try:
        got = b.apply(readings, in_place=True)
    finally:
        _fusion_core.IN_PLACE_CHUNK_BYTES = old
    assert got.shape == (n, 3, n_lines) and np.shares_memory(got, readings)
    assert np.ascontiguousarray(got).tobytes() == want.tobytes()
    if n_heads > 3:  # the other heads' readings are left as they were
        assert readings[:, 3:].tobytes() == y[:, 3:].tobytes()
    ra, rb = a.result(want), b.result(got)
    np.testing.assert_array_equal(rb.covariance, ra.covariance)
    np.testing.assert_array_equal(rb.covariance_imag, ra.covariance_imag)


def test_line_fuser_in_place_refuses_what_it_cannot_overwrite():
    from sldv_core.fusion import LineFuser

    e = np.tile(np.eye(3), (4, 1, 1))
    fz = LineFuser(e, np.ones((4, 3), bool))
    y = np.ones((4, 3, 5), complex)
    ro = y.copy()
    ro.flags.writeable = False
    for bad in (y.tolist(), y.real.copy(), y[:, :, ::2], ro, np.ones((4, 3, 10), complex)[:, :, :5]):
        with pytest.raises(ShapeMismatchError, match=r"^in_place needs a writeable C-contiguous complex128 array"):
            fz.apply(bad, in_place=True)
    with pytest.raises(ShapeMismatchError, match=r"^in_place needs .* and no out"):
        fz.apply(y, in_place=True, out=np.empty((4, 3, 5), complex))


def test_a_point_not_fused_is_nan_in_both_parts():
    # two points, the second seen by 2 heads only: not fused, NaN in the real and the imaginary part
    e = np.tile(np.eye(3)[None], (2, 1, 1))
    v = np.array([[1 + 2j, 3 - 1j, 0.5j], [1 + 1j, np.nan, 2 + 2j]])
    res = fuse(e, v)
    assert res.fused.tolist() == [True, False]
    assert np.isnan(res.velocity[1].real).all() and np.isnan(res.velocity[1].imag).all()
    np.testing.assert_allclose(res.velocity[0], [1 + 2j, 3 - 1j, 0.5j])
    lines = fuse(e, np.repeat(v[:, :, None], 4, axis=2))  # several lines: the block path
    assert np.isnan(lines.velocity[1].real).all() and np.isnan(lines.velocity[1].imag).all()
