"""The ``sldv`` command line: one subcommand per module of this package, plus plugin commands.

Each subcommand module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. A module whose optional dependency is missing still shows
in ``--help`` and says what to install when used. Plugins add subcommands
through the entry-point group ``sldv.commands`` (each value a module of the same
shape); the plugin commands sldv knows of (:data:`_PLUGIN_COMMANDS`) show even
when their plugin is not installed, and then say what to install.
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
    (
        "geometry",
        "geometry",
        "read a structure geometry file (UFF/UNV, STL, OBJ, PLY, VTK) and print what it holds",
        None,
    ),
    ("correlate", "correlate", "MAC between a campaign's fused ODS and FE mode shapes (UFF 55/2414)", None),
    ("campaign", "campaign", "create a campaign file (new) and register head placements (add-placement)", None),
    ("aim", "aim", "write a placement's scan list: the visible measurement points, in path order", None),
    ("fuse", "fuse", "fuse the line-of-sight spectra into the 3D ODS, stored in the campaign file", None),
    ("export", "export", "export the stored fused ODS to UFF or CSV", "uff"),
    ("info", "info", "print the state of a campaign file", None),
    ("report", "report", "print the report of a fused campaign (poses, coverage, fusion diagnostics)", None),
]


# Commands that plugins provide through the ``sldv.commands`` entry points: (name, help, extra).
_PLUGIN_COMMANDS = [
    ("view", "open the interactive viewer on a campaign or a geometry file (PyVista)", "pyvista"),
    (
        "register",
        "register a head by clicking targets on the geometry, inputs from the controller (PyVista)",
        "pyvista",
    ),
    ("render", "render a campaign's ODS off-screen: PNG per frequency line, GIF/MP4, HTML (PyVista)", "pyvista"),
]


def _plugin_commands() -> list:
    """(name, help, extra, entry point or None): the known plugin commands, then any other installed ones."""
    from ..plugins import command_entry_points

    eps = command_entry_points()
    known = [(name, help_, extra, eps.pop(name, None)) for name, help_, extra in _PLUGIN_COMMANDS]
    return known + [(name, f"(plugin command from {ep.value})", None, ep) for name, ep in sorted(eps.items())]


def _add_plugin_command(sub, name, help_, extra, ep, only) -> None:
    if only is not None and name != only:
        sub.add_parser(name, help=help_)
        return
    mod, exc = None, None
    if ep is not None:
        try:
            mod = ep.load()
        except ImportError as err:
            exc = err
    if mod is None:
        install = f"pip install 'sldv[{extra}]'" if extra else "install its plugin"
        p = sub.add_parser(name, help=f"{help_} (needs: {install})", add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=_missing(name, extra, exc or "its plugin is not installed"))
        return
    p = sub.add_parser(
        name,
        help=getattr(mod, "HELP", help_),
        description=getattr(mod, "__doc__", None),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mod.add_arguments(p)
    p.set_defaults(func=mod.run)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``sldv`` parser; with ``only``, just that subcommand's module is imported (fast start)."""
    from ..version import __version__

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
        p = sub.add_parser(
            name,
            help=help_,
            description=getattr(mod, "__doc__", None),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    for name, help_, extra, ep in _plugin_commands():
        _add_plugin_command(sub, name, help_, extra, ep, only)
    return parser


def missing_message(name: str, extra: str | None, exc) -> str:
    """The one line a subcommand prints when its optional dependency (or its plugin) is not installed."""
    how = f"pip install 'sldv[{extra}]'" if extra else "install the plugin that provides it"
    if isinstance(exc, ImportError):
        package = (getattr(exc, "name", None) or str(exc)).split(".")[0]
        return f"sldv {name}: needs the package {package!r}, which is not installed; install it with: {how}"
    return f"sldv {name}: {exc}; install it with: {how}"


def _missing(name, extra, exc):
    def run(args):
        print(missing_message(name, extra, exc), file=sys.stderr)
        return 2

    return run


def _missing_dependency(name: str):
    """The "what to install" runner of subcommand ``name`` when it cannot be imported, else None."""
    for module, sub_name, _, extra in _SUBCOMMANDS:
        if sub_name == name and extra is not None:
            try:
                importlib.import_module(f"{__name__}.{module}")
            except ImportError as exc:
                return _missing(name, extra, exc)
    for sub_name, _, extra, ep in _plugin_commands():
        if sub_name == name:
            try:
                ep_ok = ep is not None and ep.load() is not None
            except ImportError as exc:
                return _missing(name, extra, exc)
            if not ep_ok:
                return _missing(name, extra, "its plugin is not installed")
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    names = {name for _, name, _, _ in _SUBCOMMANDS} | {name for name, _, _ in _PLUGIN_COMMANDS}
    if argv and argv[0] in names:
        # a subcommand whose extra (or plugin) is missing says so before argparse sees its options
        # (--help, --port ...): its parser, which would know them, needs that extra
        missing = _missing_dependency(argv[0])
        if missing is not None:
            return missing(None)
    parser = build_parser(argv[0] if argv and argv[0] in names else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return run_command(args.command, args.func, args)


def os_error_message(exc: OSError) -> str:
    """One line for an ``OSError`` that reached the command line: the path meant, and what is wrong with it.

    For a rename (an atomic write's last step) the path meant is the target, not the temporary file.

    Examples
    --------
    >>> import errno
    >>> os_error_message(IsADirectoryError(errno.EISDIR, "Is a directory", ".out.x1.tmp", None, "out"))
    'out: is a folder; give a file name'
    >>> os_error_message(FileExistsError(errno.EEXIST, "File exists", "f"))
    'f: exists and is not a folder (a part of the path is a file)'
    >>> os_error_message(PermissionError(errno.EACCES, "permission denied: this user may not create files in d", "d/f"))
    'd/f: permission denied: this user may not create files in d'
    """
    path = exc.filename2 if exc.filename2 is not None else exc.filename
    what = {
        IsADirectoryError: "is a folder; give a file name",
        FileExistsError: "exists and is not a folder (a part of the path is a file)",
        NotADirectoryError: "a part of the path is not a folder",
        PermissionError: "permission denied",
        FileNotFoundError: "no such file or folder",
    }.get(type(exc), exc.strerror or str(exc))
    if isinstance(exc, PermissionError) and str(exc.strerror or "").startswith("permission denied: "):
        what = exc.strerror  # the library said which folder refused (sldv_core.atomic_file)
    return f"{path}: {what}" if path is not None else what


def one_line(text: str) -> str:
    """``text`` on one line: a line break inside it (a file name can hold one) is shown escaped.

    Examples
    --------
    >>> one_line("a\\nb.csv: no such targets file")
    'a\\\\nb.csv: no such targets file'
    """
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


def run_command(name: str, func, args) -> int:
    """Run a subcommand: SLDVErrors become one line on stderr and exit status 1, not a traceback."""
    try:
        return int(func(args) or 0)
    except SLDVError as exc:
        print(f"sldv {name}: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0
    except OSError as exc:
        # the library turns the file problems it expects into SLDVErrors; this is the backstop
        # for the rest (a disk that fills up, a file removed while in use), still one line
        print(f"sldv {name}: error: {one_line(os_error_message(exc))}", file=sys.stderr)
        return 1
    except MemoryError as exc:  # a campaign bigger than the machine: still one line
        detail = str(exc) or "no more memory could be allocated"
        print(f"sldv {name}: error: {one_line(f'out of memory: {detail}')}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sldv {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
