"""Render a mode shape of the simulated rig off-screen with the PyVista plugin's ``plotter.sldv``.

The "mode shape" is the simulated cantilever plate's known operational
deflection shape near its first bending frequency (complex velocity at every
measurement point, mm/s), drawn as arrows on the plate for the real part at
phase 0, with the three head placements in the overview inset; then one cycle
of it as a 12-frame GIF. No display is needed. Writes mode_shape.png and
mode_shape.gif into the current folder and prints their paths.

Needs the plugin: pip install 'sldv[pyvista]' (``plotter.sldv`` comes from
pyvista's ``pyvista.plotter_components`` entry point: no import needed).
Run: python examples/render_mode_shape.py
"""

import os
import sys
from pathlib import Path

from sldv_core import SimulatedRig

try:
    import pyvista as pv
except ImportError as exc:
    sys.exit(f"render_mode_shape: PyVista is not importable ({exc}); pip install 'sldv[pyvista]'")

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")  # no X: straight to EGL

rig = SimulatedRig.default(seed=0, n_points=200)
velocity = rig.velocity(rig.measurement_points)  # (n, 3) complex, mm/s: the known truth, no measurement noise

plotter = pv.Plotter(off_screen=True, window_size=(1280, 800))
plotter.set_background("white")
plotter.sldv.add_structure(rig.mesh)
plotter.sldv.add_ods(velocity, rig.measurement_points, phase_deg=0.0)
plotter.sldv.add_overview(rig.heads, labels=["head 1", "head 2", "head 3"])
plotter.add_text(
    f"simulated cantilever plate: mode shape at {rig.frequency_hz:g} Hz (real part, phase 0 deg)",
    position="upper_edge",
    font_size=11,
    color="black",
)
plotter.sldv.view_isometric(rig.heads)
print(plotter.sldv.screenshot(Path.cwd() / "mode_shape.png"))
print(plotter.sldv.animate_ods(Path.cwd() / "mode_shape.gif", frames=12, progress=False))
plotter.close()
