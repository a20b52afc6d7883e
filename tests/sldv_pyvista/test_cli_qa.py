"""``sldv view`` / ``sldv render`` given hostile input: one line on stderr naming the problem, exit 1."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("pyvista")

SLDV = [sys.executable, "-m", "sldv_core.cli"]


def _run(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    return subprocess.run([*SLDV, *map(str, args)], capture_output=True, text=True, timeout=300, env=env, cwd=cwd)


@pytest.fixture
def files(tmp_path):
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "garbage.vtk").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "folder").mkdir()
    return tmp_path


@pytest.mark.parametrize(
    "name, message",
    [
        ("garbage.vtk", "sldv view: error: garbage.vtk: no points could be read (damaged, empty, or not a .vtk file)"),
        ("empty.stl", "sldv view: error: empty.stl: the file is empty"),
        ("folder", "sldv view: error: folder: is a folder; give a campaign or geometry file"),
    ],
)
def test_view_of_a_file_no_reader_takes_is_one_line(files, name, message):
    r = _run("view", name, "--off-screen", cwd=files)
    assert r.returncode == 1
    # One line: geometry goes through the core's reader, which keeps VTK's own logging off stderr.
    assert r.stderr.splitlines() == [message], r.stderr


def test_view_of_an_unknown_placement_is_refused_even_without_a_controller(demo_campaign_path, tmp_path):
    r = _run("view", demo_campaign_path, "--placement", "NOPE", "--off-screen", cwd=tmp_path)
    assert (r.returncode, r.stderr) == (1, "sldv view: error: no registered placement 'NOPE' in campaign.sldv\n")
    r = _run("view", demo_campaign_path, "--placement", "P1", "--off-screen", cwd=tmp_path)
    assert (r.returncode, r.stderr) == (
        1,
        "sldv view: error: --placement draws the live beam; it needs --controller HOST:PORT\n",
    )


@pytest.mark.parametrize(
    "option, message",
    [
        (["--phase", "nan"], "argument --phase: must be a finite number of degrees; got nan"),
        (["--phase", "inf"], "argument --phase: must be a finite number of degrees; got inf"),
        (["--frequency", "nan"], "argument --frequency: must be a number > 0 Hz; got nan"),
        (["--frames", "1"], "argument --frames: must be an integer in 2..3600; got 1"),
    ],
)
def test_render_refuses_non_finite_numbers(demo_campaign_path, tmp_path, option, message):
    r = _run("render", demo_campaign_path, "--out", tmp_path / "pics", "--quiet", *option, cwd=tmp_path)
    assert (r.returncode, r.stderr) == (2, f"sldv render: error: {message} (see sldv render --help)\n")
    assert not (tmp_path / "pics").exists() or not any((tmp_path / "pics").iterdir())
