"""Driving the beam from real windows on our own Xvfb: xdotool keys and clicks against ``sldv controller-sim``.

The mirror command registers are read back from the simulator by a second Modbus client, and the pose of
the recorded targets is compared with the simulator's truth (its rig's head 0).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")
pytest.importorskip("pymodbus")

from xwindow import xdotool  # noqa: E402

from sldv_core import Campaign, SimulatedRig, estimate_pose, read_targets  # noqa: E402
from sldv_core.aiming import aim  # noqa: E402

W, H = 900, 700
SLDV = [sys.executable, "-m", "sldv_core.cli"]
REPO = Path(__file__).resolve().parents[2]
COARSE, FINE = 0.1, 0.01


@pytest.fixture()
def controller_sim():
    """``sldv controller-sim`` (default rig, seed 0, head 0) on a free loopback port; stopped by its PID."""
    sim = subprocess.Popen(
        [*SLDV, "controller-sim", "--port", "0", "--settle", "0.02"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    try:
        line = sim.stdout.readline()
        assert line.startswith("listening on "), sim.stderr.read()
        yield line.split("listening on ", 1)[1].strip()
    finally:
        sim.kill()
        sim.wait(10)


def _start(display, *args):
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    env["DISPLAY"] = display
    return subprocess.Popen(
        [*SLDV, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
    )


def _window(display, app, name, timeout_s=120.0):
    """The window's id once it is mapped; a command that ended first fails with its own error."""
    deadline = time.monotonic() + timeout_s
    while True:
        found = xdotool(display, "search", "--onlyvisible", "--name", name)
        if found.returncode == 0 and found.stdout.split():
            time.sleep(1.5)  # the first frame drawn
            return found.stdout.split()[0]
        if app.poll() is not None:
            pytest.fail(f"sldv ended before its window opened: {app.stderr.read()}")
        assert time.monotonic() < deadline, f"no window {name!r} within {timeout_s:g} s"
        time.sleep(0.3)


def _commands(address):
    """The mirror command registers as the simulator holds them, read by a client of our own."""
    from sldv_pyvista.feedback import connect_controller

    ctl = connect_controller(address)
    try:
        snap = ctl.read(["mirror_x_command", "mirror_y_command"])
        return np.array([snap["mirror_x_command"], snap["mirror_y_command"]])
    finally:
        ctl.close()


def _jog_keys(delta):
    """The arrow keys that move the command by ``delta`` V: coarse steps first, then fine ones."""
    keys, reached = [], np.zeros(2)
    for axis, (minus, plus) in enumerate((("Left", "Right"), ("Down", "Up"))):
        n = int(round(delta[axis] / COARSE))
        m = int(round((delta[axis] - n * COARSE) / FINE))
        keys += [plus if n > 0 else minus] * abs(n) + [f"shift+{plus}" if m > 0 else f"shift+{minus}"] * abs(m)
        reached[axis] = n * COARSE + m * FINE
    return keys, reached


def _press(display, wid, keys):
    for k in range(0, len(keys), 40):
        done = xdotool(display, "key", "--window", wid, "--delay", "15", *keys[k : k + 40])
        assert done.returncode == 0, done.stderr
    time.sleep(0.5)


def _until(address, want, timeout_s=30.0):
    """The command registers once they reach ``want`` (the window works through its queued keys), or at the timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = _commands(address)
        if np.abs(got - want).max() <= 2e-6 or time.monotonic() > deadline:
            return got
        time.sleep(0.2)


def _moved(address, before, timeout_s=30.0):
    """The command registers once they differ from ``before`` (the window got to the click), or at the timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = _commands(address)
        if np.abs(got - before).max() > 2e-6 or time.monotonic() > deadline:
            return got
        time.sleep(0.2)


def _click(display, wid, x, y):
    assert xdotool(display, "mousemove", "--window", wid, int(round(x)), int(round(y))).returncode == 0
    assert xdotool(display, "click", "1").returncode == 0
    time.sleep(0.6)


def _display_xy(plotter, points):
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    c = vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    out = []
    for q in np.atleast_2d(points):
        c.SetValue(*q)
        x, y = c.GetComputedDoubleDisplayValue(plotter.renderer)
        out.append((x, H - 1 - y))  # X11: origin top left
    return np.array(out)


def _red_near(img, xy, r=9):
    c, row = int(round(xy[0])), int(round(xy[1]))
    win = img[max(row - r, 0) : row + r + 1, max(c - r, 0) : c + r + 1]
    return int(((win[..., 0] > 200) & (win[..., 1] < 60) & (win[..., 2] < 60)).sum())


def _rgb(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def test_register_jogged_clicked_and_recorded_gives_the_true_pose(display, controller_sim, tmp_path):
    rig = SimulatedRig.default(seed=0)  # what `sldv controller-sim` plays
    truth = rig.heads[0]
    known = rig.register(0)
    geometry, scanner = tmp_path / "plate.sldv", tmp_path / "head.toml"
    Campaign(name="plate", mesh=rig.mesh).save(geometry)
    rig.scanner.save(scanner)
    targets_csv = tmp_path / "known.csv"
    targets_csv.write_text(
        "name,x,y,z\n" + "".join(f"{n},{p[0]:g},{p[1]:g},{p[2]:g}\n" for n, p in zip(known.names, known.points))
    )
    out_csv, shot = tmp_path / "P1_targets.csv", tmp_path / "window.png"
    app = _start(
        display,
        "register",
        "--geometry",
        geometry,
        "--scanner",
        scanner,
        "--controller",
        controller_sim,
        "--targets",
        targets_csv,
        "--out",
        out_csv,
        "--view",
        "top",
        "--window-size",
        f"{W}x{H}",
        "--jog-step",
        COARSE,
        "--fine-step",
        FINE,
        "--screenshot",
        shot,
    )
    from sldv_pyvista.cli_register import top_view

    p = pv.Plotter(off_screen=True, window_size=(W, H))
    p.sldv.add_structure(rig.mesh)
    top_view(p)
    p.render()
    where = _display_xy(p, known.points)
    p.close()
    want = aim(rig.scanner, truth, known.points).inputs  # the inputs that put the true beam on each target
    try:
        wid = _window(display, app, "sldv register")
        start = _commands(controller_sim)
        _click(display, wid, *where[0])  # no pose yet: a click commands nothing
        time.sleep(2.0)
        np.testing.assert_array_equal(_commands(controller_sim), start)
        for k in range(len(known)):
            if k >= 4:  # a pose from the 4 recorded: the click puts the beam near the target
                before = _commands(controller_sim)
                _click(display, wid, *where[k])
                aimed = _moved(controller_sim, before)
                assert np.abs(aimed - want[k]).max() < 0.05 < np.abs(before - want[k]).max(), (k, aimed, want[k])
            now = _commands(controller_sim)
            keys, reached = _jog_keys(want[k] - now)
            _press(display, wid, keys)
            got = _until(controller_sim, now + reached)  # the registers moved by the keys' steps
            np.testing.assert_allclose(got, now + reached, atol=2e-6)
            assert np.abs(got - want[k]).max() <= FINE / 2 + 1e-6
            _press(display, wid, ["Return"])
        time.sleep(0.5)
        xdotool(display, "key", "--window", wid, "q")
        stdout, stderr = app.communicate(timeout=120)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    assert app.returncode == 0, stderr
    assert stdout.startswith(f"{len(known)} targets written to {out_csv}"), stdout
    got = read_targets(out_csv)
    assert got.names == known.names
    np.testing.assert_array_equal(got.points, known.points)
    assert np.abs(got.inputs - want).max() <= FINE / 2 + 1e-5  # settled feedback = the jogged command
    res = estimate_pose(rig.scanner, got.points, got.inputs, names=got.names)
    sd = np.sqrt(np.diag(res.covariance))
    err_t = res.translation - truth.translation
    err_r = (res.rotation * truth.rotation.inv()).as_rotvec()
    assert (np.abs(err_t) <= 3 * sd[3:]).all(), (err_t, sd[3:])
    assert (np.abs(err_r) <= 3 * sd[:3]).all(), (err_r, sd[:3])
    # the red dot where the beam hits, at the last target, in the real window's picture
    assert _red_near(_rgb(shot), where[-1]) > 10


def test_view_keys_and_click_drive_the_beam_and_record(display, controller_sim, demo_campaign_path, tmp_path):
    from sldv_pyvista.viewer import open_file

    campaign = Campaign.load(demo_campaign_path)
    pl = campaign.placements["P1"]
    point = np.asarray(campaign.points[5], dtype=float)
    targets_csv, out_csv, shot = tmp_path / "known.csv", tmp_path / "rec.csv", tmp_path / "view.png"
    targets_csv.write_text(f"name,x,y,z\nA,{point[0]:g},{point[1]:g},{point[2]:g}\n")
    p = pv.Plotter(off_screen=True, window_size=(W, H))
    open_file(p, demo_campaign_path)
    p.render()
    xy = _display_xy(p, point)[0]
    p.close()
    app = _start(
        display,
        "view",
        demo_campaign_path,
        "--controller",
        controller_sim,
        "--placement",
        "P1",
        "--targets",
        targets_csv,
        "--out",
        out_csv,
        "--window-size",
        f"{W}x{H}",
        "--screenshot",
        shot,
    )
    try:
        wid = _window(display, app, "sldv view")
        start = _commands(controller_sim)
        _press(display, wid, ["Right", "Right", "Right", "Up", "shift+Up", "shift+Left"])
        jogged = start + [3 * COARSE - FINE, COARSE + FINE]
        np.testing.assert_allclose(_until(controller_sim, jogged), jogged, atol=2e-6)
        _click(display, wid, *xy)
        aimed = _moved(controller_sim, jogged)
        want = aim(pl.scanner, pl.pose, point[None, :]).inputs[0]
        assert np.abs(aimed - want).max() < 0.05, (aimed, want)  # the pick is within a pixel of the point
        _press(display, wid, ["Return"])
        xdotool(display, "mousemove", "--window", wid, W - 5, H // 2)  # away: the hover label covered the dot
        time.sleep(0.8)  # a feedback tick: the dot is drawn at the settled mirrors
        xdotool(display, "key", "--window", wid, "q")
        stdout, stderr = app.communicate(timeout=120)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    assert app.returncode == 0, stderr
    assert f"1 targets written to {out_csv}" in stdout
    rec = read_targets(out_csv)
    assert rec.names == ["A"]
    np.testing.assert_allclose(rec.inputs[0], aimed, atol=1e-5)
    assert _red_near(_rgb(shot), xy) > 10


def _run(*args):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    return subprocess.run([*SLDV, *map(str, args)], capture_output=True, text=True, timeout=300, env=env, cwd=REPO)


def test_bad_drive_options_are_one_line_errors_before_any_window(demo_campaign_path, tmp_path):
    rig = SimulatedRig.default(seed=0)
    geometry, scanner = tmp_path / "plate.sldv", tmp_path / "head.toml"
    Campaign(name="plate", mesh=rig.mesh).save(geometry)
    rig.scanner.save(scanner)
    inputs = tmp_path / "inputs.csv"
    inputs.write_text(rig.register(0).to_csv())
    known, twice = tmp_path / "known.csv", tmp_path / "twice.csv"
    known.write_text("name,x,y,z\nA,0,0,0\n")
    twice.write_text("name,x,y,z\nA,0,0,0\nA,1,0,0\n")
    out = tmp_path / "out.csv"
    reg = ["register", "--geometry", geometry, "--scanner", scanner, "--out", out]
    nobody = "127.0.0.1:9"  # never contacted: the options are checked first
    cases = [
        (
            [*reg, "--inputs", inputs, "--targets", known],
            "sldv register: error: --targets is the list Return records from the controller; "
            "it needs --controller HOST:PORT",
        ),
        (
            [*reg, "--controller", nobody, "--targets", known, "--names", "A"],
            "sldv register: error: --targets names the targets itself: give --targets or --names, not both",
        ),
        (
            [*reg, "--controller", nobody, "--targets", twice],
            f"sldv register: error: {twice}: target 'A' is listed twice",
        ),
        (
            [*reg, "--controller", nobody, "--jog-step", "0"],
            "sldv register: error: argument --jog-step: must be a number > 0 V; got 0 (see sldv register --help)",
        ),
        (
            ["view", demo_campaign_path, "--controller", nobody, "--targets", known],
            "sldv view: error: --targets (the list Return records) and --out (the file it is written to) go together",
        ),
        (
            ["view", demo_campaign_path, "--targets", known, "--out", out],
            "sldv view: error: --targets and --out record from the controller; they need --controller HOST:PORT",
        ),
        (
            ["view", demo_campaign_path, "--controller", nobody, "--fine-step", "-1"],
            "sldv view: error: argument --fine-step: must be a number > 0 V; got -1 (see sldv view --help)",
        ),
    ]
    for args, message in cases:
        proc = _run(*args)
        usage = "argument --" in message  # a value out of its range is argparse's usage error: exit 2
        assert proc.returncode == (2 if usage else 1) and proc.stderr.strip() == message, (args, proc.stderr)
    assert not out.exists()
