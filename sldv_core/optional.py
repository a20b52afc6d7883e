"""Optional dependencies: the one place that imports them, with the message that says how to install them.

sldv_core needs only numpy and scipy. Reading and writing UFF needs pyuff, reading STL, OBJ, PLY and
VTK files needs VTK; a function that needs one calls :func:`import_optional` when it runs, so that
importing sldv_core never pays for them and a missing one is a one-line
:class:`~sldv_core.exceptions.MissingDependencyError` naming the extra to install.

Examples
--------
>>> import_optional("math", purpose="arithmetic").sqrt(4.0)
2.0
>>> import_optional("no_such_module_here", purpose="testing", extra="test")
Traceback (most recent call last):
...
sldv_core.exceptions.MissingDependencyError: testing needs no_such_module_here: pip install 'sldv[test]'
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .exceptions import MissingDependencyError

__all__ = ["import_optional"]


def import_optional(name: str, *, purpose: str, extra: str | None = None, package: str | None = None) -> ModuleType:
    """Import the module ``name`` now, or raise a MissingDependencyError that says how to install it.

    Parameters
    ----------
    name : str
        Module to import (``"pyuff"``, ``"vtkmodules.vtkIOGeometry"``).
    purpose : str
        What needs it, the start of the message (``"reading UFF geometry"``).
    extra : str, optional
        The sldv extra that installs it (``"uff"``, ``"vtk"``); without one the message names
        the module itself.
    package : str, optional
        The name users know it by, when it differs from the module's (``"VTK"`` for ``vtkmodules``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingDependencyError
        When it is not installed: ``"<purpose> needs <package>: pip install ..."``.
    """
    try:
        return importlib.import_module(name)
    except ImportError:
        top = name.split(".")[0]
        how = f"pip install 'sldv[{extra}]'" if extra else f"pip install {top}"
        raise MissingDependencyError(f"{purpose} needs {package or top}: {how}") from None
