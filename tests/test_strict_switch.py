"""The switch of ./dev/test: a skip (a missing tool or package) is a failure under SLDV_TEST_STRICT=1."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent

PROBE = """
import pytest

def test_missing_tool():
    pytest.skip("frobnicator required (Debian package frobnicator)")

def test_present():
    assert True
"""
MODULE_SKIP = "import pytest\npytest.importorskip('sldv_no_such_module')\n"


def _run(tmp_path: Path, strict: bool, name: str, text: str) -> subprocess.CompletedProcess:
    shutil.copy(HERE / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k != "SLDV_TEST_STRICT"}
    if strict:
        env["SLDV_TEST_STRICT"] = "1"
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rA", "-c", os.devnull, "--rootdir", str(tmp_path), name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_plain_pytest_skips_with_the_reason(tmp_path):
    out = _run(tmp_path, False, "test_probe.py", PROBE)
    assert out.returncode == 0, out.stdout
    assert "1 passed, 1 skipped" in out.stdout
    assert "frobnicator required (Debian package frobnicator)" in out.stdout


def test_the_switch_turns_a_skip_into_a_failure_that_says_why(tmp_path):
    out = _run(tmp_path, True, "test_probe.py", PROBE)
    assert out.returncode == 1, out.stdout
    assert "1 failed, 1 passed" in out.stdout
    assert "SLDV_TEST_STRICT=1 (./dev/test) runs every part" in out.stdout
    assert "frobnicator required" in out.stdout


def test_the_switch_catches_a_module_skipped_at_collection(tmp_path):
    plain = _run(tmp_path, False, "test_mod.py", MODULE_SKIP)
    assert plain.returncode == 5 and "1 skipped" in plain.stdout  # 5: no test ran, none failed
    out = _run(tmp_path, True, "test_mod.py", MODULE_SKIP)
    assert out.returncode == 2 and "1 error" in out.stdout  # 2: interrupted by a collection error
    assert "SLDV_TEST_STRICT=1 (./dev/test) runs every part" in out.stdout and "sldv_no_such_module" in out.stdout


def test_dev_test_sets_the_switch():
    script = (HERE.parent / "dev" / "test").read_text()
    assert "SLDV_TEST_STRICT=1" in script
