"""``sldv render`` and ``sldv view`` as a user runs them (subprocesses of the installed ``sldv``), judged by pixels."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")

from sldv_core import Campaign, Scanner  # noqa: E402

SLDV = [sys.executable, "-m", "sldv_core.cli"]


def _run(*args, timeout=300):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    return subprocess.run([*SLDV, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env)


def _rgb(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _coloured(img, threshold=50):
    return int(((img.max(axis=-1) - img.min(axis=-1)) > threshold).sum())


@pytest.fixture(scope="module")
def rendered(demo_campaign_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("render")
    proc = _run(
        "render",
        demo_campaign_path,
        "--out",
        out,
        "--animate",
        "gif",
        "--frames",
        "6",
        "--html",
        "--window-size",
        "480x320",
        "--phase",
        "0",
    )
    return out, proc


def test_render_writes_png_gif_and_html(rendered):
    out, proc = rendered
    assert proc.returncode == 0, proc.stderr
    # Offline, trame's wasm module used to end the run in an asyncio traceback on stderr.
    assert "Traceback" not in proc.stderr and "never retrieved" not in proc.stderr, proc.stderr
    written = [Path(line) for line in proc.stdout.split()]
    names = sorted(p.name for p in written)
    assert len(names) == 3 and names[0].startswith("ods_45.") and names[0].endswith("Hz.gif")
    png = next(p for p in written if p.suffix == ".png")
    img = _rgb(png)
    assert img.shape == (320, 480, 3) and _coloured(img) > 1500
    assert (png.stat().st_mode & 0o044) == 0o044  # readable by others, like any file the user writes
    import imageio.v3 as iio

    frames = iio.imread(next(p for p in written if p.suffix == ".gif"), index=None)
    assert frames.shape[0] == 6
    assert not list(out.glob(".*"))  # no temporary files left


def test_html_scene_draws_in_headless_chromium(rendered, tmp_path):
    out, proc = rendered
    assert proc.returncode == 0, proc.stderr
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("chromium is required (Debian package chromium); ./dev/test installs it as root")
    html = next(out.glob("*.html"))
    text = html.read_text()
    assert "<script" in text and '<script src="http' not in text  # one self-contained file (vtk.js inside)
    shot = tmp_path / "html.png"
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--virtual-time-budget=15000",
            "--window-size=640,480",
            f"--screenshot={shot}",
            html.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert shot.exists(), "chromium wrote no screenshot"
    img = _rgb(shot)
    # vtk.js drew the scene: the grey plate and the viridis arrows in the middle, a white page around.
    mid = img[120:360, 160:480]
    assert _coloured(mid) > 800
    grey = (np.ptp(mid, axis=-1) < 12) & (mid.mean(axis=-1) > 90) & (mid.mean(axis=-1) < 230)
    assert grey.sum() > 2000
    assert img[5, 5].tolist() == [255, 255, 255]


def test_render_takes_the_nearest_line_and_says_so_when_it_is_far(demo_campaign_path, tmp_path):
    # the demo holds one line, 45.696 Hz: --frequency 1000 draws it, and says that it is not 1000 Hz
    proc = _run("render", demo_campaign_path, "--out", tmp_path, "--frequency", "1000", "--window-size", "200x150")
    assert proc.returncode == 0, proc.stderr
    assert (
        "sldv render: note: no frequency line at 1000 Hz (lines: 45.696 Hz): drawing the nearest, 45.696 Hz"
        in proc.stderr.splitlines()
    )
    assert proc.stdout.strip().endswith("ods_45.696Hz.png") and _rgb(proc.stdout.strip()).shape == (150, 200, 3)
    proc = _run("render", demo_campaign_path, "--out", tmp_path, "--frequency", "45.7", "--window-size", "200x150")
    assert proc.returncode == 0, proc.stderr
    assert "no frequency line" not in proc.stderr  # within half a line spacing: no note
    assert _rgb(proc.stdout.strip()).shape == (150, 200, 3)
    proc = _run("render", demo_campaign_path, "--out", tmp_path / "none", "--frequency", "0")
    assert proc.returncode == 2 and proc.stderr == (
        "sldv render: error: argument --frequency: must be a number > 0 Hz; got 0 (see sldv render --help)\n"
    )
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: d / "missing.sldv", "no such campaign file"),
        (lambda d: d, "is a directory"),
        (lambda d: (d / "junk.sldv").write_bytes(os.urandom(300)) and d / "junk.sldv", "junk.sldv"),
    ],
)
def test_render_bad_files_one_line_no_traceback(tmp_path, make, message):
    path = make(tmp_path)
    proc = _run("render", path, "--out", tmp_path / "out")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sldv render: error: ") and message in lines[0], proc.stderr


def test_render_campaign_with_no_fused_results(tmp_path):
    path = tmp_path / "two_heads.sldv"
    with Campaign.create(path, point_ids=["1"], points=[[0, 0, 0]]) as c:
        c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    proc = _run("render", path, "--out", tmp_path / "out")
    assert proc.returncode == 1
    assert proc.stderr.strip() == "sldv render: error: fusion needs at least 3 placements; the campaign has 1 (P1)"


def test_render_bad_options(demo_campaign_path, tmp_path):
    proc = _run("render", demo_campaign_path, "--out", tmp_path, "--window-size", "big")
    assert proc.returncode == 1 and "--window-size must be WIDTHxHEIGHT" in proc.stderr
    (tmp_path / "file").write_text("x")
    proc = _run("render", demo_campaign_path, "--out", tmp_path / "file")
    assert proc.returncode == 1 and "--out must be a folder" in proc.stderr


def test_view_off_screen_screenshot_of_a_campaign(demo_campaign_path, tmp_path):
    shot = tmp_path / "view.png"
    proc = _run("view", demo_campaign_path, "--off-screen", "--screenshot", shot, "--window-size", "640x480")
    assert proc.returncode == 0, proc.stderr
    img = _rgb(shot)
    assert img.shape == (480, 640, 3) and _coloured(img[100:400, 100:540]) > 1500
    # The widgets: the green 'heads' checkbox (on) in the lower left.
    assert ((img[-140:, :40, 1] > 100) & (img[-140:, :40, 0] < 60)).sum() > 100


def test_view_of_a_mesh_file_and_a_missing_one(tmp_path):
    stl = tmp_path / "plate.stl"
    pv.Plane(i_size=200, j_size=100).triangulate().save(stl)
    shot = tmp_path / "mesh.png"
    proc = _run("view", stl, "--off-screen", "--screenshot", shot, "--window-size", "320x240")
    assert proc.returncode == 0, proc.stderr
    img = _rgb(shot)
    assert ((img.mean(axis=-1) < 240) & (img.mean(axis=-1) > 60)).sum() > 3000  # the plate, grey with edges
    proc = _run("view", tmp_path / "none.unv")
    assert proc.returncode == 1 and proc.stderr.strip() == f"sldv view: error: {tmp_path / 'none.unv'}: no such file"


def test_view_shows_the_live_beam_from_a_controller_sim(demo_campaign_path, tmp_path):
    pytest.importorskip("pymodbus")
    repo = Path(__file__).resolve().parents[2]
    sim = subprocess.Popen(
        [*SLDV, "controller-sim", "--port", "0", "--settle", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=repo,
    )
    try:
        line = sim.stdout.readline()
        assert line.startswith("listening on "), sim.stderr.read()
        address = line.split("listening on ", 1)[1].strip()
        shot = tmp_path / "live.png"
        proc = _run(
            "view",
            demo_campaign_path,
            "--off-screen",
            "--controller",
            address,
            "--placement",
            "P1",
            "--screenshot",
            shot,
            "--window-size",
            "640x480",
        )
        assert proc.returncode == 0, proc.stderr
        img = _rgb(shot)
        red = (img[..., 0] > 200) & (img[..., 1] < 60) & (img[..., 2] < 60)
        assert red.sum() > 100  # the beam from P1 at the mirrors' feedback
        proc = _run("view", demo_campaign_path, "--off-screen", "--controller", address, "--placement", "P9")
        assert proc.returncode == 1 and "no registered placement 'P9'" in proc.stderr
    finally:
        sim.kill()
        sim.wait(10)
    proc = _run("view", demo_campaign_path, "--off-screen", "--controller", address)  # nobody answers now
    assert proc.returncode == 1 and proc.stderr.startswith("sldv view: error: ") and "Traceback" not in proc.stderr


def test_render_warped_surface_style(demo_campaign_path, tmp_path):
    proc = _run("render", demo_campaign_path, "--out", tmp_path, "--style", "surface", "--window-size", "400x300")
    assert proc.returncode == 0, proc.stderr
    img = _rgb(proc.stdout.strip())
    # The plate coloured by |v| from purple (clamped edge) to yellow (free edge).
    yellow = (img[..., 0] > 180) & (img[..., 1] > 170) & (img[..., 2] < 110)
    purple = (img[..., 0] > 50) & (img[..., 2] > 80) & (img[..., 1] < 60)
    assert yellow.sum() > 200 and purple.sum() > 100


def test_html_export_starts_no_wasm_download(tmp_path):
    # trame_vtklocal (installed with trame-pyvista) starts downloading VTK wasm files when its module loads;
    # offline that ends in an asyncio traceback at exit. The exported page embeds vtk.js and needs none.
    import pyvista as pv
    from trame_vtklocal.module import wasm

    from sldv_pyvista.cli_render import export_html

    p = pv.Plotter(off_screen=True, window_size=(64, 48))
    p.add_mesh(pv.Sphere())
    out = export_html(p, tmp_path / "scene.html")
    p.close()
    assert out.stat().st_size > 10_000 and not wasm.WASM_DOWNLOADING


def test_render_into_a_folder_it_may_not_write_says_so_before_drawing(demo_campaign_path, tmp_path):
    # Really unwritable: root ignores modes, so the folder is made immutable with chattr +i.
    locked = tmp_path / "locked"
    locked.mkdir()
    if os.geteuid() == 0:
        chattr = shutil.which("chattr")
        assert chattr, "chattr (e2fsprogs) is needed to make a folder unwritable for root"
        subprocess.run([chattr, "+i", str(locked)], check=True)
    else:
        locked.chmod(0o555)
    try:
        for out, what in (
            (locked / "pics", "cannot create the pictures folder"),
            (locked, "cannot write into the pictures folder"),
        ):
            proc = _run("render", demo_campaign_path, "--out", out)
            assert proc.returncode == 1
            assert proc.stderr.splitlines() == [f"sldv render: error: {out}: {what}: permission denied"]
        assert list(locked.iterdir()) == []
    finally:
        if os.geteuid() == 0:
            subprocess.run([chattr, "-i", str(locked)], check=True)
        else:
            locked.chmod(0o755)
