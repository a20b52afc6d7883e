"""The viewer commands do not write a picture or a targets file over what they read."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("pyvista")

from sldv_core.cli import main  # noqa: E402


def test_view_screenshot_is_not_the_file_it_shows(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    open("plate.obj", "w").write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    os.symlink("plate.obj", "shot.png")
    assert main(["view", "plate.obj", "--screenshot", "shot.png", "--off-screen"]) == 1
    assert "shot.png: is the file this command reads (plate.obj)" in capsys.readouterr().err
    assert open("plate.obj").read().startswith("v 0 0 0")


def test_register_out_and_screenshot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    open("plate.obj", "w").write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    open("in.csv", "w").write("name,vx,vy\nT1,0,0\n")
    args = ["register", "--geometry", "plate.obj", "--preset", "chen-zhu-2016", "--inputs", "in.csv"]
    assert main([*args, "--out", "./in.csv"]) == 1
    assert "./in.csv: is the inputs file this command reads (in.csv)" in capsys.readouterr().err
    open("t.csv", "w").write("x")
    assert main([*args, "--out", "t.csv", "--screenshot", "t.csv"]) == 1
    assert "t.csv: is the --screenshot output (t.csv)" in capsys.readouterr().err


def test_register_joins_an_implausible_size_to_its_error(tmp_path, monkeypatch, capsys):
    # a 1 x 1 plate in metres, in a format without units: read as mm it is 1.41 mm across. The error that
    # follows (an inputs file of the wrong layout) carries the size note, its possible cause, and not the
    # no-units note (that one goes beside a result only)
    monkeypatch.chdir(tmp_path)
    open("plate.obj", "w").write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    open("in.csv", "w").write("name,vx,vy\nT1,0,0\n")
    assert (
        main(
            ["register", "--geometry", "plate.obj", "--preset", "chen-zhu-2016", "--inputs", "in.csv", "--out", "t.csv"]
        )
        == 1
    )
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "sldv register: error: in.csv:1: header must be name,x,y,z,vx,vy[,range0]; missing x, y, z "
        "(note: the structure is 1.41 mm across, implausibly small for a vibrometer test: if the file is in "
        "metres, pass --units m (units='m'))"
    )
