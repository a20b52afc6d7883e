"""Every error path of the Modbus commands ends in one line on stderr and a non-zero exit, no traceback.

The same table-driven sweep as tests/sldv_core/cli/test_cli_errors.py, for `sldv scan`,
`sldv register-targets` and `sldv controller-sim`; none of these cases reaches a
controller (each is refused before connecting or serving).
"""

from __future__ import annotations

import os

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.cli import main


@pytest.fixture
def place(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x\n")
    (tmp_path / "sl.csv").write_text("order,point_id,vx,vy\n0,p1,0.5,0.5\n")
    (tmp_path / "twice.csv").write_text("name,x,y,z,x\nA,0,0,0,1\n")
    return tmp_path


CASES = [
    (["scan", "d", "--out", "x.sldv", "--placement", "P"], "sldv scan: error: d: is a folder, not a scan list file"),
    (["scan", "nope.csv", "--out", "x.sldv", "--placement", "P"], "sldv scan: error: nope.csv: no such scan list file"),
    (
        ["scan", "f", "--out", "x.sldv", "--placement", "P"],
        "sldv scan: error: f, line 1: expected header order,point_id,vx,vy; got 'x'",
    ),
    (["scan", "sl.csv", "--out", "d", "--placement", "P"], "sldv scan: error: d: is a folder, not a campaign file"),
    (
        ["scan", "sl.csv", "--out", "none.sldv", "--placement", "P"],
        "sldv scan: error: none.sldv: no such campaign file",
    ),
    (["scan", "sl.csv", "--out", "f", "--placement", "P"], "sldv scan: error: f: "),
    (
        ["scan", "sl.csv", "--out", "f/x.jsonl", "--placement", "P"],
        "sldv scan: error: f/x.jsonl: cannot write the JSON-lines file: f is not a folder",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--port", "70000"],
        "sldv scan: error: argument --port: must be an integer in 1..65535; got 70000",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--port", "0"],
        "sldv scan: error: argument --port: must be an integer in 1..65535; got 0",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--device-id", "300"],
        "sldv scan: error: argument --device-id: must be an integer in 0..255; got 300",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--timeout", "-1"],
        "sldv scan: error: argument --timeout: must be a number > 0 s; got -1",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--retries", "-1"],
        "sldv scan: error: argument --retries: must be an integer >= 0; got -1",
    ),
    (
        ["scan", "sl.csv", "--out", "x.jsonl", "--placement", "P", "--map", "d"],
        "sldv scan: error: cannot read register map d: is a folder, not a register map file",
    ),
    (
        ["register-targets", "--targets", "d", "--out", "t.csv"],
        "sldv register-targets: error: d: is a folder, not a targets file",
    ),
    (
        ["register-targets", "--targets", "twice.csv", "--out", "t.csv"],
        "sldv register-targets: error: twice.csv: column 'x' appears twice in the header",
    ),
    (
        ["register-targets", "--target", "A", "0", "0", "0", "--out", "d"],
        "sldv register-targets: error: d: is a folder; give the targets file's name",
    ),
    (
        ["register-targets", "--target", "A", "0", "0", "0", "--out", "f/t.csv"],
        "sldv register-targets: error: f/t.csv: cannot write the targets file: f is not a folder",
    ),
    (
        ["register-targets", "--target", "A", "0", "0", "0", "--out", "t.csv", "--samples", "0"],
        "sldv register-targets: error: argument --samples: must be an integer in 1..10000; got 0",
    ),
    (
        ["register-targets", "--target", "A", "0", "0", "0", "--out", "t.csv", "--interval", "nan"],
        "sldv register-targets: error: argument --interval: must be a number >= 0 s; got nan",
    ),
    (
        ["register-targets", "--target", "A", "0", "x", "0", "--out", "t.csv"],
        "sldv register-targets: error: target coordinates must be numbers (mm)",
    ),
    (
        ["controller-sim", "--port", "0", "--map", "d"],
        "sldv controller-sim: error: cannot read register map d: is a folder, not a register map file",
    ),
    (
        ["controller-sim", "--port", "70000"],
        "sldv controller-sim: error: argument --port: must be an integer in 0..65535; got 70000",
    ),
    (
        ["controller-sim", "--port", "0", "--exception", "9"],
        "sldv controller-sim: error: --exception must be a Modbus exception code",
    ),
    (
        ["controller-sim", "--port", "0", "--seed", "-1"],
        "sldv controller-sim: error: argument --seed: must be an integer >= 0",
    ),
    (["controller-sim", "--serial", "d", "--port", "1"], "sldv controller-sim: error: --serial replaces TCP"),
]


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(c[0][:4]) for c in CASES])
def test_modbus_cli_error_paths_are_one_line(capsys, place, argv, message):
    old = os.getcwd()
    os.chdir(place)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse refused an option's value (a usage error: exit status 2)
        code = exc.code
    finally:
        os.chdir(old)
    out, err = capsys.readouterr()
    assert code == (2 if ": error: argument --" in message else 1), (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(message), err
    assert not (place / "t.csv").exists()  # nothing written before the refusal
