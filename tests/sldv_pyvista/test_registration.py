"""Interactive registration driven by real VTK events (left-button press/release, key press) off-screen."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

sys.path.insert(0, str(Path(__file__).parent))
from pvhelpers import rgb  # noqa: E402

from sldv_core import Campaign, ControllerTimeout, InputError, SimulatedRig  # noqa: E402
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
