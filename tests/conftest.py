"""Shared fixtures. Kept free of optional dependencies: Debian's python3 runs tests/sldv_core with it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


def pytest_addoption(parser):
    # setup.cfg names pytest-pyvista's image cache; where that plugin is absent (Debian's python3 runs
    # tests/sldv_core without it) the key is declared here, so pytest does not warn about it.
    try:
        import pytest_pyvista  # noqa: F401
    except ImportError:
        parser.addini("image_cache_dir", "pytest-pyvista's image cache (unused without pytest-pyvista)")


@pytest.fixture
def data_dir() -> Path:
    return DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)
