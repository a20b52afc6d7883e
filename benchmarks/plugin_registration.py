"""Interactive registration speed: a click to the redrawn pose on a 50 000-triangle mesh (target < 100 ms).

The simulated rig's plate and clamp, re-meshed finely (about 50 000 triangles),
in an off-screen 1280 x 800 plotter. Each click is a real left-button press
and release through the VTK interactor at a target's display position; the
time runs from the press to the end of the render that shows the new pose
(pick, ml pose, head, lines of sight, labels, status line). Clicks 4 to 7
have a pose to compute.

Run: .venv/bin/python benchmarks/plugin_registration.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import pyvista as pv  # noqa: E402
from vtkmodules.vtkRenderingCore import vtkCoordinate  # noqa: E402

from sldv_core import SimulatedRig  # noqa: E402
from sldv_core.sim import plate_mesh  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="registrations (7 clicks each)")
    args = ap.parse_args()
    rig = SimulatedRig.default(seed=0, n_points=20)
    mesh = plate_mesh(nx=155, ny=80)  # the rig's plate and clamp, finely meshed
    targets = rig.register(0)
    with_pose, without = [], []
    for _ in range(args.repeats):
        p = pv.Plotter(off_screen=True, window_size=(1280, 800))
        p.sldv.add_structure(mesh)
        lo, hi = mesh.bounds()
        c = (lo + hi) / 2
        p.camera_position = [(c[0], c[1], 3000.0), tuple(c), (0, 1, 0)]
        p.camera.parallel_projection = True
        p.camera.parallel_scale = 0.6 * (hi[1] - lo[1])
        p.render()
        reg = p.sldv.register(rig.scanner, inputs=targets.inputs, names=targets.names, input_sigma=rig.input_sigma)
        coord = vtkCoordinate()
        coord.SetCoordinateSystemToWorld()
        iren = p.iren.interactor
        for k, point in enumerate(targets.points):
            coord.SetValue(*point)
            x, y = (int(round(v)) for v in coord.GetComputedDoubleDisplayValue(p.renderer))
            t0 = time.perf_counter()
            iren.SetEventInformation(x, y, 0, 0)
            iren.InvokeEvent("LeftButtonPressEvent")
            iren.InvokeEvent("LeftButtonReleaseEvent")  # pick, pose, redraw and render happen here
            dt = 1e3 * (time.perf_counter() - t0)
            (with_pose if k >= 3 else without).append(dt)
        assert reg.result is not None and len(reg) == len(targets)
        p.close()
    print(
        f"mesh: {mesh.n_faces} triangles; window 1280 x 800 off-screen; {args.repeats} registrations of "
        f"{len(targets)} clicks"
    )
    print(f"{'click':<32}{'median ms':>10}{'p90 ms':>10}{'max ms':>10}{'n':>5}")
    for label, xs in (("to redrawn pose (targets 4..7)", with_pose), ("pick only (targets 1..3)", without)):
        xs = sorted(xs)
        print(
            f"{label:<32}{statistics.median(xs):>10.1f}{xs[int(0.9 * (len(xs) - 1))]:>10.1f}{xs[-1]:>10.1f}{len(xs):>5}"
        )


if __name__ == "__main__":
    main()
