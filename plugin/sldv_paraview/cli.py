"""Print where the ParaView plugin is installed and how to load it, and check ParaView's Python.

The plugin ships in the sldv wheel. ParaView's own Python (Debian's python3 for Debian's paraview)
does not see a venv, so it needs numpy and scipy of its own (and pyuff for UFF files); this command
checks that Python and prints the commands that install what is missing.

examples:
  sldv paraview-plugin
  sldv paraview-plugin --path                        # only the plugin file, for scripts
  export PV_PLUGIN_PATH=$(dirname "$(sldv paraview-plugin --path)")
  sldv paraview-plugin --python /opt/paraview/bin/pvpython
"""

from __future__ import annotations

import shutil
import sys

from sldv_core.cli import KNOWN_PLUGIN_COMMANDS

from . import compat_folder, plugin_file, plugin_folder, python_modules

NAME = "paraview-plugin"
HELP = KNOWN_PLUGIN_COMMANDS[NAME].help  # the one text of it, also shown without the plugin

_DEBIAN_PYTHON = "/usr/bin/python3"


def add_arguments(p) -> None:
    p.add_argument("--path", action="store_true", help="print only the plugin file's path")
    p.add_argument(
        "--python",
        metavar="PYTHON",
        help=f"ParaView's Python to check (default: {_DEBIAN_PYTHON}, Debian's paraview runs it)",
    )


def run(args) -> int:
    path = plugin_file()
    if not path.is_file():  # a broken installation: say so rather than print a path that is not there
        print(f"sldv paraview-plugin: error: the plugin file {path} is missing; reinstall sldv", file=sys.stderr)
        return 1
    if args.path:
        print(path)
        return 0
    print(f"ParaView plugin: {path}")
    print("  GUI: Tools > Manage Plugins > Load New..., pick that file (tick Auto Load to keep it)")
    print(f"  GUI, pvpython and pvbatch: export PV_PLUGIN_PATH={plugin_folder()}")
    print(f'  or in a pvpython/pvbatch script: LoadPlugin("{path}", ns=globals())')
    print(f"Debian 12's ParaView 5.11 on Python 3.11 also needs: export PYTHONPATH={compat_folder()}")
    python = args.python or _DEBIAN_PYTHON
    if shutil.which(python) is None:
        print(f"ParaView's Python {python} is not here: check that it imports numpy and scipy (and pyuff for UFF)")
        return 0
    try:
        checks = python_modules(python)
    except OSError as exc:
        print(f"sldv paraview-plugin: error: cannot run {python}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(f"ParaView's Python ({python}):")
    for c in checks:
        print(f"  {c.module:6s} {c.version or 'MISSING'}  ({c.needed_for})")
    apt = [c.install.split(": ")[1] for c in checks if c.version is None and c.install.startswith("apt")]
    pip = [c.install.split(": ")[1] for c in checks if c.version is None and c.install.startswith("pip")]
    if apt:
        print(f"  install: sudo apt install {' '.join(apt)}")
    if pip:
        # Debian marks its Python externally managed: a user install needs the flag.
        print(f"  install: {python} -m pip install --user --break-system-packages {' '.join(pip)}")
    if not apt and not pip:
        print("  it has everything the plugin needs")
    return 0
