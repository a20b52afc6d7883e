"""Every reader of results shows the fusion the file holds, says when it is out of date or was made here.

`sldv fuse --max-condition 1.73` stores fewer fused points than a fusion with the defaults would give:
pv.read, sldv_vtk (the viewer's and the renderer's source), `sldv report` and `sldv render` show that
stored count, and a measurement replaced afterwards makes each of them say the fusion is out of date.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

import sldv_pyvista  # noqa: E402, F401  (pv.read of .sldv)
from sldv_core import Campaign, SLDVWarning, fuse_campaign  # noqa: E402
from sldv_core.cli import main  # noqa: E402
from sldv_core.demo import run_demo  # noqa: E402
from sldv_vtk import campaign_fusion  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("one-fusion")
    run_demo(out, n_points=60, picture=False)
    return out / "campaign.sldv"


def _stored(path):
    with Campaign.open(path, readonly=True) as c:
        f = c.fusion()
        return int(f.info["n_fused"]), f.info["max_condition"]


def test_pv_read_and_the_viewers_source_show_the_stored_fusion(run, capsys):
    assert main(["fuse", str(run), "--max-condition", "1.73", "--quiet"]) == 0
    n_stored, cond = _stored(run)
    with Campaign.open(run, readonly=True) as c:
        n_default = int(fuse_campaign(c).fused.sum())
    assert cond == 1.73 and 0 < n_stored < n_default  # the two fusions differ: the test can tell them apart
    with warnings.catch_warnings():
        warnings.simplefilter("error", SLDVWarning)  # the stored, current fusion: nothing to say
        mb = pv.read(run)
    points = mb["points"]
    assert int(points["fused"].sum()) == n_stored
    assert "sldv_notes" not in mb.field_data
    with Campaign.open(run, readonly=True) as c:
        shown = campaign_fusion(c)
    assert int(shown.fused.sum()) == n_stored and shown.notes == ()
    # a point that was not fused is NaN in both parts
    not_fused = points["fused"] == 0
    assert not_fused.any()
    assert np.isnan(points["velocity_real"][not_fused]).all() and np.isnan(points["velocity_imag"][not_fused]).all()
    assert np.isfinite(points["velocity_imag"][~not_fused]).all()
    capsys.readouterr()
    assert main(["report", str(run)]) == 0
    assert f"fused: {n_stored} of 60 points" in capsys.readouterr().out


def test_an_out_of_date_fusion_is_named_by_every_reader(run, capsys, tmp_path):
    with Campaign.open(run) as c:
        pid, point = "P1", c.point_ids[0]
        m = c.measurement(pid, point)
        c.append_measurement(pid, point, m.value * 1.01, frequency_hz=m.frequency_hz, inputs=m.inputs, replace=True)
    with pytest.warns(SLDVWarning, match="the stored fusion is out of date"):
        mb = pv.read(run)
    assert any("out of date" in n for n in mb.field_data["sldv_notes"])
    assert any("out of date" in n for n in mb["points"].field_data["sldv_notes"])
    capsys.readouterr()
    assert main(["report", str(run)]) == 0
    assert "note: the stored fusion is out of date" in capsys.readouterr().out
    r = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "render", str(run), "--out", str(tmp_path / "pics"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "sldv render: note: the stored fusion is out of date" in r.stderr


def test_a_campaign_without_a_stored_fusion_says_it_was_fused_here(tmp_path):
    from sldv_core import SimulatedRig, aim

    rig = SimulatedRig.default(seed=1, n_points=12)
    c = Campaign.create(tmp_path / "run.sldv", point_ids=rig.point_ids, points=rig.measurement_points)
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        for point, x in zip(rig.point_ids, aim(rig.scanner, head, rig.measurement_points).inputs):
            c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[45.0], inputs=x)
    c.close()
    with pytest.warns(SLDVWarning, match="not stored: fused in memory"):
        mb = pv.read(tmp_path / "run.sldv")
    notes = list(mb.field_data["sldv_notes"])
    assert notes[0].startswith("not stored: fused in memory") and "run `sldv fuse`" in notes[0]
    assert any("no LDV noise given" in n for n in notes)
