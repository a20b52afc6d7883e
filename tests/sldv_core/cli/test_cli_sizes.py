"""Large point counts are said before the work: refused past --max-points unless --yes, then warned of with progress."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sldv_core import Campaign
from sldv_core.cli import main

NOTE = re.compile(r"^sldv \S+: note: ")


@pytest.fixture
def plate(tmp_path):
    """A 1 m x 1 m plate (mm), two triangles."""
    path = tmp_path / "plate.obj"
    path.write_text("v 0 0 0\nv 1000 0 0\nv 1000 1000 0\nv 0 1000 0\nf 1 2 3\nf 1 3 4\n")
    return path


@pytest.fixture
def meshed(tmp_path):
    """A 1 m x 1 m plate meshed with 10 x 10 nodes (OBJ: read without the uff extra)."""
    k = np.arange(10)
    nodes = [f"v {x * 100} {y * 100} 0" for y in k for x in k]
    faces = []
    for y in range(9):
        for x in range(9):
            a = 10 * y + x + 1
            faces += [f"f {a} {a + 1} {a + 11}", f"f {a} {a + 11} {a + 10}"]
    path = tmp_path / "meshed.obj"
    path.write_text("\n".join(nodes + faces) + "\n")
    return path


def _sldv(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, [line for line in err.splitlines() if not NOTE.match(line)]  # the units note aside


def test_a_slip_of_grid_is_refused_before_any_work_with_the_count_size_and_time(plate, tmp_path, capsys):
    run = tmp_path / "run.sldv"
    code, out, err = _sldv(capsys, "campaign", "new", run, "--geometry", plate, "--grid", "0.01")
    assert code == 1 and out == ""
    assert err == [
        f"sldv campaign: error: --grid 0.01 mm over {plate}: about 5000000 measurement points, more than "
        "--max-points 200000: a file of about 300 MB, about 12 min; pass --yes to go on (or --max-points N), "
        "or ask for fewer points"
    ]
    assert not run.exists()


def test_nodes_past_the_limit_are_refused_too(meshed, tmp_path, capsys):
    code, _, err = _sldv(
        capsys, "campaign", "new", tmp_path / "r.sldv", "--geometry", meshed, "--points-from-nodes",
        "--max-points", 50,
    )  # fmt: skip
    assert code == 1 and len(err) == 1
    assert err[0].startswith(
        f"sldv campaign: error: --points-from-nodes of {meshed}: about 100 measurement points, more than "
        "--max-points 50: a file of about 6 kB, about 1 s; pass --yes"
    )


def test_with_yes_it_warns_then_shows_its_progress_and_quiet_silences_the_progress(plate, tmp_path, capsys):
    run = tmp_path / "run.sldv"
    args = ("campaign", "new", run, "--geometry", plate, "--grid", 100, "--max-points", 50, "--yes")
    code, out, err = _sldv(capsys, *args)
    assert code == 0 and f"created {run}: 100 measurement points" in out
    assert err == [
        f"sldv campaign: warning: --grid 100 mm over {plate}: about 100 measurement points, more than "
        "--max-points 50: a file of about 6 kB, about 1 s",
        "  grid: surface samples drawn: 1600/1600",
        f"  writing 100 points to {run} (about 1 s)",
    ]
    assert len(Campaign.load(run).point_ids) == 100
    code, out, err = _sldv(capsys, *args, "--overwrite", "--quiet")
    assert code == 0 and len(err) == 1 and err[0].startswith("sldv campaign: warning: --grid 100 mm")


def test_a_small_job_says_nothing(plate, tmp_path, capsys):
    code, _, err = _sldv(capsys, "campaign", "new", tmp_path / "r.sldv", "--geometry", plate, "--grid", 100)
    assert code == 0 and err == []


def test_plan_past_the_limit(meshed, capsys):
    base = ("plan", "--geometry", meshed, "--points-from-nodes", "--no-more-heads", "--max-points", 10)
    code, out, err = _sldv(capsys, *base)
    assert code == 1 and out == "" and err == [
        f"sldv plan: error: --points-from-nodes of {meshed}: about 100 measurement points, more than "
        "--max-points 10: about 200 kB of memory, about 10 s; pass --yes to go on (or --max-points N), "
        "or ask for fewer points"
    ]  # fmt: skip
    code, out, err = _sldv(capsys, *base, "--yes")
    assert code == 0 and "points covered" in out
    assert err[0].startswith("sldv plan: warning: --points-from-nodes of") and err[0].endswith("about 10 s")
    stages = [line.split(": ")[1] for line in err[1:]]
    assert stages == ["candidates", "visibility", "search", "refinement", "done"], err
    assert all(re.search(r"\(about \d+ s left\)$", line) for line in err[1:-1] if "left" in line)
    assert err[-1].startswith("sldv plan: done: coverage") and "left" not in err[-1]
    code, out, err = _sldv(capsys, *base, "--yes", "--quiet")
    assert code == 0 and len(err) == 1 and err[0].startswith("sldv plan: warning:")
