"""The public API of ``sldv_pyvista`` follows numpydoc and carries type hints.

The checks of ``tests/sldv_core/test_public_api_docs.py`` (``tests/helpers/public_api_checks.py``),
applied to the names in ``sldv_pyvista.__all__``, with the public methods and properties
of its classes.
"""

from __future__ import annotations

import pytest

pytest.importorskip("numpydoc.validate", reason="numpydoc is in the [test] extra")
pytest.importorskip("pyvista")

from public_api_checks import missing_type_hints, numpydoc_errors, public_objects

import sldv_pyvista

PUBLIC = public_objects(["sldv_pyvista"])


def test_the_check_sees_the_whole_api():
    # A walk that found nothing would pass everything.
    names = {q.rsplit(".", 1)[-1] for q, _ in PUBLIC}
    assert {n for n in sldv_pyvista.__all__ if n != "SCALAR_NAME"} <= names
    assert {"add_structure", "add_ods", "animate_ods", "register", "fuse", "units", "warp_ods"} <= names
    assert len(PUBLIC) > 30


@pytest.mark.parametrize("qual", [q for q, _ in PUBLIC])
def test_numpydoc(qual):
    errors = numpydoc_errors(qual)
    assert not errors, f"{qual}:\n  " + "\n  ".join(errors)


@pytest.mark.parametrize("qual,obj", PUBLIC)
def test_type_hints(qual, obj):
    missing = missing_type_hints(obj)
    assert not missing, f"{qual} has no type hint for: {', '.join(missing)}"


def test_a_bad_docstring_is_caught(tmp_path, monkeypatch):
    # The shared checks must fail a function whose parameters are undocumented and unhinted.
    (tmp_path / "sldv_pv_badmod.py").write_text('def f(x, y):\n    """do a thing"""\n    return x\n', encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    codes = {e.split(":")[0] for e in numpydoc_errors("sldv_pv_badmod.f")}
    assert {"PR01", "RT01", "SS03"} <= codes
    import sldv_pv_badmod

    assert missing_type_hints(sldv_pv_badmod.f) == ["x", "y", "return"]
