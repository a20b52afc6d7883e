"""`sldv pose`: the text table, the JSON contract, and errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core import Scanner
from sldv_core.cli import main

ROOT = Path(__file__).resolve().parents[3]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_contract_chen_zhu(capsys, data_dir):
    code, out, _ = run(
        capsys,
        "pose",
        str(data_dir / "chen_zhu2016_table1.csv"),
        "--preset",
        "chen-zhu-2016",
        "--separation",
        "34.5",
        "--method",
        "chen-zhu-2016",
        "--format",
        "json",
    )
    assert code == 0
    d = json.loads(out)
    assert set(d) == {
        "method",
        "scanner",
        "R",
        "T",
        "std",
        "rms_residual_input",
        "rms_miss_rad",
        "condition_number",
        "input_sigma",
        "covariance",
        "calibration",
        "excluded",
        "warnings",
        "plausible",
        "implausible_reason",
        "targets",
    }
    assert d["method"] == "chen-zhu-2016" and d["covariance"] is None and d["excluded"] == []
    assert np.asarray(d["R"]).shape == (3, 3) and len(d["T"]) == 3
    assert [t["name"] for t in d["targets"]] == [str(k) for k in range(1, 13)]
    for t in d["targets"]:
        assert set(t) == {"name", "residual_input", "residual_mm", "point_error_mm", "outlier_sigma", "outlier"}
        assert len(t["residual_input"]) == 2 and t["outlier"] is False


def test_json_ml_names_the_outlier(capsys, data_dir):
    code, out, _ = run(
        capsys, "pose", str(data_dir / "zeng1996_table2_simulated.csv"), "--preset", "zeng-1996", "--format", "json"
    )
    d = json.loads(out)
    assert code == 0 and d["method"] == "ml" and d["excluded"] == ["5"]
    assert np.asarray(d["covariance"]).shape == (6, 6)
    np.testing.assert_allclose(d["T"], [5000, 8000, 10000], atol=0.01)
    five = next(t for t in d["targets"] if t["name"] == "5")
    assert five["outlier"] and five["residual_mm"] > 10
    # for ml, the point error is the distance to the posed ray
    for t in d["targets"]:
        assert t["point_error_mm"] == pytest.approx(t["residual_mm"], abs=1e-9)


def test_text_table(capsys, data_dir):
    code, out, _ = run(capsys, "pose", str(data_dir / "zeng1996_table2_simulated.csv"), "--preset", "zeng-1996")
    assert code == 0
    assert "method: ml" in out and "T (mm):" in out and "excluded from the fit: 5" in out
    assert len([line for line in out.splitlines() if "OUTLIER" in line]) == 1


def test_scanner_file_option(capsys, data_dir, tmp_path):
    path = tmp_path / "head.toml"
    Scanner.from_preset("chen-zhu-2016", separation_mm=34.5).save(path)
    code, out, _ = run(
        capsys,
        "pose",
        str(data_dir / "chen_zhu2016_table1.csv"),
        "--scanner",
        str(path),
        "--format",
        "json",
        "--no-outliers",
    )
    assert code == 0 and json.loads(out)["excluded"] == []


def test_errors_are_reported_not_raised(capsys, data_dir, tmp_path):
    bad = tmp_path / "t.csv"
    bad.write_text("name,x,y,z,vx,vy\nA,1,2,3,0.1,0.2\nB,1,2,x,0.1,0.2\n")
    code, _, err = run(capsys, "pose", str(bad), "--preset", "zeng-1996")
    assert code == 1 and "t.csv:3: column 'z' is not a number: 'x'" in err
    code, _, err = run(
        capsys, "pose", str(data_dir / "chen_zhu2016_table1.csv"), "--scanner", str(tmp_path / "missing.toml")
    )
    assert code == 1 and "missing.toml: no such scanner file" in err
    few = tmp_path / "few.csv"
    few.write_text("name,x,y,z,vx,vy\nA,0,0,0,0,0\nB,1,0,0,1,0\nC,0,1,0,0,1\n")
    code, _, err = run(capsys, "pose", str(few), "--preset", "zeng-1996")
    assert code == 1 and "at least 4 registration targets; got 3" in err
    nr = tmp_path / "noranges.csv"
    nr.write_text((data_dir / "zeng1996_table2_simulated.csv").read_text())
    code, _, err = run(capsys, "pose", str(nr), "--preset", "zeng-1996", "--method", "chen-zhu-2016")
    assert code == 1 and "needs initial_ranges" in err
    with pytest.raises(SystemExit):
        main(["pose", str(nr)])  # neither --preset nor --scanner


def test_console_entry_point_runs_as_a_module(data_dir):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli",
            "pose",
            str(data_dir / "chen_zhu2016_table1.csv"),
            "--preset",
            "chen-zhu-2016",
            "--separation",
            "34.5",
            "--format",
            "json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert json.loads(out.stdout)["method"] == "ml"


def test_a_subcommand_whose_extra_is_missing_says_what_to_install():
    # pymodbus is blocked in a child interpreter: `sldv scan` must name the extra, whatever its options
    code = (
        "import sys; sys.modules['pymodbus'] = None\n"
        "from sldv_core.cli import main\n"
        "sys.exit(main(['scan', 'list.csv', '--out', 'x.sldv', '--placement', 'P1']))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 2
    assert "install it with: pip install 'sldv[modbus]'" in out.stderr
