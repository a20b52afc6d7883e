"""Render a mode shape of the simulated rig off-screen with the PyVista plugin.

The "mode shape" is the simulated cantilever plate's known operational
deflection shape near its first bending frequency (complex velocity at every
measurement point, mm/s), drawn as arrows on the plate for the real part at
phase 0, with the three head placements in the overview inset. No display is
needed. Writes mode_shape.png into the current folder and prints its path.

Needs the plugin: pip install 'sldv[pyvista]'.
Run: python examples/render_mode_shape.py
"""

import sys
from pathlib import Path

from sldv_core import SimulatedRig

try:
    from sldv_pyvista import render_ods
except ImportError as exc:
    sys.exit(f"render_mode_shape: the PyVista plugin is not importable ({exc}); pip install 'sldv[pyvista]'")

rig = SimulatedRig.default(seed=0, n_points=200)
velocity = rig.velocity(rig.measurement_points)  # (n, 3) complex, mm/s: the known truth, no measurement noise
path = render_ods(Path.cwd() / "mode_shape.png", mesh=rig.mesh, points=rig.measurement_points, velocity=velocity,
                  frequency_hz=rig.frequency_hz, heads=rig.heads, head_labels=["head 1", "head 2", "head 3"],
                  phase_deg=0.0, title=f"simulated cantilever plate: mode shape at {rig.frequency_hz:g} Hz "
                                       "(real part, phase 0 deg)")
print(path)
