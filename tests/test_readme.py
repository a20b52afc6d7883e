"""The README's and docs/' commands work as written, right after the README's first command, in a fresh clone.

The blocks of ``docs/*.md`` run after the README's, in the same session (``docs/guide.md`` first, then
the others by name), under the same rules.

Every fenced block is tagged: ``sh`` blocks are run, in order, in ONE bash session
(``set -e``; a fixed port such as 5020 is replaced by a free one the test picks; a
background ``&`` job is stopped by the block's own ``kill %N``), ``python`` blocks are
run by the clone's venv with the clone as working folder, and ``text`` / ``python
interactive`` blocks are shown only. A block that looks like shell commands and is not
tagged fails the test. The first block (``./dev/main``, ``./dev/test``) is what this test
itself runs first (``./dev/test`` is the suite this test is part of).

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
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def quick_start_lines(readme: str) -> list[str]:
    """The command lines of the first code block after '## Quick start' (comments stripped)."""
    section = readme.split("## Quick start", 1)[1]
    block = fenced_blocks(section)[0][1]
    lines = []
    for raw in block.splitlines():
        line = re.sub(r"\s+#.*$", "", raw).strip()
        if line:
            lines.append(line)
    return lines


FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)
SHELL_WORDS = ("sldv ", "pip ", "./dev/", "source ", "kill ", "python ", "git ", "cd ", "export ", ".venv/")


def fenced_blocks(readme: str) -> list[tuple[str, str]]:
    """(info string, body) of every fenced code block, in order."""
    return [(m.group(1).strip(), m.group(2)) for m in FENCE.finditer(readme)]


def untagged_shell_blocks(readme: str) -> list[str]:
    """Bodies of the blocks after the first that look like shell commands but are tagged neither sh nor text."""
    bad = []
    for info, body in fenced_blocks(readme)[1:]:
        if info.split(" ")[0] in ("sh", "text", "python"):
            continue
        first = next((ln.strip() for ln in body.splitlines() if ln.strip()), "")
        if not info or first.startswith(SHELL_WORDS):
            bad.append(body)
    return bad


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def shell_script(readme: str, port: int) -> str:
    """The ``sh`` blocks as one bash script, fixed 4-5 digit ports replaced by ``port``."""
    blocks = fenced_blocks(readme)
    if blocks and "./dev/main" in blocks[0][1]:
        blocks = blocks[1:]  # the setup block: the fixture ran ./dev/main, and ./dev/test is this suite
    body = "\n".join(b for info, b in blocks if info == "sh")
    body = re.sub(r"(--port\s+|127\.0\.0\.1:)(?!0\b)\d{4,5}\b", lambda m: f"{m.group(1)}{port}", body)
    return (
        "set -euo pipefail\n"
        "trap 'for j in $(jobs -p); do kill -9 $j 2>/dev/null || true; done' EXIT\n"
        "source .venv/bin/activate\n"  # the Install block says it runs in the activated venv
        + body
        # a job the block killed has until 10 s to end; one the block left running fails the run
        + '\nfor _ in $(seq 100); do [ -z "$(jobs -rp)" ] && break; sleep 0.1; done\n'
        'left=$(jobs -rp)\n[ -z "$left" ] || { echo "background jobs left running: $left" >&2; exit 3; }\n'
    )


def documentation(root: Path) -> str:
    """The README, then docs/guide.md, then the other pages of docs/ by name: the text whose blocks run."""
    pages = sorted((root / "docs").glob("*.md"), key=lambda p: (p.name != "guide.md", p.name))
    return "\n".join([(root / "README.md").read_text(), *(p.read_text() for p in pages)])


def python_blocks(readme: str) -> list[str]:
    return [textwrap.dedent(b) for info, b in fenced_blocks(readme) if info == "python"]


def test_every_block_is_tagged_and_the_sh_blocks_hold_the_quick_start():
    readme = (ROOT / "README.md").read_text()
    assert untagged_shell_blocks(readme) == []
    for page in sorted((ROOT / "docs").glob("*.md")):
        # a page has no setup block: every block counts
        assert untagged_shell_blocks("```\n```\n" + page.read_text()) == [], page.name
    script = shell_script(readme, 40123)
    assert "sldv controller-sim --port 40123 &" in script and "5020" not in script
    assert "kill %1" in script
    assert not [ln for ln in script.splitlines() if ln.startswith(("./dev/test", "./dev/main"))]
    assert python_blocks(readme), "the README's python example is run"


def test_untagged_shell_blocks_are_found():
    readme = (
        "```\n./dev/main\n```\n\n```\nsldv info run.sldv\n```\n\n```text\nsldv x\n```\n```console\npip install .\n```\n"
    )
    assert untagged_shell_blocks(readme) == ["sldv info run.sldv\n", "pip install .\n"]


def test_the_quick_start_block_is_found():
    lines = quick_start_lines((ROOT / "README.md").read_text())
    assert lines[0] == "source .venv/bin/activate"
    assert any(line.endswith("&") and "controller-sim" in line for line in lines)
    assert all(line.startswith(("sldv ", "source ", "kill ")) for line in lines)


def _modbus_read_input(port: int) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(struct.pack(">HHHBBHH", 1, 0, 6, 1, 4, 0, 15))
        return s.recv(260)


def _clean_env() -> dict:
    env = {k: val for k, val in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"  # nothing of this checkout's venv
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    return env


def _fresh_clone(tmp_path_factory) -> Path:
    """A fresh clone of this repository's HEAD, right after its ``./dev/main``."""
    clone = tmp_path_factory.mktemp("readme") / "sldv"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True, timeout=120)
    main = subprocess.run(
        ["./dev/main", "--points", "30", "--quiet"],
        cwd=clone,
        env=_clean_env(),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert main.returncode == 0, main.stderr[-3000:]
    assert (clone / "sldv-demo-output" / "report.txt").is_file()
    return clone


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A fresh clone after ``./dev/main``, made once for this module."""
    return _fresh_clone(tmp_path_factory)


@pytest.mark.slow
def test_every_sh_block_runs_in_one_bash_session_and_every_python_block_runs(clone, tmp_path_factory):
    readme = documentation(clone)
    for attempt in range(3):
        r = subprocess.run(
            ["bash", "-c", shell_script(readme, free_port())],
            cwd=clone,
            env=_clean_env(),
            capture_output=True,
            text=True,
            timeout=1800,
        )
        # ParaView now and then aborts as Xvfb makes its window (as tests/sldv_paraview retries): the X
        # server, not the README. The script changes its folder, so a retry starts from a new clone.
        if not (r.returncode != 0 and "CreateAWindow" in r.stderr) or attempt == 2:
            break
        clone = _fresh_clone(tmp_path_factory)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "usage: sldv scan" in r.stdout  # the last command before the kill ran
    assert (clone / "out" / "campaign.sldv").is_file()
    for k, code in enumerate(python_blocks(readme)):
        p = subprocess.run(
            [str(clone / ".venv" / "bin" / "python"), "-c", code],
            cwd=clone,
            env=_clean_env(),
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert p.returncode == 0, (k, code, p.stderr[-3000:])


@pytest.mark.slow
def test_quick_start_runs_as_written_after_dev_main(clone):
    env = _clean_env()
    lines = quick_start_lines((clone / "README.md").read_text())
    background = []
    try:
        for line in lines:
            if line == "source .venv/bin/activate":
                env["VIRTUAL_ENV"] = str(clone / ".venv")
                env["PATH"] = f"{clone / '.venv' / 'bin'}:{env['PATH']}"
                continue
            if line.startswith("kill %"):
                job = background[int(line[len("kill %") :]) - 1]
                os.kill(job.pid, signal.SIGTERM)
                job.wait(10)
                continue
            if line.endswith("&"):
                argv = shlex.split(line[:-1])
                argv[argv.index("--port") + 1] = "0"  # the OS picks a free port
                proc = subprocess.Popen(
                    argv, cwd=clone, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
                )
                background.append(proc)
                first = proc.stdout.readline()
                assert first.startswith("listening on 127.0.0.1:"), (first, proc.stderr.read())
                port = int(first.rsplit(":", 1)[1])
                reply = _modbus_read_input(port)
                assert reply[7:9] == bytes([4, 30])  # function 4, 15 registers: the controller answers
                continue
            r = subprocess.run(
                line,
                shell=True,
                executable="/bin/bash",
                cwd=clone,
                env=env,
                capture_output=True,
                text=True,
                timeout=900,
            )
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
