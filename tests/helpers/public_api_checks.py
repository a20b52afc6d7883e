"""The checks of a package's public API: numpydoc's validator and type hints (shared by the test modules).

``tests/sldv_core/test_public_api_docs.py`` introduced them for ``sldv_core``; these are the
same checks, for any list of modules, so that a plugin's test applies exactly them:
every class and function named in a module's ``__all__`` is checked, with the public
methods and properties of those classes, by ``numpydoc.validate``, leaving out, as
scipy does, ``SA01`` (See Also), ``ES01`` (extended summary) and ``EX01`` (Examples).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterable
from typing import Any

EXCLUDED_CHECKS = frozenset({"SA01", "ES01", "EX01"})


def public_objects(modnames: Iterable[str]) -> list[tuple[str, Any]]:
    """(qualified name, object) for every public class, function, method and property of the modules."""
    seen: set[str] = set()
    found = []
    for modname in modnames:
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


def numpydoc_errors(qual: str) -> list[str]:
    """numpydoc's complaints about the docstring of ``qual``, but the excluded checks."""
    from numpydoc.validate import validate

    return [f"{code}: {msg}" for code, msg in validate(qual)["errors"] if code not in EXCLUDED_CHECKS]


def _function_of(obj: Any) -> Any:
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


def missing_type_hints(obj: Any) -> list[str]:
    """The parameters (and ``"return"``) of a function, method, property or class's ``__init__`` with no hint."""
    func = _function_of(obj)
    if func is None:
        return []
    sig = inspect.signature(func)
    missing = [
        name
        for name, p in sig.parameters.items()
        if name not in ("self", "cls") and p.annotation is inspect.Parameter.empty
    ]
    if func.__name__ != "__init__" and sig.return_annotation is inspect.Signature.empty:
        missing.append("return")
    return missing
