"""SceneOptions: checked when made, frozen, and each drawing choice reaching the picture of show_campaign."""

from __future__ import annotations

import dataclasses

import pytest

pv = pytest.importorskip("pyvista")

from sldv_core import InputError  # noqa: E402
from sldv_pyvista.campaign_scene import SceneOptions, load_fused, show_campaign  # noqa: E402


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(style="wire"), "SceneOptions.style must be 'arrows' or 'surface'; got 'wire'"),
        (dict(heads="inset"), "SceneOptions.heads must be 'overview', 'scene' or 'none'; got 'inset'"),
        (dict(heads=None), "SceneOptions.heads must be 'overview', 'scene' or 'none'; got None"),
        (dict(title="yes"), "SceneOptions.title must be True or False; got 'yes'"),
        (dict(scale=0), "SceneOptions.scale must be a finite number > 0 (mm per mm/s) or None; got 0"),
        (dict(scale=float("nan")), "SceneOptions.scale must be a finite number > 0 (mm per mm/s) or None; got nan"),
        (dict(scale="2"), "SceneOptions.scale must be a finite number > 0 (mm per mm/s) or None; got '2'"),
        (dict(scale=True), "SceneOptions.scale must be a finite number > 0 (mm per mm/s) or None; got True"),
    ],
)
def test_bad_values_are_named(kwargs, message):
    with pytest.raises(InputError) as exc:
        SceneOptions(**kwargs)
    assert str(exc.value) == message


def test_frozen_and_normalised():
    opt = SceneOptions(scale=2)
    assert (opt.style, opt.heads, opt.title, opt.scale) == ("arrows", "overview", True, 2.0)
    assert type(opt.scale) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.style = "surface"
    with pytest.raises(InputError, match=r"^SceneOptions.style must be"):
        dataclasses.replace(opt, style="dots")


@pytest.fixture()
def scene(demo_campaign_path):
    campaign, fusion, freq = load_fused(demo_campaign_path)
    plotters = []

    def draw(**kw):
        p = pv.Plotter(off_screen=True, window_size=(480, 360))
        plotters.append(p)
        return p, show_campaign(p, campaign, fusion, frequency_hz=freq[0], **kw)

    yield draw
    for p in plotters:
        p.close()


def test_the_options_reach_the_picture(scene):
    def renderers(p):
        return p.ren_win.GetRenderers().GetNumberOfItems()

    p, info = scene(options=SceneOptions(style="surface", heads="none", title=False, scale=3.0))
    assert info["style"] == "surface" and info["scale"] == 3.0
    assert "sldv title" not in p.actors
    plain = renderers(p)
    p, info = scene()  # the defaults: arrows, the rig in an overview inset (one more renderer), a title
    assert info["style"] == "arrows" and info["scale"] != 3.0 and "sldv title" in p.actors
    assert renderers(p) == plain + 1
    p, _ = scene(phase_deg=90.0, options=SceneOptions(heads="scene"))
    assert renderers(p) == plain  # the heads in the main view, no inset
    assert "at phase 90 deg" in p.actors["sldv title"].GetText(7)  # 7: the upper edge


def test_options_must_be_scene_options(scene):
    with pytest.raises(InputError, match=r"^options must be a SceneOptions; got dict$"):
        scene(options={"style": "surface"})


def test_docstring_examples():
    import doctest

    from sldv_pyvista import campaign_scene

    result = doctest.testmod(campaign_scene, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted >= 3
