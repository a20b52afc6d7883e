"""plotter.sldv.add_plan: heads where they will stand, lines of sight, points by predicted 1-sigma; judged by pixels."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

sys.path.insert(0, str(Path(__file__).parent))
from pvhelpers import coloured, project, rgb  # noqa: E402

from sldv_core import InputError, SimulatedRig, plan_placements  # noqa: E402
from sldv_core.sim import plate_mesh  # noqa: E402

SIZE = (480, 360)
VIRIDIS_LOW = np.array([68, 1, 84])
VIRIDIS_HIGH = np.array([253, 231, 37])


@pytest.fixture(scope="module")
def demo_plan():
    # The demo's heads on the demo's plate: the clamp hides the row next to it from one head (not covered).
    rig = SimulatedRig.default(seed=0)
    return plan_placements(
        plate_mesh(nx=6, ny=4), rig.measurement_points, rig.normals, existing=rig.heads, targets=rig.targets
    )


@pytest.fixture
def plotter():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    yield p
    p.close()


def _near(img, xy, colour, tol=60, r=3):
    x, y = np.round(xy).astype(int)
    win = img[y - r : y + r + 1, x - r : x + r + 1].reshape(-1, 3)
    return (np.abs(win - colour).max(axis=1) < tol).any()


def test_points_coloured_by_predicted_sigma_and_uncovered_black(plotter, demo_plan):
    info = plotter.sldv.add_plan(demo_plan, lines=False, scalar_bar=False)
    assert info["heads"] == ["E1", "E2", "E3"]
    assert info["covered"] + info["not_covered"] == 150 and info["not_covered"] > 0
    lo, hi = info["sigma_range"]
    assert lo == pytest.approx(np.nanmin(demo_plan.sigma_mm_s)) and hi > lo
    plotter.camera_position = [(150.0, 100.0, 900.0), (150.0, 100.0, 0.0), (0, 1, 0)]
    plotter.camera.parallel_projection = True
    plotter.camera.parallel_scale = 130.0
    img = rgb(plotter)
    s = demo_plan.sigma_mm_s
    i_lo, i_hi = int(np.nanargmin(s)), int(np.nanargmax(s))
    assert _near(img, project(plotter, demo_plan.points[i_lo])[0], VIRIDIS_LOW)
    assert _near(img, project(plotter, demo_plan.points[i_hi])[0], VIRIDIS_HIGH)
    lost = np.flatnonzero(~demo_plan.covered)[0]
    assert _near(img, project(plotter, demo_plan.points[lost])[0], np.zeros(3), tol=40)
    assert not _near(img, project(plotter, demo_plan.points[lost])[0], VIRIDIS_LOW, tol=30, r=1)


def test_heads_stand_where_planned_with_their_lines_of_sight(plotter, demo_plan):
    plotter.sldv.add_plan(demo_plan, scalar_bar=False)
    plotter.camera_position = [(150.0, 100.0, 5000.0), (150.0, 100.0, 0.0), (0, 1, 0)]
    plotter.camera.parallel_projection = True
    plotter.camera.parallel_scale = 1500.0
    img = rgb(plotter)
    for h in demo_plan.heads:
        # The head's glyph (dark box, red/green/blue axes) where the plan puts the tripod.
        x, y = np.round(project(plotter, h.position_mm)[0]).astype(int)
        win = img[y - 4 : y + 5, x - 4 : x + 5]
        assert (win.max(axis=-1) < 120).any() or coloured(win).any()
    # The lines from a head to its points fan out: grey pixels between the head and the plate.
    for k, h in enumerate(demo_plan.heads):
        target = demo_plan.points[np.flatnonzero(demo_plan.seen[:, k])[0]]
        a, b = project(plotter, h.position_mm)[0], project(plotter, target)[0]
        x, y = np.round(0.5 * (a + b)).astype(int)
        win = img[y - 3 : y + 4, x - 3 : x + 4]
        assert (win.max(axis=-1) < 230).any() and not coloured(win).any()
    # Without lines, the same places are empty (white).
    plotter.clear()
    plotter.sldv.add_plan(demo_plan, lines=False, scalar_bar=False)
    img = rgb(plotter)
    a, b = project(plotter, demo_plan.heads[0].position_mm)[0], project(plotter, demo_plan.points[0])[0]
    x, y = np.round(0.5 * (a + b)).astype(int)
    assert (img[y - 3 : y + 4, x - 3 : x + 4] > 245).all()


def test_add_plan_rejects_other_things(plotter):
    with pytest.raises(InputError, match=r"add_plan takes a PlacementPlan \(sldv_core.plan_placements\); got dict"):
        plotter.sldv.add_plan({"heads": []})
