"""The controller commands do not write over what they read either (checked before any connection)."""

from __future__ import annotations

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

import os

from sldv_core.cli import main


def test_scan_out_is_not_its_scan_list(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    open("P1.scan.csv", "w").write("order,point_id,vx,vy\n1,a,0,0\n")
    os.symlink("P1.scan.csv", "out.jsonl")
    before = open("P1.scan.csv").read()
    assert main(["scan", "P1.scan.csv", "--out", "out.jsonl", "--placement", "P1", "--port", "1"]) == 1
    err = capsys.readouterr().err
    assert "out.jsonl: is the scan list this command reads (P1.scan.csv)" in err
    assert open("P1.scan.csv").read() == before


def test_register_targets_out_is_not_its_targets(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    open("t.csv", "w").write("name,x,y,z\nT1,0,0,0\n")
    os.link("t.csv", "same.csv")
    assert main(["register-targets", "--targets", "t.csv", "--out", "same.csv", "--port", "1"]) == 1
    assert "same.csv: is the targets file this command reads (t.csv)" in capsys.readouterr().err
    assert open("t.csv").read() == "name,x,y,z\nT1,0,0,0\n"
