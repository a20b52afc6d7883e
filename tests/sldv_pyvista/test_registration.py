"""Interactive registration driven by real VTK events (left-button press/release, key press) off-screen."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

sys.path.insert(0, str(Path(__file__).parent))
from pvhelpers import coloured, rgb  # noqa: E402

from sldv_core import Campaign, ControllerTimeout, InputError, SimulatedRig  # noqa: E402
from sldv_core.pose import PoseOptions  # noqa: E402
from sldv_pyvista.scene import to_pyvista  # noqa: E402

SIZE = (800, 600)


@pytest.fixture(scope="module")
def rig():
    return SimulatedRig.default(seed=0, n_points=20)


@pytest.fixture()
def plotter():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    yield p
    p.close()


def _top_view(p, rig):
    """Straight down on the plate and clamp: every registration target is on a top face."""
    lo, hi = rig.mesh.bounds()
    c = (lo + hi) / 2
    p.camera_position = [(c[0], c[1], hi[2] + 2000.0), (c[0], c[1], c[2]), (0, 1, 0)]
    p.camera.parallel_projection = True
    p.camera.parallel_scale = 0.6 * (hi[1] - lo[1])
    p.render()


def _display(p, xyz):
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    c = vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    c.SetValue(*np.asarray(xyz, float))
    return c.GetComputedDoubleDisplayValue(p.renderer)


def _click(p, x, y, *, drag=0):
    """A real left click through the interactor: press at (x, y), release (maybe moved)."""
    iren = p.iren.interactor
    iren.SetEventInformation(int(round(x)), int(round(y)), 0, 0)
    iren.InvokeEvent("LeftButtonPressEvent")
    iren.SetEventInformation(int(round(x)) + drag, int(round(y)), 0, 0)
    iren.InvokeEvent("LeftButtonReleaseEvent")


def _key(p, key):
    iren = p.iren.interactor
    iren.SetKeySym(key)
    iren.SetKeyCode(key)
    iren.InvokeEvent("KeyPressEvent")


def _pixel_mm(p):
    return 2.0 * p.camera.parallel_scale / p.window_size[1]


def test_clicks_give_the_targets_within_the_pick_tolerance(plotter, rig):
    t = rig.register(0)
    plotter.sldv.add_structure(rig.mesh)
    _top_view(plotter, rig)
    reg = plotter.sldv.register(rig.scanner, inputs=t.inputs, names=t.names)
    assert reg.status == "0 targets: need 4; click target 1"
    for k in range(3):
        _click(plotter, *_display(plotter, t.points[k])[:2])
    assert len(reg) == 3 and reg.result is None
    assert reg.status == "3 targets: need 4; click target 4"
    # Within one pixel in the plane of view, on the surface (z exact: the cell picker hits the face).
    err = reg.targets.points - t.points[:3]
    assert np.abs(err[:, :2]).max() <= _pixel_mm(plotter)
    np.testing.assert_allclose(err[:, 2], 0.0, atol=1e-6)
    assert reg.targets.names == t.names[:3]
    np.testing.assert_array_equal(reg.targets.inputs, t.inputs[:3])


def test_background_click_and_drag_add_nothing(plotter, rig):
    t = rig.register(0)
    plotter.sldv.add_structure(rig.mesh)
    _top_view(plotter, rig)
    reg = plotter.sldv.register(rig.scanner, inputs=t.inputs)
    _click(plotter, 3, 3)
    assert len(reg) == 0 and "the background adds nothing" in reg.status
    x, y = _display(plotter, t.points[0])[:2]
    _click(plotter, x, y, drag=25)  # a camera drag, not a click
    assert len(reg) == 0
    _click(plotter, x, y)
    assert len(reg) == 1 and reg.targets.names == ["T1"]


def _named_structure(rig, targets):
    """The rig's mesh plus the targets as named nodes (as a UFF geometry gives them)."""
    poly = to_pyvista(rig.mesh)
    poly = poly.merge(pv.PolyData(targets.points), merge_points=False)
    ids = np.r_[np.arange(1, rig.mesh.vertices.shape[0] + 1), 1001 + np.arange(len(targets))]
    return poly, ids


def test_six_clicks_give_the_pose_within_3_sigma_and_undo_works(plotter, rig):
    t = rig.register(0, rng=np.random.default_rng(5))
    poly, ids = _named_structure(rig, t)
    plotter.sldv.add_structure(poly, node_ids=ids)
    _top_view(plotter, rig)
    changes = []
    reg = plotter.sldv.register(
        rig.scanner,
        inputs=t.inputs[:6],
        names=t.names[:6],
        input_sigma=rig.input_sigma,
        on_change=lambda r: changes.append(len(r)),
    )
    for k in range(6):
        _click(plotter, *_display(plotter, t.points[k])[:2])
    np.testing.assert_array_equal(reg.targets.points, t.points[:6])  # snapped onto the named nodes
    res = reg.result
    assert res is not None and not res.outlier.any()
    truth = rig.heads[0]
    w = (truth.rotation * res.rotation.inv()).as_rotvec()
    err = np.r_[w, res.translation - truth.translation]
    assert (np.abs(err) < 3 * res.std).all(), (err, res.std)
    assert reg.status.startswith("6 targets: rms ") and reg.status.endswith(" mm")
    # The head is drawn with its lines of sight to the six targets.
    assert "sldv head reg" in plotter.actors and "sldv lines reg visible" in plotter.actors
    assert "sldv picks-labels" not in plotter.actors and "sldv targets ok-labels" in plotter.actors
    _key(plotter, "u")
    assert len(reg) == 5 and reg.targets.names == t.names[:5]
    assert changes[-2:] == [6, 5]
    for _ in range(2):
        reg.undo()
    assert reg.result is None and "sldv head reg" not in plotter.actors
    assert reg.status == "3 targets: need 4; click target 4"


def test_outlier_named_in_the_status_and_drawn_in_warning_colour(plotter, rig):
    t = rig.register(0, rng=np.random.default_rng(2))
    inputs = t.inputs.copy()
    inputs[4] += [0.05, -0.04]  # about 30 sigma off
    poly, ids = _named_structure(rig, t)
    plotter.sldv.add_structure(poly, node_ids=ids)
    _top_view(plotter, rig)
    reg = plotter.sldv.register(rig.scanner, inputs=inputs, names=t.names, input_sigma=rig.input_sigma)
    for k in range(len(t)):
        _click(plotter, *_display(plotter, t.points[k])[:2])
    assert reg.result.outlier[4] and reg.result.outlier.sum() == 1
    assert f"{t.names[4]} set aside at" in reg.status and "sigma" in reg.status
    img = rgb(plotter)
    x, y = _display(plotter, t.points[4])[:2]
    col, row = int(round(x)), SIZE[1] - 1 - int(round(y))
    win = img[row - 8 : row + 9, col - 8 : col + 9]
    assert ((win[..., 0] > 180) & (win[..., 1] < 80) & (win[..., 2] < 80)).sum() > 5


def test_inputs_from_a_target_set_csv_and_save_to_a_campaign(plotter, rig, tmp_path):
    t = rig.register(1)
    csv = tmp_path / "targets.csv"
    csv.write_text(t.to_csv())
    poly, ids = _named_structure(rig, t)
    plotter.sldv.add_structure(poly, node_ids=ids)
    _top_view(plotter, rig)
    reg = plotter.sldv.register(rig.scanner, inputs=csv, input_sigma=rig.input_sigma)
    for k in range(len(t)):
        _click(plotter, *_display(plotter, t.points[k])[:2])
    assert reg.targets.names == t.names
    camp = Campaign.create(tmp_path / "run.sldv", point_ids=["1"], points=[[0, 0, 0]])
    pid = reg.save(camp, "P2")
    camp.close()
    back = Campaign.load(tmp_path / "run.sldv").placements[pid]
    np.testing.assert_allclose(back.pose.translation, reg.result.translation)
    assert back.targets.names == t.names


def test_bad_sources_say_so_and_record_nothing(plotter, rig):
    t = rig.register(0)
    plotter.sldv.add_structure(rig.mesh)
    _top_view(plotter, rig)
    x, y = _display(plotter, t.points[0])[:2]
    reg = plotter.sldv.register(rig.scanner)  # no inputs at all
    _click(plotter, x, y)
    assert len(reg) == 0 and "no inputs known" in reg.status

    def timeout():
        raise ControllerTimeout("no answer from 127.0.0.1:5020 within 0.5 s")

    reg = plotter.sldv.register(rig.scanner, inputs=timeout)
    _click(plotter, x, y)
    assert len(reg) == 0 and "ControllerTimeout: no answer" in reg.status
    reg = plotter.sldv.register(rig.scanner, inputs=t.inputs[:1])
    _click(plotter, x, y)
    _click(plotter, *_display(plotter, t.points[1])[:2])
    assert len(reg) == 1 and "the input list has 1 rows" in reg.status
    with pytest.raises(InputError, match="nothing to save"):
        reg.save(Campaign(), "P1")
    with pytest.raises(InputError, match="inputs must be a finite \\(n, 2\\) array"):
        plotter.sldv.register(rig.scanner, inputs=[[1, 2, 3]])
    with pytest.raises(InputError, match="scanner must be a sldv_core.Scanner; got str"):
        plotter.sldv.register("head.toml")


def test_registration_needs_a_structure_with_faces(plotter, rig):
    with pytest.raises(InputError, match="needs the structure drawn first"):
        plotter.sldv.register(rig.scanner, inputs=np.zeros((4, 2)))
    cloud = pv.PolyData(np.random.default_rng(0).normal(size=(20, 3)))
    plotter.sldv.add_structure(cloud)
    with pytest.raises(InputError, match="the structure has no faces to click on \\(20 points, 0 lines\\)"):
        plotter.sldv.register(rig.scanner, inputs=np.zeros((4, 2)))


# ---------------------------------------------------------------------------- live controller feedback
class _ControllerSim:
    """``sldv controller-sim`` in a subprocess on a free loopback port; stopped by its PID."""

    def __init__(self, *args):
        import os
        import subprocess

        repo = Path(__file__).resolve().parents[2]
        env = dict(os.environ, PYTHONPATH=str(repo))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sldv_core.cli", "controller-sim", "--port", "0", "--settle", "0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=repo,
        )
        line = self.proc.stdout.readline()
        if not line.startswith("listening on "):
            self.proc.kill()
            raise RuntimeError(f"controller-sim did not start: {line!r} {self.proc.stderr.read()}")
        self.address = line.split("listening on ", 1)[1].strip()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)


@pytest.fixture()
def controller_sim():
    pytest.importorskip("pymodbus")
    sim = _ControllerSim("--head", "0", "--seed", "0")
    yield sim
    sim.stop()


def test_feedback_source_reads_a_live_controller_sim(plotter, rig, controller_sim):
    from sldv_pyvista.feedback import MirrorFeedback, connect_controller

    t = rig.register(0)
    poly, ids = _named_structure(rig, t)
    plotter.sldv.add_structure(poly, node_ids=ids)
    _top_view(plotter, rig)
    ctl = connect_controller(controller_sim.address)
    try:
        feedback = MirrorFeedback(ctl)
        reg = plotter.sldv.register(rig.scanner, inputs=feedback, names=t.names, input_sigma=rig.input_sigma)
        exact, _ = rig.scanner.inverse(rig.heads[0].structure_to_head(t.points))
        for k in range(len(t)):
            ctl.aim(*exact[k])  # the user aims the laser with the controller, then clicks the spot
            _click(plotter, *_display(plotter, t.points[k])[:2])
        assert feedback.reads == len(t) == len(reg)
        np.testing.assert_allclose(reg.targets.inputs, exact, atol=1e-6)  # float32 registers
        err = reg.result.translation - rig.heads[0].translation
        assert (np.abs(err) < 3 * reg.result.std[3:]).all()
    finally:
        ctl.close()
    # The controller gone: the next click says so and records nothing.
    controller_sim.stop()
    n = len(reg)
    reg.undo()
    _click(plotter, *_display(plotter, t.points[-1])[:2])
    assert len(reg) == n - 1 and "the feedback source failed" in reg.status


def test_clicks_snap_to_named_uff_nodes(plotter, rig):
    pytest.importorskip("pyuff")
    from sldv_core import read_geometry

    g = read_geometry(Path(__file__).resolve().parents[1] / "data" / "uff" / "oros_modal_cylinder_15_2412.uff")
    plotter.sldv.add_structure(g)  # the Geometry itself: its node ids come along
    assert plotter.sldv.node_ids is not None
    plotter.sldv.view_isometric(None)
    plotter.render()
    reg = plotter.sldv.register(rig.scanner, inputs=np.zeros((10, 2)))
    # A node facing the camera: the one nearest the camera position.
    cam = np.asarray(plotter.camera.position)
    k = int(np.argmin(np.linalg.norm(g.nodes - cam, axis=1)))
    x, y = _display(plotter, g.nodes[k])[:2]
    _click(plotter, x + 1, y - 1)  # a pixel off: still that node
    assert reg.targets.names == [str(g.node_ids[k])]
    np.testing.assert_array_equal(reg.targets.points[0], g.nodes[k])


# ---------------------------------------------------------------------------- one render per click, same pictures
def _shown_top_view(p, rig, mesh=None):
    """The top view with its first frame drawn, as in a shown window (pyvista renders nothing before it)."""
    p.sldv.add_structure(rig.mesh if mesh is None else mesh)
    _top_view(p, rig)
    p.show(auto_close=False)


def _frame_counter(p):
    """A real count of the frames the render window draws (its EndEvent)."""
    frames = [0]
    p.render_window.AddObserver("EndEvent", lambda *_: frames.__setitem__(0, frames[0] + 1))
    return frames


def _plain_pick(p, x, y):
    """A cell picker on the structure without a locator (it tests every cell): (hit, cell id, point id, position)."""
    from vtkmodules.vtkRenderingCore import vtkCellPicker

    picker = vtkCellPicker()
    picker.SetTolerance(0.0005)
    picker.PickFromListOn()
    picker.AddPickList(p.actors["sldv structure"])
    hit = picker.Pick(float(x), float(y), 0.0, p.renderer)
    return bool(hit), picker.GetCellId(), picker.GetPointId(), np.array(picker.GetPickPosition())


def _vtk_mutable(value):
    from vtkmodules.vtkCommonCore import reference

    return reference(value)


def _drawn_as_before(p, reg):
    """The registration's scene drawn the way it was before (every part rebuilt through the public add_*)."""
    from sldv_pyvista.registration import STATUS_NAME

    comp = p.sldv
    if len(reg):
        p.add_point_labels(
            reg.targets.points,
            list(reg.targets.names),
            font_size=12,
            point_size=10,
            point_color="blue",
            text_color="blue",
            render_points_as_spheres=True,
            shape=None,
            always_visible=True,
            name="sldv picks",
            pickable=False,
        )
    if reg.result is not None:
        p.remove_actor("sldv picks-labels", render=False)
        comp.add_heads({"reg": reg.result}, prefix="sldv head", legend=False, labels=False)
        comp.add_lines_of_sight(reg.result, reg.targets.points, name="sldv lines reg")
        comp.add_targets(reg.result, targets=reg.targets)
    p.add_text(reg.status, position="upper_left", font_size=11, color="black", name=STATUS_NAME)
    p.render()
    return rgb(p)


def test_each_click_renders_once_and_draws_its_marker(plotter, rig):
    t = rig.register(0)
    _shown_top_view(plotter, rig)
    frames = _frame_counter(plotter)
    reg = plotter.sldv.register(rig.scanner, inputs=t.inputs, names=t.names, input_sigma=rig.input_sigma)
    assert frames[0] == 1  # the status line drawn
    for k in range(len(t)):
        before = rgb(plotter)  # (a screenshot reads the last frame back: no render)
        x, y = _display(plotter, t.points[k])[:2]
        frames[0] = 0
        _click(plotter, x, y)
        assert len(reg) == k + 1 and frames[0] == 1, (k, frames[0])
        after = rgb(plotter)
        col, row = int(round(x)), SIZE[1] - 1 - int(round(y))
        win = (slice(row - 4, row + 5), slice(col - 4, col + 5))
        # The new marker is in the frame: blue picks before a pose, the targets' colour (0, 115, 217) with it.
        assert (np.abs(after[win] - before[win]).max(axis=-1) > 60).sum() >= 20, k
        marker = after[win]
        assert ((marker[..., 2] > 120) & (marker[..., 2] > marker[..., 0] + 60)).sum() >= 20, k
    assert reg.result is not None
    frames[0] = 0
    reg.undo()
    assert frames[0] == 1
    frames[0] = 0
    _click(plotter, 3, 3)  # the background: the status line says so, in one frame too
    assert frames[0] == 1 and "the background adds nothing" in reg.status
    x, y = _display(plotter, t.points[0])[:2]
    frames[0] = 0
    _click(plotter, x, y, drag=25)  # a camera drag: the style's own frame only, nothing recorded
    assert frames[0] == 1 and len(reg) == len(t) - 1


def test_pictures_are_those_of_the_parts_rebuilt_as_before(rig):
    """Updated in place, the scene draws pixel for pixel what rebuilding every part drew."""
    t = rig.register(0, rng=np.random.default_rng(2))
    inputs = t.inputs.copy()
    inputs[4] += [0.05, -0.04]  # an outlier from the 5th click on: both marker colours, both label sets
    live = pv.Plotter(off_screen=True, window_size=SIZE)
    live.set_background("white")
    _shown_top_view(live, rig)
    try:
        reg = live.sldv.register(rig.scanner, inputs=inputs, names=t.names, input_sigma=rig.input_sigma)
        steps = [("click", k) for k in range(len(t))] + [("undo", None)] * 4 + [("click", 3)]
        for what, k in steps:
            if what == "click":
                _click(live, *_display(live, t.points[k])[:2])
            else:
                reg.undo()
            ref = pv.Plotter(off_screen=True, window_size=SIZE)  # a new one each time, as before each rebuild
            try:
                ref.set_background("white")
                _shown_top_view(ref, rig)
                want = _drawn_as_before(ref, reg)
            finally:
                ref.close()
            img = rgb(live)
            assert coloured(img).sum() > 50, (what, k, len(reg))  # markers drawn, not an empty scene
            np.testing.assert_array_equal(img, want, err_msg=f"after {what} {k}, {len(reg)} targets")
    finally:
        live.close()


def test_the_located_pick_finds_the_cell_and_point_of_the_plain_pick(plotter, rig):
    from sldv_core.sim import plate_mesh

    mesh = plate_mesh(nx=155, ny=80)  # 50 620 triangles: the cells are smaller than a pixel or two
    _shown_top_view(plotter, rig, mesh)
    reg = plotter.sldv.register(rig.scanner, inputs=np.zeros((400, 2)))
    picker = reg._picker
    # The picker holds a locator of the very dataset the structure's actor draws (vtkCellPicker uses it for that one).
    drawn = plotter.actors["sldv structure"].GetMapper().GetInput()
    assert reg._picker_locator is reg._locator
    assert reg._locator.locator.GetDataSet().GetAddressAsString("") == drawn.GetAddressAsString("")
    tolerance_mm = 0.0005 * np.hypot(*SIZE) * _pixel_mm(plotter)  # the pickers' tolerance, in the plane of view
    hits, same_cell = 0, 0
    for x in np.linspace(2, SIZE[0] - 3, 17):
        for y in np.linspace(2, SIZE[1] - 3, 13):
            hit, cell, point, pos = _plain_pick(plotter, x, y)
            assert bool(picker.Pick(float(x), float(y), 0.0, plotter.renderer)) == hit, (x, y)
            if not hit:
                continue
            hits += 1
            np.testing.assert_array_equal(picker.GetPickPosition(), pos)  # the position: bit for bit
            assert picker.GetPointId() == point, (x, y)
            if picker.GetCellId() == cell:
                same_cell += 1
            else:  # a tie: coplanar cells within the tolerance of the ray, at the same depth; either is right
                for c in (cell, picker.GetCellId()):
                    closest, sub, pc, d2, w = [0.0] * 3, _vtk_mutable(0), [0.0] * 3, _vtk_mutable(0.0), [0.0] * 3
                    drawn.GetCell(c).EvaluatePosition(pos, closest, sub, pc, d2, w)
                    assert np.sqrt(d2.get()) <= tolerance_mm, (x, y, c)
    assert hits > 90 and same_cell > hits // 2, (hits, same_cell)  # 99 of the 221 on the plate and clamp
    # Built once for the mesh: the next registration on it picks with the same locator.
    loc = reg._locator
    reg2 = plotter.sldv.register(rig.scanner, inputs=np.zeros((4, 2)))
    assert reg2._locator is loc


def test_clicks_give_the_pose_of_plain_picks(plotter, rig):
    """Picked through the locator, the targets and the pose are those the plain cell picker gave."""
    from sldv_core import estimate_pose

    t = rig.register(0, rng=np.random.default_rng(5))
    _shown_top_view(plotter, rig)
    reg = plotter.sldv.register(rig.scanner, inputs=t.inputs, names=t.names, input_sigma=rig.input_sigma)
    plain = []
    for k in range(len(t)):
        x, y = (int(round(v)) for v in _display(plotter, t.points[k])[:2])
        hit, _, _, pos = _plain_pick(plotter, x, y)
        assert hit
        plain.append(pos)
        _click(plotter, x, y)
    np.testing.assert_allclose(reg.targets.points, plain, atol=1e-9)
    want = estimate_pose(
        rig.scanner, np.array(plain), t.inputs, names=t.names, options=PoseOptions(input_sigma=rig.input_sigma)
    )
    np.testing.assert_allclose(reg.result.translation, want.translation, atol=1e-9)
    np.testing.assert_allclose(reg.result.rotation.as_matrix(), want.rotation.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(reg.result.residual_mm, want.residual_mm, atol=1e-9)
