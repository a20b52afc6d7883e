"""Image regression (pytest-pyvista) of a few fixed small views; the cache is tests/sldv_pyvista/image_cache/.

The cached pictures were drawn with pyvista's default 8x MSAA, before ``plotter.sldv`` chose FXAA
(docs/pyvista-plugin.md, "Anti-aliasing"), and before the arrows became GPU-instanced glyphs. They are
kept, and checked twice: drawn at 8x MSAA, each view must give its cached picture exactly (pixel for
pixel: the instanced arrows changed nothing); drawn with the default FXAA, the pictures differ from
the cache only along edges, so pytest-pyvista compares them with a stated tolerance (FXAA_ERROR)
instead of a regenerated cache.

Regenerate after an intended change of the pictures with
``pytest tests/sldv_pyvista/test_image_regression.py --reset_image_cache``.
"""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
pytest.importorskip("pytest_pyvista")

from pathlib import Path  # noqa: E402

from scipy.spatial.transform import Rotation  # noqa: E402

from sldv_core import Pose  # noqa: E402
from sldv_core.sim import look_at_pose, plate_mesh  # noqa: E402

SIZE = (240, 180)
CACHE = Path(__file__).parent / "image_cache"
#: Allowed error (vtkImageDifference's thresholded error, which pytest-pyvista reports) of the FXAA
#: pictures against the 8x MSAA cache: about 1.3 times what was measured (62, 16 and 60). For scale,
#: the arrows drawn at phase 40 degrees instead of 0 (23 % shorter) score 116, no arrows 156.
FXAA_ERROR = {"ods_arrows_on_a_plate": 80.0, "head_glyph_with_its_ellipsoid": 25.0, "lines_of_sight": 80.0}


def _plotter():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    return p


def ods_arrows_on_a_plate(p):
    p.sldv.add_structure(plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=4, ny=2, clamp_mm=None))
    x, y = np.meshgrid(np.linspace(20, 180, 5), np.linspace(20, 80, 3), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel(), np.full(x.size, 0.0)]
    p.sldv.add_ods(np.c_[np.zeros((15, 2)), pts[:, 0] / 10.0], pts, scalar_bar=False)
    p.camera_position = [(100, -400, 250), (100, 50, 0), (0, 0, 1)]


def head_glyph_with_its_ellipsoid(p):
    cov = np.diag([1e-6, 1e-6, 1e-6, 400.0, 100.0, 25.0])  # 95 %: 56 x 28 x 14 mm semi-axes
    p.sldv.add_heads(
        [Pose(Rotation.from_euler("z", 30, degrees=True), [0.0, 0.0, 0.0], cov)],
        size_mm=40.0,
        labels=False,
        legend=False,
    )
    p.camera_position = [(150, -200, 150), (0, 0, 0), (0, 0, 1)]


def lines_of_sight_visible_hidden_grazing(p):
    p.sldv.add_structure(plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=2, ny=1, clamp_mm=None))
    head = look_at_pose([100.0, -300.0, 300.0], [100.0, 50.0, 0.0])
    pts = np.array([[30.0, 30.0, 2.0], [100.0, 70.0, 2.0], [170.0, 30.0, 2.0]])
    p.sldv.add_lines_of_sight(head, pts, visible=[True, False, True], incidence_deg=[20.0, 20.0, 85.0])
    p.camera_position = [(100, -450, 380), (100, -80, 120), (0, 0, 1)]


VIEWS = [ods_arrows_on_a_plate, head_glyph_with_its_ellipsoid, lines_of_sight_visible_hidden_grazing]


def _fxaa(verify_image_cache, view) -> None:
    verify_image_cache.error_value = verify_image_cache.warning_value = FXAA_ERROR[
        view.__name__.removesuffix("_visible_hidden_grazing")
    ]
    p = _plotter()
    view(p)
    assert p.sldv.anti_aliasing == "fxaa"
    p.show()


def test_ods_arrows_on_a_plate(verify_image_cache):
    _fxaa(verify_image_cache, ods_arrows_on_a_plate)


def test_head_glyph_with_its_ellipsoid(verify_image_cache):
    _fxaa(verify_image_cache, head_glyph_with_its_ellipsoid)


def test_lines_of_sight_visible_hidden_grazing(verify_image_cache):
    _fxaa(verify_image_cache, lines_of_sight_visible_hidden_grazing)


@pytest.mark.parametrize("view", VIEWS, ids=lambda v: v.__name__)
def test_at_8x_msaa_each_view_gives_its_cached_picture_exactly(view):
    p = _plotter()
    p.sldv.anti_aliasing = "none"
    p.render_window.SetMultiSamples(8)  # what pyvista's theme drew the cache with
    view(p)
    img = p.screenshot(return_img=True)[:, :, :3]
    p.close()
    cached = pv.read(CACHE / f"{view.__name__}.png")
    want = np.asarray(cached.active_scalars).reshape(SIZE[1], SIZE[0], -1)[::-1, :, :3]
    np.testing.assert_array_equal(img, want)
