"""`sldv campaign remove-placement`: asks first (or --yes), removes in one transaction, one-line errors."""

from __future__ import annotations

import os
import pty
import select
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sldv_core.campaign import Campaign
from sldv_core.campaign import _store as store
from sldv_core.cli import main
from sldv_core.sim import SimulatedRig

REPO = Path(__file__).resolve().parents[3]
SCANNER = SimulatedRig.default(n_points=1).scanner
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _campaign(path):
    """P1 and P2, each measured at points a and b, and a stored fusion of P1."""
    c = Campaign.create(path, point_ids=["a", "b"], points=np.eye(3)[:2])
    for _ in range(2):
        pid = c.add_placement(SCANNER)
        c.append_measurements(pid, ["a", "b"], [[1j, 2j], [3j, 4j]], frequency_hz=[1.0, 2.0], inputs=np.zeros((2, 2)))
    w = c.fusion_writer(placement_ids=["P1"], point_ids=["a"], frequency_hz=[1.0, 2.0], point_arrays={}, info={})
    w.write_block(slice(0, 2), {"v": np.ones((1, 2))})
    w.commit()
    c.close()
    os.chmod(path, 0o644)


def _count(path) -> tuple:
    conn = sqlite3.connect(path)
    try:
        return tuple(
            conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]
            for t in ("placements", "measurements", "fusion_runs")
        )
    finally:
        conn.close()


def _sldv(*args, stdin=subprocess.DEVNULL):
    return subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", *map(str, args)],
        stdin=stdin,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )


def _one_line_error(proc) -> str:
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    return proc.stderr.strip()


def test_with_yes_it_removes_and_says_what(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    proc = _sldv("campaign", "remove-placement", path, "--id", "P1", "--yes")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == (
        f"removed placement P1 and its 2 measurements from {path}; the stored fusion used it and was removed: "
        "run `sldv fuse` again"
    )
    assert _count(path) == (1, 2, 0)
    assert list(Campaign.load(path).placements) == ["P2"]


def test_without_a_terminal_it_refuses_and_says_pass_yes(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    err = _one_line_error(_sldv("campaign", "remove-placement", path, "--id", "P1"))
    assert err == (
        f"sldv campaign: error: {path}: would remove placement P1, its pose and its 2 measurements (and the stored "
        "fusion, which used it); stdin is not a terminal to ask: pass --yes to remove it"
    )
    assert _count(path) == (2, 4, 1)


def _on_a_terminal(args, answer: str) -> tuple[int, str]:
    """Run sldv with a real pseudo-terminal as stdin, stdout and stderr; answer its question."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: sldv, on the terminal
        os.environ["PYTHONPATH"] = str(REPO)
        os.execv(sys.executable, [sys.executable, "-m", "sldv_core.cli", *map(str, args)])
    seen = b""
    try:
        while b"[y/N]" not in seen:
            ready, _, _ = select.select([fd], [], [], 60)
            assert ready, seen
            seen += os.read(fd, 1024)
        os.write(fd, answer.encode() + b"\n")
        while True:
            ready, _, _ = select.select([fd], [], [], 60)
            assert ready, seen
            try:
                chunk = os.read(fd, 1024)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    return os.waitstatus_to_exitcode(status), seen.decode().replace("\r\n", "\n")


@pytest.mark.parametrize("answer, removed", [("y", True), ("n", False), ("", False), ("yes", True)])
def test_on_a_terminal_it_asks(tmp_path, answer, removed):
    path = tmp_path / "run.sldv"
    _campaign(path)
    code, text = _on_a_terminal(["campaign", "remove-placement", path, "--id", "P2"], answer)
    assert f"remove placement P2, its pose and its 2 measurements from {path}? [y/N]" in text
    if removed:
        assert code == 0 and f"removed placement P2 and its 2 measurements from {path}" in text
        assert _count(path) == (1, 2, 1)  # the fusion of P1 stays
    else:
        assert code == 1 and f"sldv campaign: nothing removed from {path}" in text
        assert _count(path) == (2, 4, 1)


def test_an_unknown_id_names_it_and_the_ids_there_are(tmp_path):
    path = tmp_path / "run.sldv"
    _campaign(path)
    err = _one_line_error(_sldv("campaign", "remove-placement", path, "--id", "P9", "--yes"))
    assert err == f"sldv campaign: error: {path}: no placement 'P9' (placements: P1, P2); nothing removed"
    assert _count(path) == (2, 4, 1)


def test_a_bad_file_gives_one_line(tmp_path):
    bad = tmp_path / "notes.sldv"
    bad.write_text("not a campaign\n")
    err = _one_line_error(_sldv("campaign", "remove-placement", bad, "--id", "P1", "--yes"))
    assert err.startswith(f"sldv campaign: error: {bad}: ") and "campaign" in err[len("sldv campaign: error: ") :]
    assert bad.read_text() == "not a campaign\n"
    none = tmp_path / "none.sldv"
    err = _one_line_error(_sldv("campaign", "remove-placement", none, "--id", "P1", "--yes"))
    assert err == f"sldv campaign: error: {none}: no such campaign file (create one with `sldv campaign new`)"


_HOLD_LOCK = textwrap.dedent("""
    import sqlite3, sys, time
    conn = sqlite3.connect(sys.argv[1], isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    print("locked", flush=True)
    time.sleep(600)
""")


def test_a_second_writer_holding_the_file_gives_one_line_and_nothing_is_lost(tmp_path, monkeypatch, capsys):
    path = tmp_path / "run.sldv"
    _campaign(path)
    monkeypatch.setattr(store, "BUSY_TIMEOUT_S", 0.2)  # the real 3 x 10 s, shortened
    monkeypatch.setattr(store, "WRITE_ATTEMPTS", 2)
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        code = main(["campaign", "remove-placement", str(path), "--id", "P1", "--yes"])
        out, err = capsys.readouterr()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        holder.stdout.close()
    assert code == 1 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"sldv campaign: error: {path}: another process kept the campaign file locked for 2 x 0.2 s")
    assert _count(path) == (2, 4, 1)


@pytest.fixture()
def shared_dir():
    """A folder another user can read but not write, holding a copy of sldv_core for them."""
    d = Path(tempfile.mkdtemp(prefix="sldv-ro-test-"))
    shutil.copytree(REPO / "sldv_core", d / "sldv_core", ignore=shutil.ignore_patterns("__pycache__"))
    for root, dirs, files in os.walk(d):
        os.chmod(root, 0o755)
        for name in files:
            os.chmod(Path(root) / name, 0o644)
    yield d
    os.chmod(d, 0o755)
    shutil.rmtree(d)


def test_a_file_this_user_may_not_write_gives_one_line_and_is_untouched(shared_dir):
    path = shared_dir / "c.sldv"
    _campaign(path)
    cmd = [sys.executable, "-m", "sldv_core.cli", "campaign", "remove-placement", "c.sldv", "--id", "P1", "--yes"]
    if os.geteuid() == 0:  # root ignores file modes: run as nobody, on Debian's python3
        setpriv = shutil.which("setpriv")
        if not setpriv or not Path("/usr/bin/python3").exists():
            pytest.skip("needs setpriv (util-linux) and /usr/bin/python3 to run as a user who may not write")
        cmd = [setpriv, "--reuid=nobody", "--regid=nogroup", "--clear-groups", "/usr/bin/python3", *cmd[1:]]
    else:
        os.chmod(path, 0o444)
        os.chmod(shared_dir, 0o555)
    try:
        proc = subprocess.run(
            cmd, cwd=shared_dir, capture_output=True, text=True, timeout=120,
            env={"PYTHONPATH": str(shared_dir), "PATH": os.environ.get("PATH", ""), "HOME": str(shared_dir)},
        )  # fmt: skip
    finally:
        os.chmod(shared_dir, 0o755)
        os.chmod(path, 0o644)
    err = _one_line_error(proc)
    assert err == "sldv campaign: error: c.sldv: read-only: this user may not write the campaign file (or its folder)"
    assert _count(path) == (2, 4, 1)
