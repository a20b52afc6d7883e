"""Every script in examples/ runs to completion."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


# examples/paraview_*.py are ParaView batch scripts: they run in pvbatch (under xvfb-run: Debian's build
# renders through X), with the getargspec fix that Debian's ParaView 5.11 needs first on PYTHONPATH.
PVBATCH = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", "pvbatch"]


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    cmd = [sys.executable, str(script)]
    if script.name.startswith("paraview_"):
        missing = [t for t in ("pvbatch", "xvfb-run") if shutil.which(t) is None]
        if missing:
            pytest.skip(f"{script.name} needs {', '.join(missing)} (Debian packages paraview, xvfb)")
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "plugin" / "sldv_paraview" / "compat"), str(ROOT)])
        cmd = PVBATCH + [str(script)]
    for _ in range(3):
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
        # Now and then ParaView aborts as the X server makes its window (vtkXOpenGLRenderWindow::
        # CreateAWindow, when two xvfb-run -a start together): the X server, not the example; tried again
        # as tests/paraview/conftest.py does.
        if not (proc.returncode in (-6, 134) and "CreateAWindow" in proc.stdout + proc.stderr):
            break
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
