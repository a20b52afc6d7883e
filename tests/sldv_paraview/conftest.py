"""Running ParaView (pvbatch, pvpython, the GUI) on the SLDV plugin, in subprocesses.

ParaView is a Debian package here (``./dev/test`` installs it as root). Without it a test
skips and says what to install; under ``./dev/test`` (``SLDV_TEST_STRICT=1``) that skip is a
failure, so CI proves that every part ran.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "plugin" / "sldv_paraview" / "plugins" / "SLDVPlugin.py"
COMPAT = ROOT / "plugin" / "sldv_paraview" / "compat"
HERE = Path(__file__).parent
XVFB_RUN = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24"]


def require(*tools: str) -> None:
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(
            f"{', '.join(missing)} required (Debian packages paraview, xvfb, openmpi-bin); "
            "./dev/test installs them as root"
        )


def paraview_env(**extra) -> dict:
    """The environment a user sets for Debian's 5.11: the getargspec fix first on PYTHONPATH."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(COMPAT), str(ROOT)]), **extra)
    env.pop("PV_PLUGIN_PATH", None)
    return env


def json_line(proc: subprocess.CompletedProcess) -> dict:
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("SLDV-JSON ")), None)
    assert line is not None, f"no result (exit {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads(line[len("SLDV-JSON ") :])


@pytest.fixture
def run_checks():
    """``run_checks(check, *args, tool="pvbatch")`` runs pv_plugin_checks.py; returns (json, process).

    Checks that select points need a render view, hence an X display: they get an Xvfb of their own.
    """

    def run(check: str, *args, tool: str = "pvbatch"):
        require(tool)
        cmd = [tool, str(HERE / "pv_plugin_checks.py"), str(PLUGIN), check, *map(str, args)]
        for attempt in range(3):
            with contextlib.ExitStack() as stack:
                env = paraview_env()
                if "selection" in check:
                    env["DISPLAY"] = stack.enter_context(own_xvfb())
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
            # On this shared machine an X connection now and then fails as the window is made (ParaView
            # aborts in vtkXOpenGLRenderWindow::CreateAWindow): that is the X server, not the plugin.
            if not (proc.returncode == -6 and "CreateAWindow" in proc.stderr):
                break
        assert proc.returncode == 0, f"{tool} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
        return json_line(proc), proc

    return run


@pytest.fixture(scope="session")
def demo_campaign(tmp_path_factory) -> Path:
    """A simulated campaign (``sldv demo``), made once per session."""
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "demo", "--out", str(out), "--no-picture", "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert proc.returncode == 0, proc.stderr
    return out / "campaign.sldv"


@pytest.fixture
def plain_csv(tmp_path, data_dir):
    """A targets CSV without '#' comments, as ParaView's CSV reader wants it."""

    def make(name: str = "chen_zhu2016_table1.csv") -> Path:
        lines = [ln for ln in (data_dir / name).read_text().splitlines() if not ln.startswith("#")]
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n")
        return path

    return make


class _Tools:
    """Helpers for the test modules (importable conftest modules are not available with importlib mode)."""

    root = ROOT
    plugin = PLUGIN
    xvfb_run = XVFB_RUN
    require = staticmethod(require)
    env = staticmethod(paraview_env)
    json_line = staticmethod(json_line)


@pytest.fixture
def pv_tools():
    return _Tools


@contextlib.contextmanager
def own_xvfb():
    """An Xvfb server of our own on a free display number (Xvfb picks it: -displayfd); yields ':N'.

    Safer than ``xvfb-run -a`` when other test runs start X servers at the same time: two of those can
    pick the same free number, and the loser's ParaView aborts.
    """
    require("Xvfb")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
        pass_fds=[write_fd],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    number = b""
    with os.fdopen(read_fd, "rb") as pipe:
        while not number.endswith(b"\n"):
            chunk = pipe.read(1)
            if not chunk:
                break
            number += chunk
    try:
        if not number.strip():
            pytest.fail("Xvfb did not start")
        yield f":{int(number)}"
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture
def xvfb_display():
    with own_xvfb() as display:
        yield display
