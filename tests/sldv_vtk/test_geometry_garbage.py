"""STL/OBJ/PLY/VTK garbage read through VTK: one FileFormatError line, and VTK's own logger says nothing."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("vtkmodules")

from sldv_core import FileFormatError, read_geometry  # noqa: E402

GARBAGE = bytes((k * 37 + 11) % 256 for k in range(3000))


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".vtk", ".vtp", ".vtu"])
def test_garbage_mesh_file_is_one_line_on_the_command_line(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(GARBAGE)
    with pytest.raises(FileFormatError) as err:
        read_geometry(path)
    assert str(err.value) == f"{path}: no points could be read (damaged, empty, or not a {suffix} file)"
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    r = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "geometry", path.name],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (r.returncode, r.stderr) == (
        1,
        f"sldv geometry: error: garbage{suffix}: no points could be read (damaged, empty, or not a {suffix} file)\n",
    )
