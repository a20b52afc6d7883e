"""The ``sldv`` command line: one subcommand per module of this package.

Each subcommand module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. A module whose optional dependency is missing still shows
in ``--help`` and says what to install when used.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..exceptions import SLDVError

__all__ = ["main", "build_parser"]

# (module, name, help, extra needed when its import fails)
_SUBCOMMANDS = [
    ("pose", "pose", "estimate a head pose from a registration-target CSV file", None),
    ("plan", "plan", "plan head placements for a structure: coverage, conditioning and predicted uncertainty", None),
    ("demo", "demo", "run a whole campaign on the simulated rig (registration, aiming, scan, fusion, report)", None),
    ("controller_sim", "controller-sim", "simulated scanner/LDV controller (Modbus TCP or RTU server)", "modbus"),
    ("scan", "scan", "scan a head's scan list through the Modbus controller (resumable)", "modbus"),
    ("register_targets", "register-targets", "record mirror feedback on registration targets", "modbus"),
    ("geometry", "geometry", "read a structure geometry file (UFF/UNV, STL, OBJ, PLY, VTK) and print what it holds", None),
]


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``sldv`` parser; with ``only``, just that subcommand's module is imported (fast start)."""
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="sldv",
        description="Scanning laser Doppler vibrometer toolkit: poses, aiming, 3D fusion, campaigns.",
    )
    parser.add_argument("--version", action="version", version=f"sldv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module, name, help_, extra in _SUBCOMMANDS:
        if only is not None and name != only:
            sub.add_parser(name, help=help_)
            continue
        try:
            mod = importlib.import_module(f"{__name__}.{module}")
        except ImportError as exc:
            p = sub.add_parser(name, help=f"{help_} (needs: pip install 'sldv[{extra}]')", add_help=False)
            p.add_argument("rest", nargs=argparse.REMAINDER)  # say what is missing whatever the options
            p.set_defaults(func=_missing(name, extra, exc))
            continue
        p = sub.add_parser(name, help=help_, description=getattr(mod, "__doc__", None),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def _missing(name, extra, exc):
    def run(args):
        print(f"sldv {name}: a dependency is missing ({exc}); install it with: pip install 'sldv[{extra}]'",
              file=sys.stderr)
        return 2

    return run


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    names = {name for _, name, _, _ in _SUBCOMMANDS}
    parser = build_parser(argv[0] if argv and argv[0] in names else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return run_command(args.command, args.func, args)


def run_command(name: str, func, args) -> int:
    """Run a subcommand: SLDVErrors become one line on stderr and exit status 1, not a traceback."""
    try:
        return int(func(args) or 0)
    except SLDVError as exc:
        print(f"sldv {name}: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print(f"sldv {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
