"""A scan list says which placement and campaign it was aimed for, and `sldv scan` refuses another."""

from __future__ import annotations

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core import Campaign
from sldv_core.aiming import read_scan_list
from sldv_core.cli import main
from sldv_core.demo import run_demo


def test_a_list_for_p2_is_not_scanned_as_p1(tmp_path, capsys):
    run_demo(tmp_path / "d", n_points=12, picture=False)
    run = tmp_path / "d" / "campaign.sldv"
    assert main(["aim", str(run), "--placement", "P2", "--out", str(tmp_path / "P2.scan.csv")]) == 0
    sl = read_scan_list(tmp_path / "P2.scan.csv")
    with Campaign.open(run, readonly=True) as c:
        n_before = c.n_measurements
        assert sl.placement_id == "P2" and sl.campaign == c.identity()
    capsys.readouterr()
    argv = ["scan", str(tmp_path / "P2.scan.csv"), "--out", str(run), "--port", "1"]
    assert main([*argv, "--placement", "P1"]) == 1
    err = capsys.readouterr().err
    assert "P2.scan.csv: was aimed for placement P2, not P1" in err and "give --placement P2" in err
    # the same list into another campaign (a copy made anew has another creation time)
    other = tmp_path / "other"
    run_demo(other, n_points=12, picture=False)
    assert (
        main(
            [
                "scan",
                str(tmp_path / "P2.scan.csv"),
                "--out",
                str(other / "campaign.sldv"),
                "--port",
                "1",
                "--placement",
                "P2",
            ]
        )
        == 1
    )
    assert "was aimed in the campaign" in capsys.readouterr().err
    with Campaign.open(run, readonly=True) as c:
        assert c.n_measurements == n_before  # nothing stored


def test_a_list_without_the_lines_still_scans_as_given(tmp_path):
    # a scan list written by hand (or by an older sldv) carries no placement: it is taken as given
    path = tmp_path / "s.csv"
    path.write_text("# sldv scan list; inputs in V\norder,point_id,vx,vy\n0,a,0.0,0.0\n")
    sl = read_scan_list(path)
    assert sl.placement_id is None and sl.campaign is None
