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

import importlib
import inspect

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate", reason="numpydoc is in the [test] extra")

SUBPACKAGES = ("pose", "geometry", "aiming", "fusion", "planning", "sim", "campaign", "modbus")
EXCLUDED_CHECKS = frozenset({"SA01", "ES01", "EX01"})

# Subpackages whose docstrings are still being brought to numpydoc (empty when done).
PENDING: frozenset[str] = frozenset()


def _public_objects():
    """(qualified name, object) for every public class, function, method and property."""
    seen: set[str] = set()
    found = []
    for modname in ("sldv_core", *(f"sldv_core.{p}" for p in SUBPACKAGES)):
        module = importlib.import_module(modname)
        for name in module.__all__:
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            qual = f"{obj.__module__}.{obj.__qualname__}"
            if qual in seen:
                continue
            seen.add(qual)
            found.append((qual, obj))
            if inspect.isclass(obj) and not issubclass(obj, BaseException):
                for attr, value in vars(obj).items():
                    if attr.startswith("_"):
                        continue
                    if inspect.isfunction(value) or isinstance(value, (property, classmethod, staticmethod)):
                        found.append((f"{qual}.{attr}", value))
    return found


def _domain(qual: str) -> str:
    # sldv_core.<domain>.<module>... or sldv_core.<module>
    return qual.split(".")[1]


PUBLIC = _public_objects()


def test_the_check_sees_the_whole_api():
    # A walk that found nothing would pass everything.
    domains = {_domain(q) for q, _ in PUBLIC}
    assert set(SUBPACKAGES) <= domains
    assert len(PUBLIC) > 250


@pytest.mark.parametrize("qual", [q for q, _ in PUBLIC if _domain(q) not in PENDING])
def test_numpydoc(qual):
    result = numpydoc_validate.validate(qual)
    errors = [f"{code}: {msg}" for code, msg in result["errors"] if code not in EXCLUDED_CHECKS]
    assert not errors, f"{qual}:\n  " + "\n  ".join(errors)


def _function_of(obj):
    if isinstance(obj, property):
        return obj.fget
    if isinstance(obj, (classmethod, staticmethod)):
        return obj.__func__
    if inspect.isclass(obj):
        # exceptions keep BaseException's signature; dataclasses annotate their fields
        if issubclass(obj, BaseException) or "__init__" not in vars(obj):
            return None
        return obj.__init__
    return obj


@pytest.mark.parametrize("qual,obj", [(q, o) for q, o in PUBLIC if _domain(q) not in PENDING])
def test_type_hints(qual, obj):
    func = _function_of(obj)
    if func is None:
        return
    sig = inspect.signature(func)
    missing = [
        name
        for name, p in sig.parameters.items()
        if name not in ("self", "cls") and p.annotation is inspect.Parameter.empty
    ]
    if func.__name__ != "__init__" and sig.return_annotation is inspect.Signature.empty:
        missing.append("return")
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
