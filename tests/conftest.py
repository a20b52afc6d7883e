"""Shared fixtures. Kept free of optional dependencies: Debian's python3 runs tests/sldv_core with it.

A test whose tool or package is missing (ParaView, Xvfb, Chromium, mpirun, pymodbus...) skips and
says what to install, so ``pytest`` runs anywhere. ``./dev/test`` sets ``SLDV_TEST_STRICT=1``: then
every skip is a failure, and a green run proves that every part ran.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"

# The tests' shared helpers (uffwriter, public_api_checks) import by name from tests/helpers. Never put
# tests/ itself on sys.path: its folders are named after the packages they test (sldv_vtk, sldv_pyvista...)
# and, having no __init__.py, would be imported as empty namespace packages in their place.
HELPERS = Path(__file__).parent / "helpers"
if str(HELPERS) not in sys.path:
    sys.path.insert(0, str(HELPERS))

#: The switch of ./dev/test: every skip becomes a failure.
STRICT = os.environ.get("SLDV_TEST_STRICT", "") == "1"


def _strict_message(longrepr) -> str:
    reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return f"skipped, but SLDV_TEST_STRICT=1 (./dev/test) runs every part: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if STRICT and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = _strict_message(report.longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    # a module-level importorskip skips the whole module at collection
    outcome = yield
    report = outcome.get_result()
    if STRICT and report.skipped:
        report.outcome = "failed"
        report.longrepr = _strict_message(report.longrepr)


@pytest.fixture
def data_dir() -> Path:
    return DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)
