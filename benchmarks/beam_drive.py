"""Beam drive speed: an arrow key to the mirror command to the redrawn red dot, against its bound.

``sldv controller-sim`` (default rig, seed 0, --settle 0) in its own process on a free loopback
port, reached over real Modbus TCP by the drive's ``ScannerController``. The rig's structure
in an off-screen 1280 x 800 plotter (EGL) that has drawn its first frame, seen from +z, with
head 0's true pose, so the dot is drawn from the first key on. Each key is a real
``KeyPressEvent`` through the VTK interactor (Right or Left, coarse step 0.1 V, going back and
forth); the time runs from the event to the end of the frame that shows the dot at its new
place: the command written (one write request), the feedback read (one read request), the
beam's ray cast on the structure's cell locator, the dot moved, one render.

Each run proves what it timed:

- the first frame was drawn (the render window's frame count and structure pixels read back);
- each key wrote the command: the simulator's command registers, read back by a second client
  after the timed key, hold the stepped command;
- each key drew one frame (the EndEvent count) and the dot moved in it: the centroid of the red
  pixels read back from that frame (no re-render) moved, and sits within 4 pixels of the projected
  beam hit (the dot is 14 pixels wide; its shaded rim is not counted as red).

The bound, from the same scene, link and run: one ``command`` + one ``read`` of the feedback
(the Modbus write + read round trips) + one bare ``render()``; the target is a key within 1.5
times that sum. Its parts are timed right after each key (interleaved), so both see the same load.

Run: .venv/bin/python benchmarks/beam_drive.py [--keys 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "plugin"):  # run as `python benchmarks/x.py` from a checkout
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
from plugin_registration import Frames, display_xy, spread  # noqa: E402

from sldv_core import SimulatedRig  # noqa: E402
from sldv_pyvista.beam_drive import BeamDrive, DriveOptions  # noqa: E402
from sldv_pyvista.feedback import connect_controller  # noqa: E402

SIZE = (1280, 800)
TARGET_RATIO = 1.5


def start_sim():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugin")]))
    sim = subprocess.Popen(
        [sys.executable, "-m", "sldv_core.cli", "controller-sim", "--port", "0", "--settle", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    line = sim.stdout.readline()
    if not line.startswith("listening on "):
        sim.kill()
        raise SystemExit(f"controller-sim did not start: {sim.stderr.read()}")
    return sim, line.split("listening on ", 1)[1].strip()


def red_centroid(img) -> np.ndarray | None:
    red = (img[..., 0] > 200) & (img[..., 1] < 60) & (img[..., 2] < 60)
    if red.sum() < 10:
        return None
    rows, cols = np.nonzero(red)
    return np.array([cols.mean(), rows.mean()])


def scene(rig):
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    frames = Frames(p.render_window)
    p.set_background("white")
    p.sldv.add_structure(rig.mesh)
    from sldv_pyvista.cli_register import top_view

    top_view(p)
    p.show(auto_close=False)  # off-screen: draws the first frame and returns
    img = frames.read()
    drawn = int((np.abs(img - 255).max(axis=-1) > 30).sum())
    assert frames.count >= 1 and drawn > 0.2 * SIZE[0] * SIZE[1], (frames.count, drawn)
    return p, frames, drawn


def keys(address, rig, n_keys: int) -> dict:
    p, frames, drawn = scene(rig)
    ctl = connect_controller(address)
    check = connect_controller(address)  # a second client: what the simulator holds
    drive = BeamDrive(p, ctl, rig.scanner, pose=rig.heads[0], options=DriveOptions(period_ms=0))
    drive.command([0.0, 0.0])
    iren = p.iren.interactor
    h = SIZE[1]
    times, moved, off, trips, renders = [], [], [], [], []
    last = red_centroid(frames.read())
    assert last is not None, "no red dot before the first key"
    for k in range(n_keys):
        key = "Right" if (k // 5) % 2 == 0 else "Left"  # five steps each way
        want = drive.command_v + [0.1 if key == "Right" else -0.1, 0.0]
        n0 = frames.count
        t0 = time.perf_counter()
        iren.SetKeySym(key)
        iren.SetShiftKey(0)
        iren.InvokeEvent("KeyPressEvent")
        dt = 1e3 * (time.perf_counter() - t0)
        assert frames.count == n0 + 1, f"key {k + 1} drew {frames.count - n0} frames"
        snap = check.read(["mirror_x_command", "mirror_y_command"])
        held = np.array([snap["mirror_x_command"], snap["mirror_y_command"]])
        assert np.abs(held - want).max() < 1e-6, (held, want)
        now = red_centroid(frames.read())
        assert now is not None and drive.hit is not None, f"key {k + 1}: no dot"
        x, y = display_xy(p.renderer, drive.hit)
        off.append(float(np.hypot(now[0] - x, now[1] - (h - 1 - y))))
        moved.append(float(np.linalg.norm(now - last)))
        assert off[-1] <= 4.0 and moved[-1] > 1.0, (k, off[-1], moved[-1])
        last = now
        times.append(dt)
        # the bound's parts right after each key: the load of the shared cores swings within a run
        t0 = time.perf_counter()
        ctl.command(*drive.command_v)
        ctl.read(["mirror_x_feedback", "mirror_y_feedback"])
        trips.append(1e3 * (time.perf_counter() - t0))
        n0 = frames.count
        t0 = time.perf_counter()
        p.render()
        renders.append(1e3 * (time.perf_counter() - t0))
        assert frames.count == n0 + 1, "the bare render drew no frame"
    ctl.close()
    check.close()
    p.close()
    return {"key": times, "trip": trips, "render": renders, "moved": moved, "off": off, "drawn": drawn}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keys", type=int, default=20, help="timed keys per repeat")
    ap.add_argument("--repeats", type=int, default=3, help="scenes (each its own plotter and link)")
    args = ap.parse_args()
    rig = SimulatedRig.default(seed=0)
    print(
        f"window {SIZE[0]} x {SIZE[1]} off-screen (EGL); {rig.mesh.n_faces} triangles; "
        f"{args.repeats} x {args.keys} keys"
    )
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    sim, address = start_sim()
    try:
        rows = {"key": [], "trip": [], "render": [], "moved": [], "off": []}
        for _ in range(args.repeats):
            r = keys(address, rig, args.keys)
            for k in rows:
                rows[k] += r[k]
    finally:
        sim.kill()  # the simulator this script started, by its process
        sim.wait(10)
    key = statistics.median(rows["key"])
    bound = statistics.median(rows["trip"]) + statistics.median(rows["render"])
    print(f"  proofs: first frame drawn ({r['drawn']} structure pixels read back); every key wrote the command")
    print(f"  (read back by a second client), drew one frame, and moved the red dot by {min(rows['moved']):.1f}-")
    print(f"  {max(rows['moved']):.1f} pixels, within {max(rows['off']):.2f} pixels of the projected beam hit")
    print(f"  key to redrawn dot ms                   {spread(rows['key'])}")
    print(f"  bound: Modbus write + read ms           {spread(rows['trip'])}")
    print(f"         bare render ms                   {spread(rows['render'])}")
    print(
        f"  bound {bound:.1f} ms; key / bound = {key / bound:.2f} (target {TARGET_RATIO}: "
        f"{'met' if key <= TARGET_RATIO * bound else 'NOT met'})"
    )
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
