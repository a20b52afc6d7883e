"""Every `sldv` path that cannot do its job ends in one line on stderr and a non-zero exit, never a traceback.

Table-driven over the commands that need no extra (`pose`, `demo`); the Modbus
commands have the same table in tests/sldv_core/modbus/test_cli_errors.py. The missing
extra is tried in a child interpreter that blocks pymodbus.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from sldv_core.cli import main

ROOT = Path(__file__).resolve().parents[3]
DATA = Path(__file__).resolve().parents[2] / "data"
CHEN = str(DATA / "chen_zhu2016_table1.csv")


@pytest.fixture
def place(tmp_path):
    """A folder with a sub-folder ``d`` and a plain file ``f``."""
    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x\n")
    return tmp_path


def one_line_error(capsys, argv, cwd):
    old = os.getcwd()
    os.chdir(cwd)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse refused an option's value (a usage error: exit status 2)
        code = exc.code
    finally:
        os.chdir(old)
    out, err = capsys.readouterr()
    assert code != 0, (argv, out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return code, err


CASES = [
    # a folder where a file is expected
    (["pose", "d", "--preset", "chen-zhu-2016"], "sldv pose: error: d: is a folder, not a targets file"),
    (["pose", CHEN, "--scanner", "d"], "sldv pose: error: d: is a folder, not a scanner file"),
    # missing, unreadable, not text, garbage
    (["pose", "nope.csv", "--preset", "chen-zhu-2016"], "sldv pose: error: nope.csv: no such targets file"),
    (
        ["pose", "f/x.csv", "--preset", "chen-zhu-2016"],
        "sldv pose: error: f/x.csv: no such targets file (a part of the path is not a folder)",
    ),
    (["pose", "f", "--preset", "chen-zhu-2016"], "sldv pose: error: f:1: header must be name,x,y,z,vx,vy[,range0]"),
    (["pose", CHEN, "--scanner", "f"], "sldv pose: error: f: not valid TOML"),
    # bad numbers
    (
        ["pose", CHEN, "--preset", "chen-zhu-2016", "--separation", "-3"],
        "sldv pose: error: argument --separation: must be a number > 0 mm; got -3",
    ),
    (
        ["pose", CHEN, "--preset", "chen-zhu-2016", "--input-sigma", "-1"],
        "sldv pose: error: argument --input-sigma: must be a number > 0 scanner input units; got -1",
    ),
    (
        ["pose", CHEN, "--preset", "chen-zhu-2016", "--calibrate", "gain_x,gain_x"],
        "sldv pose: error: --calibrate: calibration parameter gain_x is named twice",
    ),
    (
        ["pose", CHEN, "--preset", "chen-zhu-2016", "--calibrate", "gain"],
        "sldv pose: error: --calibrate: unknown calibration parameter 'gain'",
    ),
    # demo: --out an existing file or a folder that cannot be created, negative --seed
    (
        ["demo", "--out", "f", "--points", "5", "--quiet"],
        "sldv demo: error: f: cannot be the output folder: it is an existing file",
    ),
    (
        ["demo", "--out", "f/sub", "--points", "5", "--quiet"],
        "sldv demo: error: f/sub: cannot create the output folder: a part of the path is not a folder",
    ),
    (
        ["demo", "--seed", "-1", "--out", "o", "--points", "5", "--quiet"],
        "sldv demo: error: argument --seed: must be an integer >= 0; got -1",
    ),
    (
        ["demo", "--points", "0", "--out", "o", "--quiet"],
        "sldv demo: error: argument --points: must be an integer in 1..100000; got 0",
    ),
    # geometry
    (["geometry", "d"], "sldv geometry: error: d: is a directory, not a geometry file"),
    (["geometry", "nope.stl"], "sldv geometry: error: nope.stl: no such file"),
    (["geometry", "f"], "sldv geometry: error: f: unknown geometry file type"),
]


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_cli_error_paths_are_one_line(capsys, place, argv, message):
    code, err = one_line_error(capsys, argv, place)
    assert code == (2 if ": error: argument --" in message else 1)
    assert err.startswith(message), err


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    """A small finished campaign (the demo's), for the commands that take one."""
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--points", "12", "--quiet", "--no-picture"]) == 0
    (out / "plate.obj").write_text("v 0 0 0\nv 300 0 0\nv 300 200 0\nv 0 200 0\nf 1 2 3\nf 1 3 4\n")
    return out / "campaign.sldv"


GEOMETRY = "{G}"  # an OBJ plate, written by campaign_file: sldv_core reads it alone (UFF needs pyuff)
CAMPAIGN_CASES = [
    (["info", "d"], "sldv info: error: d: is a directory, not a campaign file"),
    (["info", "nope.sldv"], "sldv info: error: nope.sldv: no such campaign file"),
    (["info", "f"], "sldv info: error: f: "),
    (["report", "{C}", "--out", "d"], "sldv report: error: d: is a folder; give the report's name"),
    (["report", "{C}", "--out", "f/x.txt"], "sldv report: error: f/x.txt: cannot write the report: f is not a folder"),
    (["fuse", "d"], "sldv fuse: error: d: is a directory, not a campaign file"),
    (["fuse", "{C}", "--min-heads", "-1"], "sldv fuse: error: argument --min-heads: must be an integer >= 3; got -1"),
    (
        ["fuse", "{C}", "--lines-per-block", "0"],
        "sldv fuse: error: argument --lines-per-block: must be an integer >= 1; got 0",
    ),
    (["fuse", "{C}", "--placements", "X"], "sldv fuse: error: no placement 'X' in this campaign"),
    (["aim", "d", "--placement", "P1", "--out", "s.csv"], "sldv aim: error: d: is a directory, not a campaign file"),
    (["aim", "{C}", "--placement", "P1", "--out", "d"], "sldv aim: error: d: is a folder; give the scan list's name"),
    (["aim", "{C}", "--placement", "nope", "--out", "s.csv"], "sldv aim: error: no placement 'nope' in this campaign"),
    (
        ["campaign", "new", "d", "--geometry", GEOMETRY, "--points-from-nodes"],
        "sldv campaign: error: d: is a directory",
    ),
    (
        ["campaign", "new", "f/x.sldv", "--geometry", GEOMETRY, "--points-from-nodes"],
        "sldv campaign: error: f",
    ),  # the campaign store words this one itself
    (
        ["campaign", "new", "n.sldv", "--geometry", "d", "--points-from-nodes"],
        "sldv campaign: error: d: is a directory, not a geometry file",
    ),
    (
        ["campaign", "new", "n.sldv", "--geometry", GEOMETRY, "--grid", "-5"],
        "sldv campaign new: error: argument --grid: must be a number > 0 mm; got -5",
    ),
    (
        ["campaign", "add-placement", "{C}", "--id", "P9", "--targets", "d", "--preset", "chen-zhu-2016"],
        "sldv campaign: error: d: is a folder, not a targets file",
    ),
    (
        ["campaign", "add-placement", "{C}", "--id", "P9", "--targets", CHEN, "--scanner", "d"],
        "sldv campaign: error: d: is a folder, not a scanner file",
    ),
    (["plan", "--geometry", "d", "--points-from-nodes"], "sldv plan: error: d: is a directory, not a geometry file"),
    (["plan", "--geometry", GEOMETRY, "--points", "d"], "sldv plan: error: d: is a directory, not a points file"),
    (
        ["plan", "--geometry", GEOMETRY, "--points-from-nodes", "--heads", "-1"],
        "sldv plan: error: argument --heads: must be an integer in 3..100; got -1",
    ),
]


@pytest.mark.parametrize("argv, message", CAMPAIGN_CASES, ids=[" ".join(c[0][:3]) for c in CAMPAIGN_CASES])
def test_campaign_command_error_paths_are_one_line(capsys, place, campaign_file, argv, message):
    before = campaign_file.read_bytes()
    subst = {"{C}": str(campaign_file), "{G}": str(campaign_file.parent / "plate.obj")}
    argv = [subst.get(a, a) for a in argv]
    code, err = one_line_error(capsys, argv, place)
    assert code == (2 if ": error: argument --" in message else 1)
    assert err.startswith(message), err
    assert campaign_file.read_bytes() == before  # a refused command leaves the campaign as it was
    assert sorted(p.name for p in place.iterdir()) == ["d", "f"] and list((place / "d").iterdir()) == []


@pytest.fixture
def unprivileged(tmp_path_factory):
    """``run(argv, cwd) -> CompletedProcess``: `sldv` as the user "nobody" when the tests run as root.

    Root reads and writes whatever the modes say, so permission errors are tried
    by a user they apply to: Debian's python3 runs a world-readable copy of sldv_core.
    """
    if os.geteuid() != 0:

        def run(argv, cwd):
            return subprocess.run(
                [sys.executable, "-m", "sldv_core.cli", *argv],
                capture_output=True,
                text=True,
                cwd=cwd,
                env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
            )

        return run
    base = Path(tempfile.mkdtemp(prefix="sldv-nobody-"))
    shutil.copytree(ROOT / "sldv_core", base / "pkg" / "sldv_core", ignore=shutil.ignore_patterns("__pycache__"))
    for dirpath, dirnames, filenames in os.walk(base):
        os.chmod(dirpath, 0o755)
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o644)

    def run(argv, cwd):
        return subprocess.run(
            [
                "setpriv",
                "--reuid=nobody",
                "--regid=nogroup",
                "--clear-groups",
                "/usr/bin/python3",
                "-m",
                "sldv_core.cli",
                *argv,
            ],
            capture_output=True,
            text=True,
            cwd=cwd,
            env={"PYTHONPATH": str(base / "pkg"), "PATH": "/usr/bin:/bin"},
        )

    run.base = base
    yield run
    shutil.rmtree(base)


@pytest.fixture
def open_place(unprivileged):
    """A world-traversable folder for the unprivileged runs."""
    d = Path(tempfile.mkdtemp(prefix="sldv-place-"))
    d.chmod(0o755)
    yield d
    for dirpath, dirnames, filenames in os.walk(d):
        os.chmod(dirpath, 0o755)
    shutil.rmtree(d)


def test_unreadable_targets_file(unprivileged, open_place):
    locked = open_place / "locked.csv"
    locked.write_text(Path(CHEN).read_text())
    locked.chmod(0)
    r = unprivileged(["pose", "locked.csv", "--preset", "chen-zhu-2016"], open_place)
    assert r.returncode == 1
    assert r.stderr == "sldv pose: error: locked.csv: cannot read the targets file: permission denied\n"


def test_unwritable_demo_folder(unprivileged, open_place):
    ro = open_place / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    r = unprivileged(["demo", "--out", "ro/out", "--points", "5", "--quiet"], open_place)
    assert r.returncode == 1, r.stderr
    assert r.stderr == "sldv demo: error: ro/out: cannot create the output folder: permission denied\n"
    r = unprivileged(["demo", "--out", "ro", "--points", "5", "--quiet"], open_place)
    assert r.returncode == 1, r.stderr
    assert r.stderr == "sldv demo: error: ro: cannot write into the output folder: permission denied\n"


BLOCK = "import sys; sys.modules['pymodbus'] = None\nfrom sldv_core.cli import main\nsys.exit(main(sys.argv[1:]))\n"


@pytest.mark.parametrize(
    "argv",
    [
        ["controller-sim"],
        ["controller-sim", "--help"],
        ["controller-sim", "--port", "5020"],
        ["controller-sim", "-h", "--rig", "mini"],
        ["scan", "--help"],
        ["scan", "list.csv", "--out", "x.sldv"],
        ["scan", "--port", "1"],
        ["register-targets", "-h"],
        ["register-targets", "--target", "A", "0", "0", "0"],
    ],
)
def test_a_subcommand_whose_extra_is_missing_says_what_to_install_whatever_its_options(argv):
    r = subprocess.run(
        [sys.executable, "-c", BLOCK, *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr == (
        f"sldv {argv[0]}: needs the package 'pymodbus', which is not installed; "
        "install it with: pip install 'sldv[modbus]'\n"
    )


def test_help_lists_a_command_whose_extra_is_missing():
    r = subprocess.run(
        [sys.executable, "-c", BLOCK, "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 0
    assert "(needs: pip install 'sldv[modbus]')" in " ".join(r.stdout.split())  # argparse wraps the help


@pytest.mark.parametrize(
    "module, name", [("controller_sim", "controller-sim"), ("scan", "scan"), ("register_targets", "register-targets")]
)
def test_a_subcommand_run_alone_says_what_to_install_too(module, name):
    # python -m sldv_core.cli.<module> --help, with pymodbus blocked
    code = (
        "import sys, runpy; sys.modules['pymodbus'] = None\n"
        f"runpy.run_module('sldv_core.cli.{module}', run_name='__main__', alter_sys=True)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (
        f"sldv {name}: needs the package 'pymodbus', which is not installed; "
        "install it with: pip install 'sldv[modbus]'\n"
    )


def test_ids_options_and_an_empty_fusion_are_refused(tmp_path, capsys):
    # placement ids follow one pattern; --max-incidence is an angle of 0-90; --frequency a positive Hz
    from sldv_core import Campaign, InputError, SimulatedRig
    from sldv_core.validation import check_id

    rig = SimulatedRig.default(seed=0, n_points=6)
    c = Campaign.create(tmp_path / "run.sldv", point_ids=rig.point_ids, points=rig.measurement_points)
    for bad in ("", " P1", "A,B", "P1\n", "x" * 65):
        with pytest.raises(InputError, match="is not valid: use letters, digits"):
            c.add_placement(rig.scanner, pose=rig.heads[0], placement_id=bad)
    assert check_id("P2.left-1") == "P2.left-1"
    assert c.add_placement(rig.scanner, pose=rig.heads[0], placement_id="P1") == "P1"
    c.close()
    argv = ["aim", str(tmp_path / "run.sldv"), "--placement", "P1", "--out", str(tmp_path / "s.csv")]
    with pytest.raises(SystemExit) as exc:  # refused by argparse, before the campaign is opened
        main([*argv, "--max-incidence", "200"])
    assert exc.value.code == 2
    assert "argument --max-incidence: must be a number in [0, 90] degrees; got 200" in capsys.readouterr().err
