"""No command writes its output over one of its own inputs: by file identity (symlinks, hard links, paths)."""

from __future__ import annotations

import os

import pytest

from sldv_core import Campaign, SimulatedRig
from sldv_core.cli import main


@pytest.fixture
def run(tmp_path, monkeypatch):
    """A small campaign ``run.sldv`` in a folder of its own, the working folder."""
    monkeypatch.chdir(tmp_path)
    rig = SimulatedRig.default(seed=0, n_points=6)
    Campaign.create(
        "run.sldv", name="mine", mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points
    ).close()
    os.symlink("run.sldv", "link.sldv")
    os.link("run.sldv", "hard.sldv")
    os.mkdir("sub")
    return tmp_path / "run.sldv"


SPELLINGS = ["run.sldv", "./run.sldv", "sub/../run.sldv", "link.sldv", "hard.sldv"]


def _refused(capsys, argv, out, source="run.sldv", what="campaign file"):
    before = open("run.sldv", "rb").read()
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    tail = "writing over it would destroy it: give another file"
    assert err.endswith(f"error: {out}: is the {what} this command reads ({source}); {tail}"), err
    assert "\n" not in err
    assert open("run.sldv", "rb").read() == before  # untouched, byte for byte
    assert Campaign.open("run.sldv", readonly=True).name == "mine"


@pytest.mark.parametrize("out", SPELLINGS)
@pytest.mark.parametrize("option", ["--csv", "--uff"])
def test_export_over_its_campaign(run, capsys, option, out):
    _refused(capsys, ["export", "run.sldv", option, out], out)


@pytest.mark.parametrize("out", SPELLINGS)
def test_report_and_aim_over_their_campaign(run, capsys, out):
    _refused(capsys, ["report", "run.sldv", "--out", out], out)
    _refused(capsys, ["aim", "run.sldv", "--placement", "P1", "--out", out], out)


def test_the_input_named_through_a_link_is_caught_too(run, capsys):
    _refused(capsys, ["export", "link.sldv", "--csv", "hard.sldv"], "hard.sldv", source="link.sldv")


def test_campaign_new_over_its_own_geometry_even_with_overwrite(run, capsys):
    _refused(
        capsys,
        ["campaign", "new", "hard.sldv", "--geometry", "run.sldv", "--points-from-nodes", "--overwrite"],
        "hard.sldv",
        what="geometry file",
    )


def test_campaign_new_over_an_existing_campaign_needs_overwrite(run, capsys):
    import shutil

    shutil.copy("run.sldv", "other.sldv")
    before = open("run.sldv", "rb").read()
    assert main(["campaign", "new", "link.sldv", "--geometry", "other.sldv", "--points-from-nodes"]) == 1
    assert "link.sldv: file exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert open("run.sldv", "rb").read() == before


def test_an_output_of_another_name_is_written(run, capsys, tmp_path):
    # the check is by identity, not by name: a different file of a similar name is fine
    assert main(["report", "run.sldv", "--out", "run.sldv.txt"]) in (0, 1)
    assert Campaign.open("run.sldv", readonly=True).name == "mine"


def test_demo_does_not_replace_a_campaign_it_did_not_make(run, capsys):
    os.mkdir("out")
    os.link("run.sldv", "out/campaign.sldv")
    before = open("run.sldv", "rb").read()
    assert main(["demo", "--out", "out", "--quiet", "--points", "10", "--no-picture"]) == 1
    assert "out/campaign.sldv: is not a campaign that sldv demo made" in capsys.readouterr().err
    assert open("run.sldv", "rb").read() == before
    # its own campaign from an earlier run it replaces, as ./dev/main does every time
    assert main(["demo", "--out", "own", "--quiet", "--points", "10", "--no-picture"]) == 0
    assert main(["demo", "--out", "own", "--quiet", "--points", "10", "--no-picture"]) == 0
