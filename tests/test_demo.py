"""`sldv demo` end to end, and the example script."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.cli import demo

REPO = Path(__file__).resolve().parents[1]


def _main(argv) -> int:
    """``sldv demo ARGV`` through the command line's own entry point."""
    from sldv_core import cli

    return cli.main(["demo", *argv])


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    capture = pytest.MonkeyPatch()
    import io

    err, std = io.StringIO(), io.StringIO()
    capture.setattr(sys, "stderr", err)
    capture.setattr(sys, "stdout", std)
    try:
        code = _main(["--out", str(out)])
    finally:
        capture.undo()
    return out, code, std.getvalue(), err.getvalue()


def test_demo_writes_files_that_load(demo_run):
    out, code, stdout, stderr = demo_run
    assert code == 0
    assert {p.name for p in out.iterdir()} >= {"campaign.sldv", "campaign.uff", "report.txt"}
    c = Campaign.load(out / "campaign.sldv")
    assert list(c.placements) == ["P1", "P2", "P3"]
    assert len(c.point_ids) == 150 and c.mesh is not None
    for p in c.placements.values():
        assert p.pose.covariance.shape == (6, 6) and p.true_pose is not None and len(p.targets) >= 6
        # The estimated pose is close to the truth (registration with 0.002 V input noise).
        assert np.linalg.norm(p.pose.translation - p.true_pose.translation) < 6.0
    n_meas = len(c.measurements)
    assert sum(len(c.measured_points(p)) for p in c.placements) == n_meas >= 400
    assert f"campaign file: {out / 'campaign.sldv'} ({n_meas} measurements)" in stdout
    pyuff = pytest.importorskip("pyuff")
    types = [s["type"] for s in pyuff.UFF(str(out / "campaign.uff")).read_sets()]
    assert types[:4] == [164, 2420, 2411, 2412]  # units, beam systems, nodes, the plate's triangles
    assert types.count(2411) == 1 and types.count(55) == 1 and types.count(58) == n_meas


def test_demo_report_has_real_outcomes(demo_run):
    out, _, stdout, _ = demo_run
    report = (out / "report.txt").read_text()
    assert report == stdout
    for needle in (
        "Head placements",
        "P1 ",
        "P2 ",
        "P3 ",
        "condition number of E",
        "fused ODS error vs truth",
        "95 % ellipsoid (real part)",
        "95 % ellipsoid (imaginary part)",
        "ODS picture: ",
        "UFF export: campaign.uff",
    ):
        assert needle in report, needle
    rms = float(re.search(r"rms \|dv\| ([0-9.e+-]+) mm/s", report).group(1))
    rel = float(re.search(r"\(([0-9.e+-]+) % of rms \|v\|", report).group(1))
    assert rms < 2.0 and rel < 2.0  # noise 0.2 mm/s, pose error ~1 mm: about 0.5 mm/s expected
    fused, total = map(int, re.search(r"fused: (\d+) of (\d+) points", report).groups())
    assert total == 150 and fused >= 130
    for part in ("real", "imaginary"):
        k, n = map(int, re.search(rf"ellipsoid \({part} part\): (\d+) of (\d+)", report).groups())
        assert n == fused and 0.85 <= k / n <= 1.0, (part, k, n)
    # Points hidden behind the clamp from placement 2 are reported, not fused into nonsense.
    if "visibility checked with VTK" in demo_run[3]:
        assert "hidden behind the structure" in report and "seen by 2 of 3 heads" in report


def test_demo_progress_on_stderr(demo_run):
    _, _, _, stderr = demo_run
    lines = stderr.splitlines()
    assert lines[0].startswith("[1/6] simulated rig")
    assert any(line.startswith("[5/6] fusion") for line in lines)
    assert any(re.match(r"\s+scan P3: 150/150", line) for line in lines)
    assert lines[-1].startswith("done in ")


def test_demo_quiet_and_seed(tmp_path, capsys):
    assert _main(["--out", str(tmp_path / "q"), "--quiet", "--seed", "5", "--points", "30"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert captured.out.strip() == f"sldv demo: wrote {tmp_path / 'q' / 'report.txt'}"
    c = Campaign.load(tmp_path / "q" / "campaign.sldv")
    assert len(c.point_ids) == 30 and c.meta["seed"] == 5


def test_demo_rejects_bad_points(tmp_path):
    from sldv_core.exceptions import InputError

    # out of its range: refused by the option's type, before any work (argparse exits 2)
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["--out", str(tmp_path), "--points", "0"])
    assert info.value.code == 2
    # the library refuses it too, for callers that skip the command line
    with pytest.raises(InputError, match="points"):
        demo.run(argparse.Namespace(**{**vars(parser.parse_args(["--out", str(tmp_path)])), "points": 0}))


def test_example_script_runs(tmp_path):
    out = subprocess.run(
        [sys.executable, str(REPO / "examples" / "simulated_campaign.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert re.search(r"fused (\d+) of 60 points; rms error 0\.\d+ mm/s", out.stdout)
    assert (tmp_path / "example.sldv").exists()


def test_demo_without_vtk_checks_visibility_with_numpy(tmp_path, monkeypatch, capsys):
    from sldv_core.exceptions import MissingDependencyError
    from sldv_core.geometry import _visibility

    def no_vtk():
        raise MissingDependencyError("no VTK here")

    monkeypatch.setattr(_visibility, "_vtk", no_vtk)
    assert _main(["--out", str(tmp_path), "--no-picture"]) == 0
    captured = capsys.readouterr()
    assert "visibility checked with numpy ray casting" in captured.err
    assert "Aiming (visibility by numpy ray casting: vtk is not installed)" in captured.out
    # the same points as with VTK are hidden behind the clamp
    assert "P2: 140 of 150 points ok (10 hidden behind the structure)" in captured.out
