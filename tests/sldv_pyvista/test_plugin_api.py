"""The plugin through pyvista's own entry points: mesh.sldv, plotter.sldv, pv.read; pictures judged by pixels."""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from pvhelpers import coloured, project, redrawn, rgb  # noqa: E402

from sldv_core import Campaign, InputError, fuse  # noqa: E402
from sldv_core.sim import look_at_pose, plate_mesh  # noqa: E402

SIZE = (400, 300)


# ------------------------------------------------------------------ entry points, from the installed package
def test_entry_points_are_registered_with_pyvista():
    acc = {(r.name, r.target.__name__) for r in pv.registered_accessors()}
    assert {("sldv", "PolyData"), ("sldv", "UnstructuredGrid")} <= acc
    comps = {r.name: r for r in pv.registered_plotter_components()}
    assert "sldv" in comps and comps["sldv"].component.__module__ == "sldv_pyvista.plotter"
    readers = {r.extension: r.source for r in pv.registered_readers()}
    assert readers[".sldv"] == "sldv_pyvista.readers:CampaignReader"
    assert readers[".unv"] == readers[".uff"] == "sldv_pyvista.readers:UniversalFileReader"


def test_pv_read_of_a_campaign_gives_the_multiblock(demo_campaign_path):
    mb = pv.read(demo_campaign_path)
    assert isinstance(mb, pv.MultiBlock)
    assert mb.keys() == ["structure", "points", "heads", "lines_of_sight"]
    camp = Campaign.load(demo_campaign_path)
    assert mb["structure"].n_cells == camp.mesh.n_faces
    pts = mb["points"]
    np.testing.assert_array_equal(pts.points, camp.points)
    assert pts["fused"].sum() > 30 and pts["magnitude"][pts["fused"] == 1].min() > 0
    assert list(mb["heads"].keys()) == list(camp.placements)
    assert mb.field_data["fusion_note"][0] == "fused"


def test_pv_read_of_a_campaign_that_cannot_be_fused(tmp_path):
    path = tmp_path / "empty.sldv"
    Campaign.create(path, point_ids=["1", "2"], points=[[0, 0, 0], [10, 0, 0]]).close()
    mb = pv.read(path)
    assert "velocity_real" not in mb["points"].point_data
    assert "fusion needs at least 3 placements; the campaign has 0" in mb.field_data["fusion_note"][0]


def test_pv_read_streams_the_file_and_gives_what_loading_gave(demo_campaign_path):
    # The reader opens the file (the fusion streams from it) instead of loading every measurement.
    from sldv_vtk import campaign_fusion, campaign_multiblock

    loaded = Campaign.load(demo_campaign_path)
    want = pv.wrap(campaign_multiblock(loaded, fusion=campaign_fusion(loaded), line=0))
    got = pv.read(demo_campaign_path)
    for name in want["points"].point_data:
        np.testing.assert_array_equal(got["points"].point_data[name], want["points"].point_data[name], err_msg=name)
    for pid in loaded.placements:
        np.testing.assert_array_equal(got["lines_of_sight"][pid].points, want["lines_of_sight"][pid].points)


def test_pv_read_of_a_format_1_file_loads_it_and_of_garbage_says_so(tmp_path):
    data = Path(__file__).resolve().parents[1] / "data"
    mb = pv.read(data / "campaign_v1.sldv")  # version 1 can only be loaded: the reader does
    assert mb["points"].n_points == len(Campaign.load(data / "campaign_v1.sldv").points)
    bad = tmp_path / "bad.sldv"
    bad.write_bytes(b"not a campaign at all" * 50)
    from sldv_core import FileFormatError

    with pytest.raises(FileFormatError, match=r"bad.sldv: not an sldv campaign file \(not an SQLite database"):
        pv.read(bad)


# ------------------------------------------------------------------ the accessor
def test_accessor_to_core_and_errors():
    grid = pv.ImageData(dimensions=(3, 3, 3)).cast_to_unstructured_grid()
    m = grid.sldv.to_core()  # 8 voxels: the outer surface only, 6 faces x 4 quads x 2 triangles
    assert m.n_faces == 48 and m.face_areas().sum() == pytest.approx(24.0)
    with pytest.raises(InputError, match="the data set has no faces"):
        pv.PolyData(np.random.default_rng(0).normal(size=(5, 3))).sldv.to_core()


def test_accessor_attach_and_warp_on_the_demo(demo_campaign_path):
    camp = Campaign.load(demo_campaign_path)
    mesh = pv.read(demo_campaign_path)["structure"]
    cloud = mesh.sldv.attach(camp)
    assert cloud.n_points == len(camp.points) and "uncertainty_95" in cloud.point_data
    assert mesh.point_data["ods_real"].shape == (mesh.n_points, 3)
    warped = mesh.sldv.warp_ods(0.0, scale=2.0)
    np.testing.assert_allclose(warped.points - mesh.points, 2.0 * mesh.point_data["ods_real"])
    quarter = mesh.sldv.warp_ods(90.0, scale=2.0)
    np.testing.assert_allclose(quarter.points - mesh.points, -2.0 * mesh.point_data["ods_imag"], atol=1e-9)
    with pytest.raises(InputError, match="no ODS on this mesh"):
        pv.Plane().sldv.warp_ods(0)
    with pytest.raises(InputError, match="attach takes a FusionResult or a Campaign; got str"):
        mesh.sldv.attach("run.sldv")


# ------------------------------------------------------------------ plotter.sldv pictures
@pytest.fixture()
def plotter():
    p = pv.Plotter(off_screen=True, window_size=SIZE)
    p.set_background("white")
    yield p
    p.close()


def _plate():
    return plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=8, ny=4, clamp_mm=None)


def _flat_view(p, centre=(100, 50, 0), distance=800.0):
    p.camera_position = [(centre[0], centre[1], centre[2] + distance), centre, (0, 1, 0)]
    p.camera.parallel_projection = True
    p.camera.parallel_scale = 130.0


def test_heads_and_lines_appear_at_their_projected_positions(plotter):
    plate = _plate()
    plotter.sldv.add_structure(plate, color="white")
    head = look_at_pose([100.0, 50.0, 600.0], [100.0, 50.0, 0.0])
    pts = np.array([[20.0, 20.0, 2.0], [180.0, 80.0, 2.0]])
    counts = plotter.sldv.add_lines_of_sight(head, pts, visible=[True, False])
    assert counts == {"visible": 1, "hidden": 1, "grazing": 0}
    _flat_view(plotter)
    img = rgb(plotter)
    # The hidden line (red) runs from the head's projection to (180, 80); the visible one is grey.
    mid_hidden = project(plotter, (np.array([100.0, 50.0, 600.0]) * 0.5 + pts[1] * 0.5))[0]
    x, y = np.round(mid_hidden).astype(int)
    win = img[y - 3 : y + 4, x - 3 : x + 4]
    assert ((win[..., 0] > 180) & (win[..., 1] < 80)).any()
    mid_vis = project(plotter, (np.array([100.0, 50.0, 600.0]) * 0.5 + pts[0] * 0.5))[0]
    x, y = np.round(mid_vis).astype(int)
    win = img[y - 3 : y + 4, x - 3 : x + 4]
    assert (win.max(axis=-1) < 200).any() and not coloured(win).any()


def test_head_axes_and_ellipsoid_are_drawn(plotter):
    cov = np.diag([1e-6] * 3 + [4.0, 4.0, 4.0])
    from scipy.spatial.transform import Rotation

    from sldv_core import Pose

    head = Pose(Rotation.identity(), [0.0, 0.0, 0.0], cov)
    info = plotter.sldv.add_heads([head], size_mm=50.0)
    assert info["labels"] == ["H1"] and info["exaggeration"] >= 1
    plotter.camera_position = [(0, 0, 500), (0, 0, 0), (0, 1, 0)]
    plotter.camera.parallel_projection = True
    plotter.camera.parallel_scale = 70.0
    img = rgb(plotter)
    # x axis (red) toward +x, y axis (green) toward +y, seen down the z axis.
    x, y = np.round(project(plotter, [40.0, 0, 0])[0]).astype(int)
    assert ((img[y - 3 : y + 4, x - 3 : x + 4, 0] > 150) & (img[y - 3 : y + 4, x - 3 : x + 4, 1] < 90)).any()
    x, y = np.round(project(plotter, [0, 40.0, 0])[0]).astype(int)
    assert ((img[y - 3 : y + 4, x - 3 : x + 4, 1] > 100) & (img[y - 3 : y + 4, x - 3 : x + 4, 0] < 90)).any()
    legend = [a for n, a in plotter.actors.items() if n.endswith("legend")]
    assert legend and f"x {info['exaggeration']:g}" in legend[0].GetText(1)  # lower right


def test_ods_arrows_coloured_and_not_fused_marked(plotter):
    plate = _plate()
    plotter.sldv.add_structure(plate)
    e = np.tile(np.eye(3), (3, 1, 1))
    v_los = np.array([[0, 0, 5.0], [0, 0, 10.0], [np.nan, 0, 1.0]])
    res = fuse(e, v_los)
    pts = np.array([[50.0, 50.0, 2.0], [150.0, 50.0, 2.0], [100.0, 20.0, 2.0]])
    info = plotter.sldv.add_ods(res, pts)
    assert info["n_drawn"] == 2 and info["n_not_fused"] == 1
    plotter.camera_position = [(100, -600, 200), (100, 50, 0), (0, 0, 1)]
    img = rgb(plotter)
    # The 10 mm/s arrow at x=150 is yellow (top of viridis), its tip 20 % of the plate diagonal up.
    tip = project(plotter, pts[1] + [0, 0, 0.2 * plotter.sldv.size_mm * 0.85])[0]
    x, y = np.round(tip).astype(int)
    win = img[y - 4 : y + 5, x - 4 : x + 5]
    assert ((win[..., 0] > 140) & (win[..., 1] > 130) & (win[..., 2] < 80)).sum() >= 3  # yellow
    x, y = np.round(project(plotter, pts[0] + [0, 0, 0.1 * plotter.sldv.size_mm * 0.85])[0]).astype(int)
    win = img[y - 5 : y + 6, x - 5 : x + 6]
    assert ((win[..., 1] > 90) & (win[..., 2] > 90) & (win[..., 0] < 80)).any()  # 5 mm/s: teal
    x, y = np.round(project(plotter, pts[2])[0]).astype(int)
    assert (img[y - 2 : y + 3, x - 2 : x + 3].sum(axis=-1) < 100).any()  # the black not-fused marker
    assert coloured(img).sum() > 100


def test_targets_labelled_and_outlier_in_warning_colour(plotter):
    from sldv_core import PoseOptions, SimulatedRig, estimate_pose

    rig = SimulatedRig.default(seed=1, n_points=20)
    t = rig.register(0)
    inputs = t.inputs.copy()
    inputs[2] += 0.05  # 25x the input noise: an outlier
    res = estimate_pose(rig.scanner, t.points, inputs, names=t.names, options=PoseOptions(input_sigma=rig.input_sigma))
    assert res.outlier[2]
    plotter.sldv.add_structure(rig.mesh)
    info = plotter.sldv.add_targets(res, targets=t)
    assert info["outliers"] == [t.names[2]]
    plotter.sldv.view_isometric()
    img = rgb(plotter)
    red = (img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)
    assert red.sum() > 20
    x, y = np.round(project(plotter, t.points[2])[0]).astype(int)
    assert red[max(0, y - 8) : y + 9, max(0, x - 8) : x + 9].any()  # the warning marker sits on target 3


def test_an_outlier_that_goes_away_takes_its_marker_with_it(plotter):
    # Redrawing the targets of a fit with no outlier left once removed only the outlier's label: its red
    # marker stayed on the target, as if it were still an outlier.
    from sldv_core import PoseOptions, SimulatedRig, estimate_pose

    rig = SimulatedRig.default(seed=1, n_points=20)
    t = rig.register(0)
    bad = t.inputs.copy()
    bad[2] += 0.05  # 25x the input noise: an outlier
    options = PoseOptions(input_sigma=rig.input_sigma)
    with_outlier = estimate_pose(rig.scanner, t.points, bad, names=t.names, options=options)
    clean = estimate_pose(rig.scanner, t.points, t.inputs, names=t.names, options=options)
    assert with_outlier.outlier[2] and not clean.outlier.any()
    plotter.sldv.add_structure(rig.mesh)
    plotter.sldv.add_targets(with_outlier, targets=t)
    plotter.sldv.view_isometric()
    img = rgb(plotter)
    red = (img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)
    assert red.sum() > 20  # drawn: the test can see the marker
    assert plotter.sldv.add_targets(clean, targets=t)["outliers"] == []
    assert not [n for n in plotter.actors if "outlier" in n]
    plotter.render()  # screenshot() reads the last frame back; it does not draw one
    img = rgb(plotter)
    assert ((img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)).sum() == 0


def test_bad_inputs_give_sldv_errors(plotter):
    with pytest.raises(InputError, match="add_structure takes a TriangleMesh"):
        plotter.sldv.add_structure("plate.stl")
    with pytest.raises(InputError, match="no point was fused"):
        res = fuse(np.tile(np.eye(3), (1, 1, 1)), [[np.nan, 1.0, 1.0]])
        plotter.sldv.add_ods(res, [[0, 0, 0]])
    with pytest.raises(InputError, match="no ODS drawn"):
        plotter.sldv.animate_ods("x.gif")
    with pytest.raises(InputError, match="style must be 'arrows' or 'surface'"):
        plotter.sldv.add_ods(np.ones((1, 3)), [[0, 0, 0]], style="contour")


def test_animation_gif_has_the_frames_and_they_differ(plotter, tmp_path):
    import imageio.v3 as iio

    plotter.sldv.add_structure(_plate())
    pts = np.array([[50.0, 50.0, 2.0], [150.0, 50.0, 2.0]])
    plotter.sldv.add_ods(np.array([[0, 0, 10.0], [0, 0, 10j]]), pts)
    plotter.sldv.view_isometric()
    seen = []
    arrows, source = plotter.actors["sldv ods arrows"], plotter.sldv.ods["arrow_source"]
    drawn = source.GetMTime()
    out = plotter.sldv.animate_ods(tmp_path / "ods.gif", frames=8, progress=lambda k, n: seen.append((k, n)))
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 8 and seen[-1] == (8, 8)
    diffs = [np.abs(frames[k].astype(int) - frames[k + 1].astype(int)).sum() for k in range(7)]
    assert min(diffs) > 0
    assert plotter.actors["sldv ods arrows"] is arrows and source.GetMTime() == drawn  # phase steps only
    assert not list(tmp_path.glob(".ods.gif.*"))


# ------------------------------------------------------------------ the ODS as GPU-instanced glyphs
def _wavy_ods(p, *, phase_deg=0.0, velocity=None):
    """A plate with 15 arrows of a bending-and-twist motion, seen from the side."""
    p.sldv.add_structure(_plate())
    x, y = np.meshgrid(np.linspace(20, 180, 5), np.linspace(20, 80, 3), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel(), np.full(x.size, 2.0)]
    if velocity is None:
        velocity = np.c_[0.2 * pts[:, 1], np.zeros(15), pts[:, 0] / 10.0 * (1 + 0.5j)]
    info = p.sldv.add_ods(velocity, pts, phase_deg=phase_deg, scalar_bar=False)
    p.camera_position = [(100, -400, 250), (100, 50, 0), (0, 0, 1)]
    return pts, velocity, info


def _cpu_arrows(p, pts, velocity, info, phase_deg):
    """The same arrows as before the glyph mapper: built on the CPU (ods_arrows), drawn as one mesh."""
    from sldv_pyvista.scene import SCALAR_NAME, ods_arrows

    p.remove_actor("sldv ods arrows")
    arrows, _, _ = ods_arrows(pts, velocity, phase_deg=phase_deg, scale=info["scale"])
    p.add_mesh(arrows, scalars=SCALAR_NAME, cmap="viridis", clim=p.sldv.ods["clim"], show_scalar_bar=False, name="cpu")


@pytest.mark.parametrize("anti_aliasing", ["fxaa", "msaa", "none"])
def test_instanced_arrows_give_the_pictures_of_the_cpu_arrows(anti_aliasing):
    # Drawn on the GPU from one arrow, the points and the vectors: pixel for pixel the picture of the
    # arrow mesh that pyvista's glyph filter builds on the CPU, at two phases, with each anti-aliasing.
    pictures = {}
    for way in ("gpu", "cpu"):
        p = pv.Plotter(off_screen=True, window_size=SIZE)
        p.set_background("white")
        p.sldv.anti_aliasing = anti_aliasing
        pts, vel, info = _wavy_ods(p, phase_deg=30.0)
        if way == "cpu":
            _cpu_arrows(p, pts, vel, info, 30.0)
        first = redrawn(p)
        if way == "gpu":
            p.sldv.set_phase(120.0)
        else:
            _cpu_arrows(p, pts, vel, info, 120.0)
        pictures[way] = first, redrawn(p)
        p.close()
    for k in range(2):  # the same but for rounding of a colour (measured: 1 level on at most 2 values)
        diff = np.abs(pictures["gpu"][k] - pictures["cpu"][k])
        assert diff.max() <= 2 and (diff.max(axis=-1) > 0).mean() < 1e-3
    assert coloured(pictures["gpu"][0]).sum() > 200
    assert np.abs(pictures["gpu"][0] - pictures["gpu"][1]).sum() > 0  # the phase step drew something new


def test_a_phase_step_changes_only_the_vectors(plotter):
    from vtkmodules.vtkRenderingCore import vtkGlyph3DMapper

    from sldv_pyvista.ods_view import VECTORS

    pts, vel, _ = _wavy_ods(plotter)
    ods = plotter.sldv.ods
    mapper = plotter.actors["sldv ods arrows"].GetMapper()
    assert isinstance(mapper, vtkGlyph3DMapper) and mapper.GetSource(0) is ods["arrow_source"]
    before = redrawn(plotter)
    source, points = ods["arrow_source"], ods["mesh"].GetPoints()
    stamps = source.GetMTime(), points.GetMTime(), ods["mesh"].GetPointData().GetNumberOfArrays()
    vectors = ods["mesh"].GetPointData().GetArray(VECTORS)
    vectors_mtime, n_source = vectors.GetMTime(), source.n_points
    plotter.sldv.set_phase(90.0)
    assert (source.GetMTime(), points.GetMTime(), ods["mesh"].GetPointData().GetNumberOfArrays()) == stamps
    assert source.n_points == n_source and ods["mesh"].GetPoints() is points
    assert ods["mesh"].GetPointData().GetArray(VECTORS) is vectors and vectors.GetMTime() > vectors_mtime
    np.testing.assert_allclose(ods["mesh"][VECTORS], (vel * 1j).real, atol=1e-12)  # Re(v exp(i 90 deg)) = -Im(v)
    after = redrawn(plotter)
    assert np.abs(after - before).sum() > 1000  # a phase step changes the pixels


def test_a_not_fused_point_draws_no_arrow(plotter):
    pts, full, _ = _wavy_ods(plotter)
    all_fused = redrawn(plotter)
    vel = full.copy()
    vel[14] = np.nan  # the longest arrow (x = 180, y = 80): not fused
    plotter.clear_actors()
    _, _, info = _wavy_ods(plotter, velocity=vel)
    assert info["n_drawn"] == 14 and plotter.sldv.ods["mesh"].n_points == 14
    plotter.remove_actor("sldv ods not fused")  # its black dot is not an arrow
    img = redrawn(plotter)
    on_it = pts[14] + 0.7 * full[14].real * info["scale"]  # where its shaft meets its head
    x, y = np.round(project(plotter, on_it)[0]).astype(int)
    assert coloured(all_fused[y - 3 : y + 4, x - 3 : x + 4]).sum() > 10  # there was an arrow
    assert coloured(img[y - 3 : y + 4, x - 3 : x + 4]).sum() == 0  # and now there is none
    assert coloured(img).sum() > 500  # the other 14 are drawn


def test_anti_aliasing_is_fxaa_by_default_and_can_change(plotter):
    assert plotter.sldv.anti_aliasing == "fxaa"
    assert plotter.render_window.GetMultiSamples() == 0 and plotter.renderer.GetUseFXAA()
    plotter.sldv.anti_aliasing = "msaa"
    assert plotter.render_window.GetMultiSamples() == 4 and not plotter.renderer.GetUseFXAA()
    plotter.sldv.anti_aliasing = "none"
    assert plotter.sldv.anti_aliasing == "none"
    with pytest.raises(InputError, match="anti_aliasing must be one of fxaa, msaa, none; got 'ssaa'"):
        plotter.sldv.anti_aliasing = "ssaa"


def test_warped_surface_style(plotter, demo_campaign_path):
    camp = Campaign.load(demo_campaign_path)
    plotter.sldv.add_structure(camp)
    info = plotter.sldv.add_ods(camp, style="surface")
    assert info["style"] == "surface"
    surf = plotter.sldv.ods["mesh"]
    moved = np.linalg.norm(surf.points - plotter.sldv.structure.points, axis=1)
    assert moved.max() > 1.0
    plotter.sldv.set_phase(90.0)
    moved90 = np.linalg.norm(surf.points - plotter.sldv.structure.points, axis=1)
    assert not np.allclose(moved, moved90)
    plotter.sldv.view_isometric(camp)
    assert coloured(rgb(plotter)).sum() > 2000


# ------------------------------------------------------------------ UFF geometry through pv.read
UFF = Path(__file__).resolve().parents[1] / "data" / "uff"


@pytest.mark.parametrize(
    "name", ["oros_modal_cylinder_15_2412.uff", "beam_2411_2412_groups.uff", "testlab_wireframe_15_82.uff"]
)
def test_pv_read_of_uff_gives_the_core_geometry(name):
    pytest.importorskip("pyuff")
    from sldv_core import read_geometry

    g = read_geometry(UFF / name)
    poly = pv.read(UFF / name)
    assert isinstance(poly, pv.PolyData)
    np.testing.assert_array_equal(poly.points, g.nodes)
    np.testing.assert_array_equal(poly.point_data["node_id"], g.node_ids)
    assert poly.n_faces == g.n_triangles and poly.n_lines == g.n_lines
    if g.n_triangles:
        np.testing.assert_array_equal(poly.regular_faces, g.mesh.faces)
        assert poly.sldv.to_core().n_faces == g.n_triangles
    else:  # a wireframe: no faces to make a structure of
        with pytest.raises(InputError, match="no faces"):
            poly.sldv.to_core()


def test_animation_mp4_through_imageio_ffmpeg(plotter, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v3 as iio

    plotter.sldv.add_structure(_plate())
    pts = np.array([[50.0, 50.0, 2.0], [150.0, 50.0, 2.0]])
    plotter.sldv.add_ods(np.array([[0, 0, 10.0], [0, 0, 10j]]), pts)
    plotter.sldv.view_isometric()
    out = plotter.sldv.animate_ods(tmp_path / "ods.mp4", frames=10, fps=10, progress=False)
    frames = iio.imread(out, index=None, plugin="pyav") if _has_pyav() else iio.imread(out, index=None)
    assert frames.shape[0] == 10
    assert np.abs(frames[0].astype(int) - frames[5].astype(int)).sum() > 0
    with pytest.raises(InputError, match="animate_ods writes .gif or .mp4; got ods.avi"):
        plotter.sldv.animate_ods(tmp_path / "ods.avi")


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def test_pv_read_refuses_a_misspelt_argument(tmp_path):
    # the readers take only their own keywords: a misspelt one is named, not silently dropped
    from sldv_core.demo import run_demo

    run_demo(tmp_path, n_points=12, picture=False)
    with pytest.raises(TypeError, match="phase"):
        pv.read(tmp_path / "campaign.sldv", phase=90.0)  # the keyword is phase_deg
    mb = pv.read(tmp_path / "campaign.sldv", phase_deg=90.0, line=0)
    assert mb["points"].n_points == 12
