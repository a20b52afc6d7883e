"""The ParaView plugin as a user who ran ``pip install sldv`` gets it: from the wheel, not the checkout.

The wheel is built from this checkout and installed into a fresh venv of Debian's python3 (its numpy
and scipy, as ParaView's Python has them). ``sldv paraview-plugin`` from that venv names the plugin
inside the venv, and Debian's pvbatch, given only what the command prints (``PV_PLUGIN_PATH`` and the
5.11 fix on ``PYTHONPATH``), loads it and runs sldv_core from the venv, in a folder outside the
checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.paraview

ROOT = Path(__file__).resolve().parents[2]
DEBIAN_PYTHON = "/usr/bin/python3"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv folder, wheel path) of sldv installed from a wheel built from this checkout."""
    work = tmp_path_factory.mktemp("wheel")
    # Built from a copy of the checkout's files (tracked, and new ones not ignored): a build writes
    # build/ and *.egg-info beside its sources, which do not belong in the checkout.
    src = work / "src"
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    )
    for rel in filter(None, listed.stdout.decode().split("\0")):
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(work), str(src)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    wheel = next(work.glob("sldv-*.whl"))
    venv = work / "venv"
    # Debian's python3 with its own numpy 1.24 and scipy 1.10: the packages ParaView's Python has.
    subprocess.run([DEBIAN_PYTHON, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=120)
    inst = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert inst.returncode == 0, inst.stderr[-3000:]
    return venv, wheel


def _sldv(venv: Path, *args: str) -> subprocess.CompletedProcess:
    # PYTHONPATH cleared and a neutral folder: nothing of the checkout can be found
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [str(venv / "bin" / "sldv"), *args], capture_output=True, text=True, timeout=120, cwd=venv, env=env
    )


def test_the_wheel_ships_the_plugin_the_fix_and_the_licence(installed):
    _, wheel = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert "sldv_paraview/plugins/SLDVPlugin.py" in names
    assert "sldv_paraview/compat/sitecustomize.py" in names
    licence = [n for n in names if n.endswith("LICENSE") and ".dist-info/" in n]
    assert licence, names
    text = zipfile.ZipFile(wheel).read(licence[0]).decode()
    assert text.startswith("BSD 3-Clause License")


def test_the_command_names_the_installed_plugin_and_checks_paraviews_python(installed):
    venv, _ = installed
    out = _sldv(venv, "paraview-plugin", "--path")
    assert out.returncode == 0, out.stderr
    path = Path(out.stdout.strip())
    assert path.name == "SLDVPlugin.py" and path.is_file()
    assert venv in path.parents and ROOT not in path.parents
    full = _sldv(venv, "paraview-plugin")
    assert full.returncode == 0, full.stderr
    assert f"export PV_PLUGIN_PATH={path.parent}" in full.stdout
    assert f"export PYTHONPATH={path.parents[1] / 'compat'}" in full.stdout
    # the check runs Debian's python3: these are its own versions (the venv here shares them)
    lines = {
        ln.split()[0]: ln.split()[1]
        for ln in full.stdout.splitlines()
        if ln.startswith("  ") and ln.split()[0] in ("numpy", "scipy", "pyuff")
    }
    vers = subprocess.run(
        [DEBIAN_PYTHON, "-c", "import numpy, scipy; print(numpy.__version__, scipy.__version__)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert lines["numpy"] == vers[0] and lines["scipy"] == vers[1]


def test_a_missing_python_is_said_in_one_line(installed):
    venv, _ = installed
    out = _sldv(venv, "paraview-plugin", "--python", str(venv / "no-such-python"))
    assert out.returncode == 0
    assert "is not here: check that it imports numpy and scipy" in out.stdout
    assert "Traceback" not in out.stdout + out.stderr


def test_pvbatch_loads_the_installed_plugin_with_what_the_command_printed(installed, pv_tools):
    pv_tools.require("pvbatch", "xvfb-run")
    venv, _ = installed
    path = Path(_sldv(venv, "paraview-plugin", "--path").stdout.strip())
    site = next((venv / "lib").glob("python3*/site-packages"))
    script = venv / "check.py"
    script.write_text(
        "from paraview.simple import *\n"
        "import json, sldv_core, sldv_vtk\n"
        "names = dir()\n"
        "print('SLDV-JSON ' + json.dumps({'proxies': [n for n in ('SLDVCampaignReader', 'SLDVUFFReader', 'SLDVPose',"
        " 'SLDVLinesOfSight', 'SLDVFusion') if n in names], 'core': sldv_core.__file__, 'vtk': sldv_vtk.__file__}))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PV_PLUGIN_PATH")}
    env.update(PV_PLUGIN_PATH=str(path.parent), PYTHONPATH=str(path.parents[1] / "compat"))
    proc = subprocess.run(
        [*pv_tools.xvfb_run, "pvbatch", str(script)], capture_output=True, text=True, timeout=300, cwd=venv, env=env
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = pv_tools.json_line(proc)
    assert out["proxies"] == ["SLDVCampaignReader", "SLDVUFFReader", "SLDVPose", "SLDVLinesOfSight", "SLDVFusion"]
    # found beside the plugin in the venv, not in the checkout
    assert Path(out["core"]).parent.parent == site and Path(out["vtk"]).parent.parent == site
    assert json.dumps(out).find(str(ROOT)) < 0
