"""Interactive registration speed: a click to the redrawn pose, against one render + one pick + one pose.

The simulated rig's plate and clamp, re-meshed to 50 620 and to 1 005 420
triangles, in an off-screen 1280 x 800 plotter (EGL) that has drawn its first
frame, as a shown window has (before it, pyvista's ``render()`` draws nothing:
a click would cost no render at all). Each click is a real left-button press
and release through the VTK interactor at a target's display position; the
time runs from the press to the end of the frame that shows the new target
and pose (pick, ``ml`` pose, head, lines of sight, labels, status line).
Clicks 4 to 7 have a pose to compute.

Each run proves what it timed:

- the first frame was drawn: the render window's frame count (its EndEvent)
  and structure pixels read back, not the background;
- each click was drawn: the pixels around the new target changed in the frame
  read back after it (read with no re-render: the frame count is checked);
- the frames each click drew are counted and printed.

The bound, from the same scene in the same run: one bare ``render()`` of it
(pose drawn) + one pick of a ``vtkCellPicker`` with a ``vtkStaticCellLocator``
+ one ``estimate_pose`` of the same 7 targets; the target is a click within
1.5 times that sum.

Run: .venv/bin/python benchmarks/plugin_registration.py [--repeats 3] [--sizes 50k 1m]
"""

from __future__ import annotations

import argparse
import os
import statistics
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
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkStaticCellLocator  # noqa: E402
from vtkmodules.vtkRenderingCore import vtkCellPicker, vtkCoordinate, vtkWindowToImageFilter  # noqa: E402

from sldv_core import PoseOptions, SimulatedRig, estimate_pose  # noqa: E402
from sldv_core.sim import plate_mesh  # noqa: E402

SIZE = (1280, 800)
MESHES = {"50k": (155, 80), "1m": (705, 355)}  # plate_mesh subdivisions: 50 620 and 1 005 420 triangles
TARGET_RATIO = 1.5


class Frames:
    """The frames a render window draws, counted by its EndEvent; and its last frame read back without a render."""

    def __init__(self, window) -> None:
        self.window = window
        self.count = 0
        window.AddObserver("EndEvent", self._end)

    def _end(self, *_) -> None:
        self.count += 1

    def read(self) -> np.ndarray:
        before = self.count
        grab = vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.ShouldRerenderOff()  # the frame as drawn, not a new one
        grab.ReadFrontBufferOff()
        grab.Update()
        img = grab.GetOutput()
        w, h, _ = img.GetDimensions()
        rgb = vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)[::-1, :, :3].astype(int)
        assert self.count == before, "reading the frame back rendered a new one"
        return rgb


def spread(xs) -> str:
    xs = sorted(xs)
    return f"median {statistics.median(xs):8.2f}  min {xs[0]:8.2f}  max {xs[-1]:8.2f}  (n={len(xs)})"


def display_xy(renderer, point) -> tuple[int, int]:
    coord = vtkCoordinate()
    coord.SetCoordinateSystemToWorld()
    coord.SetValue(*np.asarray(point, float))
    return tuple(int(round(v)) for v in coord.GetComputedDoubleDisplayValue(renderer)[:2])


def shown_scene(mesh):
    """The top view of ``mesh`` with its first frame drawn, checked."""
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    frames = Frames(p.render_window)
    p.set_background("white")
    p.sldv.add_structure(mesh)
    lo, hi = mesh.bounds()
    c = (lo + hi) / 2
    p.camera_position = [(c[0], c[1], 3000.0), tuple(c), (0, 1, 0)]
    p.camera.parallel_projection = True
    p.camera.parallel_scale = 0.6 * (hi[1] - lo[1])
    t0 = time.perf_counter()
    p.show(auto_close=False)  # off-screen: draws the first frame and returns
    first = time.perf_counter() - t0
    img = frames.read()
    drawn = int((np.abs(img - 255).max(axis=-1) > 30).sum())
    assert frames.count >= 1 and drawn > 0.2 * SIZE[0] * SIZE[1], (frames.count, drawn)
    return p, frames, first, drawn


def clicks(mesh, rig, targets, repeats: int) -> dict:
    """Registrations of the 7 targets by real clicks; each click timed and its drawing proved."""
    with_pose, without, per_click, changed, firsts = [], [], [], [], []
    bound = {"render": [], "pick": [], "pose": []}
    for _ in range(repeats):
        p, frames, first, drawn = shown_scene(mesh)
        firsts.append(first)
        reg = p.sldv.register(rig.scanner, inputs=targets.inputs, names=targets.names, input_sigma=rig.input_sigma)
        iren = p.iren.interactor
        h = SIZE[1]
        for k, point in enumerate(targets.points):
            x, y = display_xy(p.renderer, point)
            before = frames.read()
            n0 = frames.count
            t0 = time.perf_counter()
            iren.SetEventInformation(x, y, 0, 0)
            iren.InvokeEvent("LeftButtonPressEvent")
            iren.InvokeEvent("LeftButtonReleaseEvent")  # pick, pose, redraw and the frame happen here
            dt = 1e3 * (time.perf_counter() - t0)
            per_click.append(frames.count - n0)
            after = frames.read()
            row, col = h - 1 - y, x
            win = (slice(row - 6, row + 7), slice(col - 6, col + 7))
            n_changed = int((np.abs(after[win] - before[win]).max(axis=-1) > 60).sum())
            assert len(reg) == k + 1 and n_changed >= 20, f"click {k + 1} not drawn: {n_changed} pixels changed"
            changed.append(n_changed)
            (with_pose if k >= 3 else without).append(dt)
        assert reg.result is not None
        for part, times in bound_parts(p, frames, rig, targets).items():
            bound[part] += times
        p.close()
    return {
        "with_pose": with_pose,
        "without": without,
        "frames_per_click": per_click,
        "changed": changed,
        "first": firsts,
        "drawn": drawn,
        "bound": bound,
    }


def bound_parts(p, frames, rig, targets, n: int = 7) -> dict:
    """One bare render of the scene as drawn, one located pick, one estimate_pose: medians of n."""
    renders = []
    for _ in range(n):
        n0 = frames.count
        t0 = time.perf_counter()
        p.render()
        renders.append(1e3 * (time.perf_counter() - t0))
        assert frames.count == n0 + 1, "the bare render drew no frame"
    picker = vtkCellPicker()
    picker.SetTolerance(0.0005)
    actor = p.actors["sldv structure"]
    picker.PickFromListOn()
    picker.AddPickList(actor)
    locator = vtkStaticCellLocator()
    locator.SetDataSet(actor.GetMapper().GetInput())
    locator.BuildLocator()
    picker.AddLocator(locator)
    picks = []
    for point in targets.points:
        x, y = display_xy(p.renderer, point)
        t0 = time.perf_counter()
        hit = picker.Pick(float(x), float(y), 0.0, p.renderer)
        picks.append(1e3 * (time.perf_counter() - t0))
        assert hit and np.linalg.norm(np.array(picker.GetPickPosition()) - point) < 2.0
    poses = []
    options = PoseOptions(input_sigma=rig.input_sigma)  # what the registration fits with
    for _ in range(n):
        t0 = time.perf_counter()
        estimate_pose(rig.scanner, targets.points, targets.inputs, names=targets.names, options=options)
        poses.append(1e3 * (time.perf_counter() - t0))
    return {"render": renders, "pick": picks, "pose": poses}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="registrations (7 clicks each) per mesh")
    ap.add_argument("--sizes", nargs="+", choices=tuple(MESHES), default=list(MESHES), help="meshes to run")
    args = ap.parse_args()
    rig = SimulatedRig.default(seed=0, n_points=20)
    targets = rig.register(0)
    print(f"window {SIZE[0]} x {SIZE[1]} off-screen (EGL); {args.repeats} registrations of {len(targets)} clicks")
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    for key in args.sizes:
        nx, ny = MESHES[key]
        mesh = plate_mesh(nx=nx, ny=ny)
        r = clicks(mesh, rig, targets, args.repeats)
        b = r["bound"]
        med = {k: statistics.median(v) for k, v in b.items()}
        bound = med["render"] + med["pick"] + med["pose"]
        click = statistics.median(r["with_pose"])
        print(f"\n{mesh.n_faces} triangles: first frame {spread([1e3 * t for t in r['first']])} ms")
        frames = sorted(set(r["frames_per_click"]))
        print(f"  proofs: first frame drawn ({r['drawn']} structure pixels read back); every click drawn")
        print(f"  ({min(r['changed'])}-{max(r['changed'])} pixels changed at its target); frames per click {frames}")
        print(f"  click to redrawn pose (targets 4..7) ms  {spread(r['with_pose'])}")
        print(f"  click, no pose yet (targets 1..3) ms     {spread(r['without'])}")
        print(f"  bound: bare render ms                    {spread(b['render'])}")
        print(f"         located pick ms                   {spread(b['pick'])}")
        print(f"         estimate_pose ms                  {spread(b['pose'])}")
        print(
            f"  bound {bound:.1f} ms; click / bound = {click / bound:.2f} (target {TARGET_RATIO}: "
            f"{'met' if click <= TARGET_RATIO * bound else 'NOT met'})"
        )
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
