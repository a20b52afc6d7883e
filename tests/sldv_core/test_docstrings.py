"""Every docstring example in sldv_core runs (modules whose optional dependency is absent are skipped)."""

import doctest
import importlib
import pkgutil

import pytest

import sldv_core


def _modules():
    for info in pkgutil.walk_packages(sldv_core.__path__, "sldv_core."):
        if not info.name.endswith("__main__"):  # importing it would run the command line
            yield info.name


@pytest.mark.parametrize("name", sorted(_modules()))
def test_docstring_examples(name):
    try:
        mod = importlib.import_module(name)
    except ImportError as exc:  # an optional extra (pymodbus, pyuff...) not installed here
        pytest.skip(f"{name} needs {exc.name}")
    result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0
