"""Where sldv's ParaView plugin is installed, and what ParaView's own Python needs to load it.

The plugin itself (``plugins/SLDVPlugin.py``) and Debian 12's ParaView 5.11 fix
(``compat/sitecustomize.py``) ship as package data: ParaView loads the plugin by its path, and it
finds ``sldv_core`` and ``sldv_vtk`` beside it. Nothing here imports ParaView or VTK.

Examples
--------
>>> plugin_file().name
'SLDVPlugin.py'
>>> plugin_folder() == plugin_file().parent
True
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

__all__ = ["plugin_file", "plugin_folder", "compat_folder", "python_modules", "NEEDED_MODULES", "ModuleCheck"]

_HERE = Path(__file__).resolve().parent

#: What ParaView's Python must import for the plugin: ``(module, what for, Debian package or pip name)``.
NEEDED_MODULES = (
    ("numpy", "everything", "apt: python3-numpy"),
    ("scipy", "pose estimation and fusion", "apt: python3-scipy"),
    ("pyuff", "the UFF/UNV reader only", "pip: pyuff"),
)


def plugin_file() -> Path:
    """The plugin file to load: Tools > Manage Plugins > Load New, or ``LoadPlugin(path, ns=globals())``."""
    return _HERE / "plugins" / "SLDVPlugin.py"


def plugin_folder() -> Path:
    """The folder to put on ``PV_PLUGIN_PATH``: it holds the plugin file and nothing else."""
    return plugin_file().parent


def compat_folder() -> Path:
    """The folder to put first on ``PYTHONPATH`` for Debian's ParaView 5.11 on Python 3.11.

    It holds a ``sitecustomize.py`` that restores ``inspect.getargspec``, which ParaView 5.11's
    Python-plugin support still imports; ParaView 5.12 and later do not need it.
    """
    return _HERE / "compat"


@dataclass(frozen=True)
class ModuleCheck:
    """Whether one module imports in a given Python: its name, version (None when missing) and use."""

    module: str
    version: str | None
    needed_for: str
    install: str


def python_modules(python: str, *, timeout_s: float = 60.0) -> list[ModuleCheck]:
    """Which of :data:`NEEDED_MODULES` the interpreter ``python`` imports (run as a subprocess).

    Parameters
    ----------
    python : str
        Path of ParaView's Python (Debian: ``/usr/bin/python3``).
    timeout_s : float
        For the whole check.

    Returns
    -------
    list of ModuleCheck
        In the order of :data:`NEEDED_MODULES`.

    Raises
    ------
    OSError
        ``python`` cannot be run.
    """
    probe = (
        "import importlib\n"
        f"for name in {[m for m, _, _ in NEEDED_MODULES]!r}:\n"
        "    try:\n"
        "        print(name, getattr(importlib.import_module(name), '__version__', '?'))\n"
        "    except Exception:\n"
        "        print(name, '-')\n"
    )
    out = subprocess.run([python, "-c", probe], capture_output=True, text=True, timeout=timeout_s, check=False)
    found = dict(line.split(" ", 1) for line in out.stdout.splitlines() if " " in line)
    return [ModuleCheck(m, None if found.get(m, "-") == "-" else found[m], why, how) for m, why, how in NEEDED_MODULES]
