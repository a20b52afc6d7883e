"""`sldv aim` shows the progress of its visibility check (the long part of a large list), and --quiet none."""

from __future__ import annotations

import numpy as np

from sldv_core import Campaign, SimulatedRig
from sldv_core.aiming import _aim, aim
from sldv_core.cli import main


def test_aim_reports_each_block_of_the_visibility_check(monkeypatch):
    rig = SimulatedRig.default(seed=1, n_points=40)
    monkeypatch.setattr(_aim, "_BLOCK", 16)
    calls = []
    res = aim(
        rig.scanner, rig.heads[0], rig.measurement_points, mesh=rig.mesh, progress=lambda k, n: calls.append((k, n))
    )
    assert calls == [(16, 40), (32, 40), (40, 40)]
    # The same verdicts as in one block.
    monkeypatch.setattr(_aim, "_BLOCK", 10_000)
    whole = aim(rig.scanner, rig.heads[0], rig.measurement_points, mesh=rig.mesh)
    np.testing.assert_array_equal(res.ok, whole.ok)
    assert res.reasons == whole.reasons


def test_the_command_prints_progress_on_stderr_and_none_with_quiet(tmp_path, capsys):
    rig = SimulatedRig.default(seed=1, n_points=40)
    path = tmp_path / "run.sldv"
    with Campaign.create(
        path, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ) as c:
        c.add_placement(rig.scanner, pose=rig.heads[0], placement_id="P1")
    assert main(["aim", str(path), "--placement", "P1", "--out", str(tmp_path / "P1.scan.csv")]) == 0
    out, err = capsys.readouterr()
    assert "points checked for visibility: 40/40" in err
    assert main(["aim", str(path), "--placement", "P1", "--out", str(tmp_path / "P1b.scan.csv"), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "points checked" not in err and "wrote" in out
