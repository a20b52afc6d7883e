"""Aiming without VTK: inverse model against the forward model, limits, incidence, scan order, scan list files."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sldv_core.aiming import AimResult, ScanList, aim, make_scan_list, path_length, read_scan_list, scan_order
from sldv_core.exceptions import FileFormatError, InputError, NonFiniteError, ShapeMismatchError
from sldv_core.pose import Pose, Scanner

HOME_AXIS = {"zeng-1996": np.array([0.0, 0.0, 1.0]), "chen-zhu-2016": np.array([-1.0, 0.0, 0.0])}


def pose_looking(preset, position, target, roll_deg=0.0):
    """Pose whose home beam points from position to target (mm), rolled about that line."""
    fwd = np.asarray(target, float) - np.asarray(position, float)
    fwd /= np.linalg.norm(fwd)
    side = np.cross([0.0, 0.0, 1.0], fwd)
    if np.linalg.norm(side) < 1e-9:  # looking straight up or down
        side = np.array([1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(fwd, side)
    cols = [side, up, fwd] if preset == "zeng-1996" else [-fwd, up, np.cross(-fwd, up)]
    rot = Rotation.from_matrix(np.column_stack(cols))
    assert np.allclose(rot.apply(HOME_AXIS[preset]), fwd)
    return Pose(Rotation.from_rotvec(np.radians(roll_deg) * fwd) * rot, position)


@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_aim_then_forward_model_hits_the_point(preset):
    rng = np.random.default_rng(1)
    sc = Scanner.from_preset(preset, separation_mm=40.0, offset_deg=(0.3, -0.2), gain_deg_per_unit=(1.02, 0.97))
    pose = pose_looking(preset, [300.0, -1200.0, 900.0], [0.0, 0.0, 0.0], roll_deg=25.0)
    pts = rng.uniform(-250, 250, (500, 3))
    res = aim(sc, pose, pts)
    s, u = sc.rays(res.inputs)
    hit = pose.head_to_structure(s + res.ranges_mm[:, None] * u)
    assert np.abs(hit - pts).max() < 1e-9  # mm
    assert np.allclose(res.origins + res.ranges_mm[:, None] * res.directions, pts, rtol=0, atol=1e-9)
    assert np.allclose(np.linalg.norm(res.directions, axis=1), 1.0)
    assert np.isnan(res.incidence_deg).all() and res.visible.all()
    assert res.ok.all() and res.reasons == [""] * 500


def test_outside_limits_are_flagged_not_clipped():
    sc = Scanner.from_preset("zeng-1996")  # limits +-25 deg
    pose = pose_looking("zeng-1996", [0.0, 0.0, -1000.0], [0.0, 0.0, 0.0])
    pts = np.array([[0.0, 0.0, 0.0], [800.0, 0.0, 0.0], [0.0, -700.0, 0.0], [100.0, 100.0, 0.0]])
    res = aim(sc, pose, pts)
    assert res.within_limits.tolist() == [True, False, False, True]
    assert res.ok.tolist() == [True, False, False, True]
    assert abs(res.inputs[1, 0]) > 25 and abs(res.inputs[2, 1]) > 25  # the true inputs, beyond the limits
    s, u = sc.rays(res.inputs)
    assert np.allclose(pose.head_to_structure(s + res.ranges_mm[:, None] * u), pts, atol=1e-9)
    assert res.reasons[1].startswith("outside the scanner limits: inputs (")
    assert res.reasons[1].endswith(") deg")
    assert res.reasons[0] == res.reasons[3] == ""


def test_point_behind_the_head_is_not_ok():
    sc = Scanner.from_preset("chen-zhu-2016")
    pose = pose_looking("chen-zhu-2016", [0.0, 0.0, 1000.0], [0.0, 0.0, 0.0])
    res = aim(sc, pose, [[0.0, 0.0, 2000.0]])  # straight behind: needs 90 deg mirrors
    assert not res.ok[0] and "outside the scanner limits" in res.reasons[0]


@pytest.mark.parametrize("preset", ["zeng-1996", "chen-zhu-2016"])
def test_incidence_angle_on_a_known_plane(preset):
    # The home beam hits the plane z = 0 at the origin, tilted 30 degrees from its normal.
    tilt = np.radians(30.0)
    position = 1500.0 * np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    sc = Scanner.from_preset(preset)
    pose = pose_looking(preset, position, [0.0, 0.0, 0.0])
    s_home, _ = sc.rays([[0.0, 0.0]])
    home_hit = pose.head_to_structure(s_home)[0]
    # the home beam leaves from the mirror, not the head origin: find where it meets z = 0
    d = pose.rotation.apply(HOME_AXIS[preset])
    home_hit = home_hit - home_hit[2] / d[2] * d
    res = aim(sc, pose, [home_hit], normals=[[0.0, 0.0, -5.0]])
    assert abs(res.incidence_deg[0] - 30.0) < 1e-9
    assert np.allclose(res.inputs, 0.0, atol=1e-9)
    # Elsewhere on the plane: compare with the angle of (point - beam origin) to the normal.
    rng = np.random.default_rng(2)
    pts = np.c_[rng.uniform(-300, 300, (200, 2)), np.zeros(200)]
    res = aim(sc, pose, pts, normals=np.tile([0.0, 0.0, 1.0], (200, 1)), max_incidence_deg=35.0)
    beam = pts - res.origins
    expect = np.degrees(np.arccos(np.abs(beam[:, 2]) / np.linalg.norm(beam, axis=1)))
    assert np.abs(res.incidence_deg - expect).max() < 1e-9
    grazing = expect > 35.0
    assert grazing.any() and (~grazing).any()
    assert res.ok.tolist() == (~grazing & res.within_limits).tolist()
    i = int(np.flatnonzero(grazing)[0])
    assert res.reasons[i] == f"grazing incidence {expect[i]:.1f} deg > 35 deg"


def test_aim_rejects_bad_inputs():
    sc = Scanner.from_preset("zeng-1996")
    pose = Pose(Rotation.identity(), [0.0, 0.0, -1000.0])
    with pytest.raises(ShapeMismatchError, match=r"points must have shape \(n, 3\)"):
        aim(sc, pose, [[1.0, 2.0]])
    with pytest.raises(NonFiniteError, match="points contains NaN"):
        aim(sc, pose, [[np.nan, 0.0, 0.0]])
    with pytest.raises(ShapeMismatchError, match="normals has 1 rows for 2 points"):
        aim(sc, pose, [[0, 0, 0], [1, 0, 0]], normals=[[0, 0, 1]])
    # a zero normal (a node on no surface) is no reason to refuse the list: that point has no
    # incidence check, the others keep theirs
    res = aim(sc, pose, [[0, 0, 0], [1, 0, 0]], normals=[[0, 0, 1], [0, 0, 0]])
    assert np.isfinite(res.incidence_deg[0]) and np.isnan(res.incidence_deg[1])
    with pytest.raises(InputError, match=r"pose must have \.rotation and \.translation"):
        aim(sc, "pose", [[0, 0, 0]])
    with pytest.raises(InputError, match="max_incidence_deg must be non-negative"):
        aim(sc, pose, [[0, 0, 0]], max_incidence_deg=-1)


def test_sldv_core_imports_without_vtk():
    code = (
        "import sys, sldv_core, sldv_core.aiming, sldv_core.fusion; "
        "bad = [m for m in sys.modules if m.startswith(('vtk', 'pyvista', 'paraview'))]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------------- path order
def test_serpentine_on_a_shuffled_grid():
    rng = np.random.default_rng(3)
    xs, ys = np.linspace(-5, 5, 11), np.linspace(-4, 4, 9)
    grid = np.array([[x, y] for y in ys for x in xs]) + rng.normal(0, 0.01, (99, 2))  # a jittered grid
    perm = rng.permutation(99)
    order = scan_order(grid[perm], method="serpentine")
    assert sorted(order.tolist()) == list(range(99))
    path = grid[perm][order]
    # rows of the grid are visited one after the other, alternating direction
    rows = np.round(path[:, 1] + 4).astype(int)
    assert [len(set(rows[k * 11 : (k + 1) * 11])) for k in range(9)] == [1] * 9
    steps = np.sign(np.diff(path[:, 0]))
    assert np.all(steps[:10] == steps[0]) and np.all(steps[11:21] == -steps[0])
    ideal = 9 * 10 * 1.0 + 8 * 1.0
    assert path_length(path) < ideal * 1.01
    assert path_length(grid[perm]) > 3 * ideal  # the shuffled order was bad


def test_nearest_neighbour_with_two_opt_shortens_irregular_paths():
    rng = np.random.default_rng(4)
    x = rng.uniform(-8, 8, (300, 2))
    order = scan_order(x, method="nearest")
    assert sorted(order.tolist()) == list(range(300))
    auto = scan_order(x)
    assert path_length(x, auto) <= path_length(x, order) + 1e-9
    # A random tour of n uniform points in a square of side a is ~ n a / 2; a good open tour ~ 0.75 a sqrt(n a^2).
    assert path_length(x, order) < 0.9 * 16 * np.sqrt(300)
    assert path_length(x, order) < 0.2 * path_length(x)
    # 2-opt improved on plain greedy nearest neighbour, and little is left for another pass to find
    from sldv_core.aiming._aim import _nearest, _two_opt

    greedy = _nearest(x, int(order[0]))
    assert path_length(x, order) < 0.97 * path_length(x, greedy)
    again = _two_opt(x, order, passes=1)
    assert path_length(x, again) >= 0.995 * path_length(x, order)


def test_serpentine_sweeps_scattered_points_in_strips():
    rng = np.random.default_rng(6)
    x = rng.uniform(-8, 8, (3000, 2))
    order = scan_order(x, method="serpentine")
    assert sorted(order.tolist()) == list(range(3000))
    # The strip heuristic at its best strip height gives about 0.92 sqrt(n A) for n uniform points in area A.
    assert path_length(x, order) < 1.1 * np.sqrt(3000 * 16.0**2)


def test_scan_order_start_position():
    grid = np.array([[x, y] for y in range(4) for x in range(5)], dtype=float)
    for start, first in (([0.0, 0.0], [0.0, 0.0]), ([4.2, 3.1], [4.0, 3.0]), ([-1.0, 3.5], [0.0, 3.0])):
        order = scan_order(grid, start=start)
        assert grid[order[0]].tolist() == first
    assert scan_order(np.zeros((0, 2))).tolist() == []
    assert scan_order([[1.0, 1.0]]).tolist() == [0]
    assert scan_order([[0.0, 0.0], [1.0, 1.0]], start=[1.0, 1.0]).tolist() == [1, 0]
    with pytest.raises(InputError, match="unknown scan order method 'tsp'"):
        scan_order(grid, method="tsp")
    with pytest.raises(ShapeMismatchError, match="start must be two inputs"):
        scan_order(grid, start=[1.0, 2.0, 3.0])


# ---------------------------------------------------------------------------- scan list
def _aimed():
    sc = Scanner.from_preset("chen-zhu-2016")
    pose = pose_looking("chen-zhu-2016", [0.0, 0.0, 1500.0], [0.0, 0.0, 0.0])
    xs = np.linspace(-200, 200, 5)
    pts = np.array([[x, y, 0.0] for y in xs for x in xs] + [[2000.0, 0.0, 0.0]])
    return aim(sc, pose, pts), [f"p{i}" for i in range(len(pts))]


def test_make_scan_list_keeps_ok_points_in_path_order(tmp_path):
    res, ids = _aimed()
    sl = make_scan_list(res, ids)
    assert len(sl) == 25 and sorted(sl.point_ids) == sorted(ids[:25])
    assert list(sl.skipped) == ["p25"] and "outside the scanner limits" in sl.skipped["p25"]
    by_id = dict(zip(ids, res.inputs))
    assert np.allclose(sl.inputs, [by_id[p] for p in sl.point_ids])
    assert path_length(sl.inputs) < 1.05 * path_length(res.inputs[scan_order(res.inputs[:25], method="serpentine")])
    assert sl.input_unit == "V"
    path = tmp_path / "head1.csv"
    sl.save(path)
    back = read_scan_list(path)
    assert back.point_ids == sl.point_ids and np.array_equal(back.inputs, sl.inputs)
    assert back.skipped == sl.skipped and back.input_unit == "V"
    with pytest.raises(ShapeMismatchError, match="point_ids has 3 entries for 26 aimed points"):
        make_scan_list(res, ["a", "b", "c"])
    with pytest.raises(InputError, match="aim_result must be an AimResult"):
        make_scan_list({"inputs": []})
    assert isinstance(res, AimResult)


@pytest.mark.parametrize(
    "text, match",
    [
        ("", r"empty scan list"),
        ("order,point,vx,vy\n", r"line 1: expected header order,point_id,vx,vy"),
        ("order,point_id,vx,vy\n0,a,1.0\n", r"line 2: expected 4 fields"),
        ("order,point_id,vx,vy\nx,a,1.0,2.0\n", r"line 2, column order: not an integer"),
        ("# c\norder,point_id,vx,vy\n0,a,1.0,zz\n", r"line 3, column vy: not a number: 'zz'"),
        ("order,point_id,vx,vy\n0,a,nan,1\n", r"line 2, column vx: not finite"),
        ("order,point_id,vx,vy\n0,a,1,1\n1,a,2,2\n", r"point ids are not unique: a"),
    ],
)
def test_read_scan_list_errors_name_the_problem(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        read_scan_list(p)


def test_read_scan_list_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="no such scan list file"):
        read_scan_list(tmp_path / "nope.csv")


def test_scan_list_rejects_mismatched_lengths():
    with pytest.raises(ShapeMismatchError, match="2 point ids for 1 inputs"):
        ScanList(["a", "b"], [[0.0, 0.0]])


def test_numpy_ray_casting_needs_no_vtk():
    from sldv_core.geometry import TriangleMesh, closest_face, visible_from

    plate = TriangleMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    got = visible_from(plate, [0, 0, 10.0], [[0.5, 0.5, 0.0], [0.2, 0.1, -1.0], [3.0, 0.0, -1.0]], engine="numpy")
    assert got.tolist() == [True, False, True]
    face, dist = closest_face(plate, [[0.5, -0.2, 0.25], [3.0, 0.0, 0.0], [-2.0, -2.0, 1.0]], engine="numpy")
    assert face[0] == 0 and dist[0] == pytest.approx(0.25)
    assert dist[1] == pytest.approx(2.0)  # nearest to the edge x = 1
    assert dist[2] == pytest.approx(np.sqrt(3.0))  # nearest to the corner (-1, -1, 0)


def test_unknown_ray_engine():
    from sldv_core.geometry import TriangleMesh, visible_from

    plate = TriangleMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[0, 1, 2]])
    with pytest.raises(InputError, match="unknown ray-casting engine 'embree'"):
        visible_from(plate, [0, 0, 1.0], [[0, 0, 0.0]], engine="embree")
