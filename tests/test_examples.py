"""Every script in examples/ runs to completion.

The ParaView batch examples (examples/paraview_*.py) run in tests/sldv_paraview/test_examples_render.py,
where their pictures are checked by their pixels, in one process and under MPI, on an X display of
their own; this module checks that each of them is run there. The notebooks (examples/*.ipynb) are
executed in a Jupyter kernel by tests/sldv_pyvista/test_notebook.py, which checks their outputs; this
module checks that each of them is executed there.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("paraview_"))
PARAVIEW_EXAMPLES = sorted((ROOT / "examples").glob("paraview_*.py"))
NOTEBOOKS = sorted((ROOT / "examples").glob("*.ipynb"))


def test_every_paraview_example_runs_in_the_paraview_tests():
    text = (ROOT / "tests" / "sldv_paraview" / "test_examples_render.py").read_text()
    assert PARAVIEW_EXAMPLES and all(f'"{p.name}"' in text for p in PARAVIEW_EXAMPLES)


def test_every_notebook_is_executed_in_the_notebook_tests():
    text = (ROOT / "tests" / "sldv_pyvista" / "test_notebook.py").read_text()
    assert NOTEBOOKS and all(f'"{p.name}"' in text for p in NOTEBOOKS)


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env
    )
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
