"""The README's Quick start works as written, right after the README's first command, in a fresh clone.

The repository (its committed HEAD) is cloned into a temporary folder, `./dev/main`
makes the venv there (pip's cache is reused), then each line of the Quick start
block is run in order, as a shell would: `source .venv/bin/activate` puts `sldv`
on the PATH, a line ending in `&` is started in the background (on a port the OS
picks instead of the fixed 5020, which another test run may hold) and `kill %1`
stops that process by its PID.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import socket
import struct
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def quick_start_lines(readme: str) -> list[str]:
    """The command lines of the first code block after '## Quick start' (comments stripped)."""
    section = readme.split("## Quick start", 1)[1]
    block = section.split("```", 2)[1]
    block = block.split("\n", 1)[1] if not block.startswith("\n") else block  # drop the info string (sh)
    lines = []
    for raw in block.splitlines():
        line = re.sub(r"\s+#.*$", "", raw).strip()
        if line:
            lines.append(line)
    return lines


def test_the_quick_start_block_is_found():
    lines = quick_start_lines((ROOT / "README.md").read_text())
    assert lines[0] == "source .venv/bin/activate"
    assert any(line.endswith("&") and "controller-sim" in line for line in lines)
    assert all(line.startswith(("sldv ", "source ", "kill ")) for line in lines)


def _modbus_read_input(port: int) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(struct.pack(">HHHBBHH", 1, 0, 6, 1, 4, 0, 15))
        return s.recv(260)


@pytest.mark.slow
def test_quick_start_runs_as_written_after_dev_main(tmp_path):
    clone = tmp_path / "sldv"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True, timeout=120)
    env = {k: val for k, val in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"  # nothing of this checkout's venv
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    main = subprocess.run(["./dev/main", "--points", "30", "--quiet"], cwd=clone, env=env, capture_output=True,
                          text=True, timeout=1800)
    assert main.returncode == 0, main.stderr[-3000:]
    assert (clone / "sldv-demo-output" / "report.txt").is_file()

    lines = quick_start_lines((clone / "README.md").read_text())
    background = []
    try:
        for line in lines:
            if line == "source .venv/bin/activate":
                env["VIRTUAL_ENV"] = str(clone / ".venv")
                env["PATH"] = f"{clone / '.venv' / 'bin'}:{env['PATH']}"
                continue
            if line.startswith("kill %"):
                job = background[int(line[len("kill %"):]) - 1]
                os.kill(job.pid, signal.SIGTERM)
                job.wait(10)
                continue
            if line.endswith("&"):
                argv = shlex.split(line[:-1])
                argv[argv.index("--port") + 1] = "0"  # the OS picks a free port
                proc = subprocess.Popen(argv, cwd=clone, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
                background.append(proc)
                first = proc.stdout.readline()
                assert first.startswith("listening on 127.0.0.1:"), (first, proc.stderr.read())
                port = int(first.rsplit(":", 1)[1])
                reply = _modbus_read_input(port)
                assert reply[7:9] == bytes([4, 30])  # function 4, 15 registers: the controller answers
                continue
            r = subprocess.run(line, shell=True, executable="/bin/bash", cwd=clone, env=env, capture_output=True,
                               text=True, timeout=900)
            assert r.returncode == 0, (line, r.stderr[-3000:])
            cmd = shlex.split(line)[1]
            if cmd == "pose" and "--format" in line:
                assert json.loads(r.stdout)["excluded"] == ["5"]
            elif cmd == "pose":
                assert r.stdout.splitlines()[1].startswith("method: ml")
            elif cmd == "demo":
                out = clone / shlex.split(line)[shlex.split(line).index("--out") + 1]
                for name in ("campaign.sldv", "campaign.uff", "report.txt", "ods.png"):
                    assert (out / name).is_file(), name
            elif cmd == "scan":
                assert r.stdout.startswith("usage: sldv scan")
        assert background and all(p.poll() is not None for p in background)
    finally:
        for proc in background:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(10)
