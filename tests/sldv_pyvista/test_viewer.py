"""The viewer of ``sldv view``: play, sliders, line selector, surface/arrows, toggles, hover; driven off-screen."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

sys.path.insert(0, str(Path(__file__).parent))
from pvhelpers import coloured, redrawn, rgb  # noqa: E402

from sldv_core import Campaign, InputError  # noqa: E402
from sldv_pyvista.viewer import HOVER_PIXELS, Viewer  # noqa: E402

SIZE = (640, 480)


@pytest.fixture()
def viewer(demo_campaign_path):
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    v = Viewer(p, Campaign.load(demo_campaign_path))
    yield v
    p.close()


def test_phase_scale_and_style(viewer):
    top0 = viewer.scene.ods_geometry().bounds[5]
    viewer.set_phase(180.0)  # the plate's bending motion reverses: arrows point down
    assert viewer.scene.ods_geometry().bounds[5] < top0 - 1.0
    viewer.set_phase(0.0)
    height0 = viewer.scene.ods_geometry().bounds[5] - viewer.scene.ods_geometry().bounds[4]
    viewer.set_scale(2.0)
    height2 = viewer.scene.ods_geometry().bounds[5] - viewer.scene.ods_geometry().bounds[4]
    assert height2 == pytest.approx(2 * height0, rel=0.05)  # arrows twice as long (out-of-plane motion)
    viewer.set_style(True)
    assert viewer.style == "surface" and "sldv ods surface" in viewer.plotter.actors
    assert "sldv ods arrows" not in viewer.plotter.actors
    assert coloured(rgb(viewer.plotter)).sum() > 3000
    with pytest.raises(InputError, match="the scale factor must be positive"):
        viewer.set_scale(0)
    with pytest.raises(InputError, match="line 3 does not exist: 1 lines"):
        viewer.set_line(3)


def test_heads_and_lines_toggle(viewer):
    before = coloured(rgb(viewer.plotter)).sum()
    assert viewer.show_lines(True) == len(viewer.placements)  # one line actor (visible state) per head
    assert viewer.show_heads(False) >= 3 * len(viewer.placements)  # glyph, ellipsoid, label per head
    assert not any(a.GetVisibility() for n, a in viewer.plotter.actors.items() if n.startswith("sldv head"))
    viewer.show_heads(True)
    assert all(a.GetVisibility() for n, a in viewer.plotter.actors.items() if n.startswith("sldv head"))
    assert before > 0


def test_play_advances_the_phase_on_timer_events(viewer):
    viewer.play(True)
    iren = viewer.plotter.iren.interactor
    for _ in range(3):
        iren.InvokeEvent("TimerEvent")
    assert viewer.phase_deg == pytest.approx(3 * viewer.step_deg)
    viewer.toggle_play()
    iren.InvokeEvent("TimerEvent")
    assert viewer.phase_deg == pytest.approx(3 * viewer.step_deg) and not viewer.playing
    # The space bar plays too.
    iren.SetKeySym("space")
    iren.InvokeEvent("KeyPressEvent")
    assert viewer.playing


def test_a_play_step_renders_the_same_scene_with_new_vectors(viewer):
    from sldv_pyvista.ods_view import VECTORS

    ods, actors = viewer.scene.ods, viewer.plotter.actors
    arrows, title = actors["sldv ods arrows"], actors["sldv title"]
    before = redrawn(viewer.plotter)
    stamps = ods["arrow_source"].GetMTime(), ods["mesh"].GetPoints().GetMTime()
    vectors = ods["mesh"].GetPointData().GetArray(VECTORS)
    changed = vectors.GetMTime()
    viewer.play(True)
    viewer.plotter.iren.interactor.InvokeEvent("TimerEvent")
    viewer.play(False)
    # No actor, arrow or point rebuilt: the vectors changed in place and the title's text was replaced.
    assert actors["sldv ods arrows"] is arrows and actors["sldv title"] is title
    assert (ods["arrow_source"].GetMTime(), ods["mesh"].GetPoints().GetMTime()) == stamps
    assert vectors.GetMTime() > changed
    assert "phase 10 deg" in title.get_text(title.UpperEdge)
    after = rgb(viewer.plotter)  # what the timer's own render drew
    assert np.abs(after - before).sum() > 1000


def test_hover_labels_the_point_under_the_mouse(viewer):
    k = 7
    xy = viewer._project(viewer.campaign.points[k : k + 1])[0]
    iren = viewer.plotter.iren.interactor
    iren.SetEventInformation(int(round(xy[0])), int(round(xy[1])), 0, 0)
    iren.InvokeEvent("MouseMoveEvent")
    pid = viewer.campaign.point_ids[k]
    assert viewer.hover_label.startswith(f"{pid}: |v| ") and viewer.hover_label.endswith(" mm/s")
    assert "sldv hover-labels" in viewer.plotter.actors
    iren.SetEventInformation(2, 2, 0, 0)  # a corner, far from every point
    iren.InvokeEvent("MouseMoveEvent")
    assert viewer.hover_label == "" and "sldv hover-labels" not in viewer.plotter.actors
    # The projection agrees with VTK's own world-to-display transform.
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    c = vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    c.SetValue(*viewer.campaign.points[k])
    np.testing.assert_allclose(c.GetComputedDoubleDisplayValue(viewer.plotter.renderer), xy, atol=0.51)
    assert HOVER_PIXELS >= 5


def test_widgets_are_in_the_window(viewer):
    assert len(viewer.plotter.widgets.button_widgets) == 4 and len(viewer.plotter.widgets.slider_widgets) == 2
    # The phase slider's callback redraws at its value.
    viewer.plotter.widgets.slider_widgets[1].GetRepresentation().SetValue(90.0)
    viewer.plotter.widgets.slider_widgets[1].InvokeEvent("InteractionEvent")
    assert viewer.phase_deg == pytest.approx(90.0)
