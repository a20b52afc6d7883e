"""The PyVista plugin: ODS pictures rendered off-screen, judged by their pixels; the demo's ods.png.

Needs pyvista (the .venv has it). ``sldv_pyvista`` lives in plugin/; it is
importable once the package is installed (``pip install -e .`` with the
setup.cfg lines of the plugin), and from plugin/ otherwise. The demo tests go
through the real ``sldv.renderers`` entry point and so need that install.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")

REPO = Path(__file__).resolve().parents[2]
try:
    import sldv_pyvista
except ImportError:  # not installed yet: the source tree's copy
    sys.path.insert(0, str(REPO / "plugin"))
    import sldv_pyvista

from scipy.spatial.transform import Rotation

from sldv_core import Pose, TriangleMesh
from sldv_core.exceptions import InputError, ShapeMismatchError
from sldv_core.plugins import load_renderer, renderer_names
from sldv_core.sim import look_at_pose, plate_mesh
from sldv_pyvista import SCALAR_NAME, ods_arrows, render_ods, to_pyvista

pv.OFF_SCREEN = True
SIZE = (400, 300)  # small pictures keep the tests fast


def _rgb(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _coloured(img: np.ndarray, *, region=None, threshold: int = 50) -> int:
    """Pixels whose channels differ by more than ``threshold``: the colormap, not grey, black or white.

    ``region`` (y0, y1, x0, x1) as fractions of the height and width; default the middle half.
    """
    h, w = img.shape[:2]
    y0, y1, x0, x1 = region or (0.25, 0.75, 0.25, 0.75)
    sub = img[int(y0 * h) : int(y1 * h), int(x0 * w) : int(x1 * w)]
    return int(((sub.max(axis=-1) - sub.min(axis=-1)) > threshold).sum())


@pytest.fixture(scope="module")
def case():
    """A bare 200 x 100 mm plate, 24 points, out-of-plane motion growing along x plus some in-plane x."""
    mesh = plate_mesh(length_mm=200.0, width_mm=100.0, thickness_mm=4.0, nx=8, ny=4, clamp_mm=None)
    x, y = np.meshgrid(np.linspace(20, 180, 6), np.linspace(15, 85, 4), indexing="ij")
    points = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    velocity = np.c_[0.2 * points[:, 0], np.zeros(len(points)), points[:, 0] * (1.0 + 0.5j)]
    return mesh, points, velocity


@pytest.fixture(scope="module")
def picture(case, tmp_path_factory):
    mesh, points, velocity = case
    path = render_ods(
        tmp_path_factory.mktemp("ods") / "ods.png",
        mesh=mesh,
        points=points,
        velocity=velocity,
        frequency_hz=45.0,
        window_size=SIZE,
    )
    return path, _rgb(path)


def test_to_pyvista_keeps_vertices_and_triangles():
    mesh = plate_mesh(nx=3, ny=2, clamp_mm=None)
    poly = to_pyvista(mesh)
    assert poly.n_points == len(mesh.vertices) and poly.n_cells == mesh.n_faces
    faces = poly.faces.reshape(-1, 4)
    assert (faces[:, 0] == 3).all() and np.array_equal(faces[:, 1:], mesh.faces)
    assert poly.area == pytest.approx(mesh.face_areas().sum(), rel=1e-12)
    with pytest.raises(InputError, match="mesh must be a sldv_core.TriangleMesh; got PolyData"):
        to_pyvista(poly)


def test_arrows_show_the_real_part_at_the_phase():
    # A point moving 10j mm/s along z: nothing at phase 0, a 10 mm/s arrow pointing down at phase 90 deg.
    pts, vel = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]], [[0, 0, 10j], [0, 0, 0]]
    arrows, scale, n = ods_arrows(pts, vel, phase_deg=90.0, scale=2.0)
    assert n == 2 and scale == 2.0
    z0, z1 = arrows.bounds[4], arrows.bounds[5]
    assert z0 == pytest.approx(-20.0, abs=1e-6) and z1 == pytest.approx(0.0, abs=1.0)  # 10 mm/s x 2 mm per mm/s
    assert arrows[SCALAR_NAME].max() == pytest.approx(10.0)
    flat, _, _ = ods_arrows(pts, vel, phase_deg=0.0, scale=2.0)
    assert flat.bounds[5] - flat.bounds[4] < 1e-9  # zero-size glyphs only
    # Default scale: the longest arrow is 20 % of the reference size; NaN rows are skipped.
    arrows, scale, n = ods_arrows(pts, [[0, 0, 5.0], [np.nan, 0, 0]], reference_mm=300.0)
    assert n == 1 and scale == pytest.approx(60.0 / 5.0)
    assert arrows.bounds[5] - arrows.bounds[4] == pytest.approx(60.0, rel=1e-6)


def test_picture_has_white_background_and_coloured_arrows(picture):
    path, img = picture
    assert path.name == "ods.png" and path.exists()
    assert img.shape == (SIZE[1], SIZE[0], 3)
    for corner in (img[0, 0], img[0, -1], img[-1, 0], img[-1, -1]):
        assert corner.tolist() == [255, 255, 255]
    # The plate is light grey; the arrows carry the only colour in the middle of the picture.
    assert _coloured(img) > 600
    assert not list(path.parent.glob(".ods.png.*"))  # the temporary file of the atomic write is gone


def test_zero_velocity_gives_no_arrows(case, tmp_path, picture):
    mesh, points, velocity = case
    img = _rgb(
        render_ods(tmp_path / "zero.png", mesh=mesh, points=points, velocity=np.zeros_like(velocity), window_size=SIZE)
    )
    grey = ((img.max(axis=-1) - img.min(axis=-1)) <= 30) & (img.sum(axis=-1) < 3 * 250)
    assert grey.sum() > 0.05 * grey.size  # the plate is still drawn
    assert _coloured(img) < _coloured(picture[1]) / 20


def test_phase_turns_imaginary_motion_into_arrows(case, tmp_path):
    mesh, points, velocity = case
    imaginary = 1j * np.abs(velocity)
    at0 = _rgb(render_ods(tmp_path / "p0.png", mesh=mesh, points=points, velocity=imaginary, window_size=SIZE))
    # Re(i |v| exp(-i 90 deg)) = +|v|: the arrows of the base picture (at +90 deg they would point down,
    # hidden under the plate).
    at90 = _rgb(
        render_ods(
            tmp_path / "p90.png", mesh=mesh, points=points, velocity=imaginary, phase_deg=-90.0, window_size=SIZE
        )
    )
    assert _coloured(at0) == 0 and _coloured(at90) > 600


def test_nan_points_are_skipped(case, tmp_path, picture):
    mesh, points, velocity = case
    some = velocity.copy()
    some[::2] = np.nan
    half = _coloured(_rgb(render_ods(tmp_path / "half.png", mesh=mesh, points=points, velocity=some, window_size=SIZE)))
    none = _coloured(
        _rgb(
            render_ods(
                tmp_path / "none.png",
                mesh=mesh,
                points=points,
                velocity=np.full_like(velocity, np.nan),
                window_size=SIZE,
            )
        )
    )
    assert none == 0 and 0 < half < _coloured(picture[1])


def test_heads_drawn_in_an_overview_inset(case, tmp_path):
    mesh, points, velocity = case
    centre = np.array([100.0, 50.0, 0.0])
    heads = [
        look_at_pose(centre + [1000.0 * np.cos(a), 1000.0 * np.sin(a), 1200.0], centre)
        for a in np.radians([90.0, 210.0, 330.0])
    ]
    img = _rgb(
        render_ods(
            tmp_path / "heads.png",
            mesh=mesh,
            points=points,
            velocity=velocity,
            heads=heads,
            head_labels=["P1", "P2", "P3"],
            window_size=SIZE,
        )
    )
    h, w = img.shape[:2]
    inset = img[int(0.64 * h) :, : int(0.27 * w)]
    assert (inset.sum(axis=-1) < 3 * 120).sum() > 30  # dark head cones, lines of sight and labels
    assert _coloured(img) > 600
    with pytest.raises(ShapeMismatchError, match="head_labels has 2 names for 3 heads"):
        render_ods(
            tmp_path / "bad.png",
            mesh=mesh,
            points=points,
            velocity=velocity,
            heads=heads,
            head_labels=["P1", "P2"],
            window_size=SIZE,
        )


def test_bad_arguments_name_the_problem(case, tmp_path):
    mesh, points, velocity = case
    with pytest.raises(InputError, match="the path must end in .png"):
        render_ods(tmp_path / "ods.jpg", mesh=mesh, points=points, velocity=velocity)
    with pytest.raises(
        ShapeMismatchError, match=r"velocity must have shape \(n_points, 3\) = \(24, 3\); got \(23, 3\)"
    ):
        render_ods(tmp_path / "ods.png", mesh=mesh, points=points, velocity=velocity[1:])
    with pytest.raises(InputError, match="scale must be a positive number"):
        render_ods(tmp_path / "ods.png", mesh=mesh, points=points, velocity=velocity, scale=-1.0)
    with pytest.raises(InputError, match="heads\\[0\\] must be a sldv_core.Pose; got str"):
        render_ods(tmp_path / "ods.png", mesh=mesh, points=points, velocity=velocity, heads=["P1"])
    assert not (tmp_path / "ods.png").exists()


def test_single_triangle_and_pose_types():
    m = TriangleMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert to_pyvista(m).faces.tolist() == [3, 0, 1, 2]
    assert isinstance(look_at_pose([0, 0, 1000.0], [0, 0, 0.0]), Pose)
    assert Pose(Rotation.identity(), [0, 0, 1.0]).translation.tolist() == [0.0, 0.0, 1.0]


# ---------------------------------------------------------------------------- through the entry point
def _require_entry_point():
    if load_renderer("pyvista") is None:
        pytest.fail(
            "no 'pyvista' renderer in the sldv.renderers entry points: add the plugin's lines to "
            "setup.cfg and reinstall (.venv/bin/pip install -e /work/main)"
        )


def test_entry_point_gives_the_plugin():
    _require_entry_point()
    assert "pyvista" in renderer_names()
    assert load_renderer("pyvista") is sldv_pyvista.render_ods


@pytest.fixture(scope="module")
def demo_picture(tmp_path_factory):
    from sldv_core import cli

    out = tmp_path_factory.mktemp("demo")
    mp = pytest.MonkeyPatch()
    std, err = io.StringIO(), io.StringIO()
    mp.setattr(sys, "stdout", std)
    mp.setattr(sys, "stderr", err)
    try:
        code = cli.main(["demo", "--out", str(out)])
    finally:
        mp.undo()
    return out, code, std.getvalue(), err.getvalue()


def test_demo_renders_ods_png(demo_picture):
    _require_entry_point()
    out, code, stdout, stderr = demo_picture
    assert code == 0, stderr
    png = out / "ods.png"
    assert f"ODS picture: {png}\n" in stdout and (out / "report.txt").read_text() == stdout
    assert any(
        line.startswith("[6/6] UFF export") and line.endswith(f"ODS picture: {png}") for line in stderr.splitlines()
    )
    img = _rgb(png)
    assert img.shape == (800, 1280, 3)
    assert img[0, -1].tolist() == [255, 255, 255]  # white background (top right: no title, bar or inset)
    assert _coloured(img) > 20000  # 140 fused arrows in the middle of a 1280 x 800 picture
    # The heads' overview in the lower-left corner: dark cones and lines.
    assert (img[int(0.64 * 800) :, : int(0.27 * 1280)].sum(axis=-1) < 3 * 120).sum() > 50


def test_demo_no_picture(tmp_path, capsys):
    from sldv_core import cli

    assert cli.main(["demo", "--out", str(tmp_path), "--points", "20", "--no-picture"]) == 0
    assert "ODS picture: not rendered (--no-picture)" in capsys.readouterr().out
    assert not (tmp_path / "ods.png").exists()


def test_docstring_examples():
    import doctest
    import importlib

    attempted = 0
    for name in ("render", "scene", "plotter", "accessor", "readers"):
        mod = importlib.import_module(f"sldv_pyvista.{name}")
        result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
        assert result.failed == 0, name
        attempted += result.attempted
    assert attempted >= 12
