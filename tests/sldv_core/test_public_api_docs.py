"""The public API of ``sldv_core`` follows numpydoc and carries type hints.

Every class and function named in the ``__all__`` of ``sldv_core`` or of one of its
subpackages is checked, with the public methods and properties of those classes,
by numpydoc's own validator (``numpydoc.validate``), as pandas and scipy do.

Three checks are left out, as in scipy's configuration: ``SA01`` (a See Also
section), ``ES01`` (an extended summary) and ``EX01`` (an Examples section).
Examples are required where they teach something, and those are run by
``test_docstrings.py``; a See Also on every accessor would be noise.
"""

from __future__ import annotations

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate", reason="numpydoc is in the [test] extra")

# The checks themselves live in tests/helpers/public_api_checks.py, shared with sldv_pyvista's test.
from public_api_checks import EXCLUDED_CHECKS, missing_type_hints, numpydoc_errors, public_objects

SUBPACKAGES = ("pose", "geometry", "spectra", "aiming", "fusion", "planning", "sim", "campaign", "modbus")

# Subpackages whose docstrings are still being brought to numpydoc (empty when done).
PENDING: frozenset[str] = frozenset()


def _domain(qual: str) -> str:
    # sldv_core.<domain>.<module>... or sldv_core.<module>
    return qual.split(".")[1]


PUBLIC = public_objects(["sldv_core", *(f"sldv_core.{p}" for p in SUBPACKAGES)])


def test_the_check_sees_the_whole_api():
    # A walk that found nothing would pass everything.
    domains = {_domain(q) for q, _ in PUBLIC}
    assert set(SUBPACKAGES) <= domains
    assert len(PUBLIC) > 250
    assert {"SA01", "ES01", "EX01"} == EXCLUDED_CHECKS


@pytest.mark.parametrize("qual", [q for q, _ in PUBLIC if _domain(q) not in PENDING])
def test_numpydoc(qual):
    errors = numpydoc_errors(qual)
    assert not errors, f"{qual}:\n  " + "\n  ".join(errors)


@pytest.mark.parametrize("qual,obj", [(q, o) for q, o in PUBLIC if _domain(q) not in PENDING])
def test_type_hints(qual, obj):
    missing = missing_type_hints(obj)
    assert not missing, f"{qual} has no type hint for: {', '.join(missing)}"


def test_a_bad_docstring_is_caught(tmp_path, monkeypatch):
    # The validator must fail a function whose parameters are undocumented and unhinted.
    (tmp_path / "sldv_badmod.py").write_text('def f(x, y):\n    """do a thing"""\n    return x\n', encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    codes = {code for code, _ in numpydoc_validate.validate("sldv_badmod.f")["errors"]}
    assert {"PR01", "RT01", "SS03"} <= codes
    import sldv_badmod

    with pytest.raises(AssertionError, match="no type hint for: x, y, return"):
        test_type_hints("sldv_badmod.f", sldv_badmod.f)
