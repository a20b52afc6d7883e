"""Image regression (pytest-pyvista) of a few fixed small views; the cache is tests/sldv_pyvista/image_cache/.

Regenerate after an intended change of the pictures with
``pytest tests/sldv_pyvista/test_image_regression.py --reset_image_cache``.
"""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
pytest.importorskip("pytest_pyvista")

from scipy.spatial.transform import Rotation  # noqa: E402

from sldv_core import Pose  # noqa: E402
from sldv_core.sim import look_at_pose, plate_mesh  # noqa: E402

SIZE = (240, 180)


def _plotter():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    return p


def test_ods_arrows_on_a_plate(verify_image_cache):
    p = _plotter()
    p.sldv.add_structure(plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=4, ny=2, clamp_mm=None))
    x, y = np.meshgrid(np.linspace(20, 180, 5), np.linspace(20, 80, 3), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel(), np.full(x.size, 0.0)]
    p.sldv.add_ods(np.c_[np.zeros((15, 2)), pts[:, 0] / 10.0], pts, scalar_bar=False)
    p.camera_position = [(100, -400, 250), (100, 50, 0), (0, 0, 1)]
    p.show()


def test_head_glyph_with_its_ellipsoid(verify_image_cache):
    p = _plotter()
    cov = np.diag([1e-6, 1e-6, 1e-6, 400.0, 100.0, 25.0])  # 95 %: 56 x 28 x 14 mm semi-axes
    p.sldv.add_heads(
        [Pose(Rotation.from_euler("z", 30, degrees=True), [0.0, 0.0, 0.0], cov)],
        size_mm=40.0,
        labels=False,
        legend=False,
    )
    p.camera_position = [(150, -200, 150), (0, 0, 0), (0, 0, 1)]
    p.show()


def test_lines_of_sight_visible_hidden_grazing(verify_image_cache):
    p = _plotter()
    p.sldv.add_structure(plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=2, ny=1, clamp_mm=None))
    head = look_at_pose([100.0, -300.0, 300.0], [100.0, 50.0, 0.0])
    pts = np.array([[30.0, 30.0, 2.0], [100.0, 70.0, 2.0], [170.0, 30.0, 2.0]])
    p.sldv.add_lines_of_sight(head, pts, visible=[True, False, True], incidence_deg=[20.0, 20.0, 85.0])
    p.camera_position = [(100, -450, 380), (100, -80, 120), (0, 0, 1)]
    p.show()
