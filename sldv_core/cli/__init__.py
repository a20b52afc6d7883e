"""The ``sldv`` command line: one subcommand per module of this package, plus plugin commands.

Each subcommand module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``, and, when it needs an extra, ``EXTRA`` (the extra's name) and
``REQUIRES`` (the packages of that extra it imports when it runs). The registry reads
them from the modules listed in :data:`COMMAND_MODULES`; a module imports its heavy
packages only when it runs, so that ``sldv --help`` starts fast. A command whose
packages are missing still shows in ``--help`` and says what to install when used.
Plugins add subcommands through the entry-point group ``sldv.commands`` (each value a
module of the same shape); the plugin commands sldv knows of
(:data:`KNOWN_PLUGIN_COMMANDS`) show even when their plugin is not installed, and then
say what to install. Their help text lives there, and the plugins' modules read it.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass

from ..exceptions import InputError, SLDVError

__all__ = [
    "main",
    "build_parser",
    "note",
    "COMMAND_MODULES",
    "KNOWN_PLUGIN_COMMANDS",
    "PluginCommand",
    "missing_requirement",
    "Parser",
    "Number",
    "number",
    "positive",
    "at_least",
    "between",
]

#: The command modules of this package, in the order ``sldv --help`` lists them.
COMMAND_MODULES = (
    "pose",
    "plan",
    "demo",
    "controller_sim",
    "scan",
    "register_targets",
    "geometry",
    "correlate",
    "campaign",
    "aim",
    "fuse",
    "export",
    "info",
    "report",
)


@dataclass(frozen=True)
class PluginCommand:
    """A command a plugin provides: its help (the one text of it) and the extra that installs the plugin."""

    help: str
    extra: str | None


#: The plugin commands sldv knows of: ``sldv --help`` lists them without importing their plugin.
KNOWN_PLUGIN_COMMANDS = {
    "view": PluginCommand("open the interactive viewer on a campaign or a geometry file (PyVista)", "pyvista"),
    "register": PluginCommand(
        "register a head by clicking targets on the geometry, inputs from the controller (PyVista)", "pyvista"
    ),
    "render": PluginCommand(
        "render a campaign's ODS off-screen: PNG per frequency line, GIF/MP4, HTML (PyVista)", "pyvista"
    ),
    "paraview-plugin": PluginCommand(
        "print the ParaView plugin's path, how to load it, and what ParaView's Python still needs", None
    ),
}


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line (``sldv X: error: ...``), exit status 2.

    The usage text is left out (``sldv X --help`` shows it): a refused option value is one line like
    every other error of sldv.
    """

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def missing_requirement(module) -> ImportError | None:
    """The ImportError of the first package a command module ``REQUIRES`` that is not installed, else None.

    Found without importing the package (``importlib.util.find_spec``), so that listing the
    commands stays fast.
    """
    for name in getattr(module, "REQUIRES", ()):
        if importlib.util.find_spec(name) is None:
            return ImportError(f"No module named {name!r}", name=name)
    return None


def _command_modules() -> list:
    return [importlib.import_module(f"{__name__}.{m}") for m in COMMAND_MODULES]


def _plugin_commands() -> list:
    """(name, help, extra, entry point or None): the known plugin commands, then any other installed ones."""
    from ..plugins import command_entry_points

    eps = command_entry_points()
    known = [(name, c.help, c.extra, eps.pop(name, None)) for name, c in KNOWN_PLUGIN_COMMANDS.items()]
    return known + [(name, f"(plugin command from {ep.value})", None, ep) for name, ep in sorted(eps.items())]


def _add_missing(sub, name, help_, extra, exc) -> None:
    install = f"pip install 'sldv[{extra}]'" if extra else "install its plugin"
    p = sub.add_parser(name, help=f"{help_} (needs: {install})", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)  # say what is missing whatever the options
    p.set_defaults(func=_missing(name, extra, exc))


def file_roles(mod, args) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(input, output) argument names of a command module: ``FILE_ROLES``, a pair or a function of the args."""
    roles = getattr(mod, "FILE_ROLES", ((), ()))
    return roles(args) if callable(roles) else roles


def refuse_writing_over_inputs(mod, args) -> None:
    """An InputError when one of a command's outputs is one of its inputs, or two outputs are one file.

    Compared by file identity (:func:`os.path.samefile`), so that a symlink, a hard link or another
    spelling of the path is caught too; checked before the command does anything.
    """
    inputs, outputs = file_roles(mod, args)
    ins = [(d, getattr(args, d, None)) for d in inputs]
    outs = [(d, getattr(args, d, None)) for d in outputs]
    ins = [(d, str(p)) for d, p in ins if isinstance(p, (str, os.PathLike)) and os.path.isfile(p)]
    outs = [(d, str(p)) for d, p in outs if isinstance(p, (str, os.PathLike)) and os.path.exists(p)]
    for k, (dest, out) in enumerate(outs):
        for what, path in ins + [(f"--{d.replace('_', '-')} output", p) for d, p in outs[k + 1 :]]:
            if os.path.samefile(out, path):
                name = what.replace("_", " ")
                label = (
                    what
                    if what.endswith("output")
                    else f"{name if name.endswith(('file', 'list')) else name + ' file'} this command reads"
                )
                raise InputError(f"{out}: is the {label} ({path}); writing over it would destroy it: give another file")


def _guarded(mod):
    def run(args):
        refuse_writing_over_inputs(mod, args)
        return mod.run(args)

    return run


def _add_command(sub, mod, help_=None, name=None) -> None:
    p = sub.add_parser(
        name or mod.NAME,
        help=help_ or mod.HELP,
        description=getattr(mod, "__doc__", None),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mod.add_arguments(p)
    p.set_defaults(func=_guarded(mod))


def _add_plugin_command(sub, name, help_, extra, ep, only) -> None:
    if only is not None and name != only:
        sub.add_parser(name, help=help_)
        return
    if only is None:
        # the list of commands: the plugin is not imported (its packages, pyvista, are slow to import)
        sub.add_parser(name, help=help_ if ep is not None else f"{help_} (needs: pip install 'sldv[{extra}]')")
        return
    mod, exc = None, None
    if ep is not None:
        try:
            mod = ep.load()
        except ImportError as err:
            exc = err
    if mod is None:
        _add_missing(sub, name, help_, extra, exc or "its plugin is not installed")
        return
    _add_command(sub, mod, getattr(mod, "HELP", help_), name)  # named by its entry point


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``sldv`` parser; with ``only``, just that subcommand's arguments are added (fast start)."""
    from ..version import __version__

    parser = Parser(
        prog="sldv",
        description="Scanning laser Doppler vibrometer toolkit: poses, aiming, 3D fusion, campaigns.",
    )
    parser.add_argument("--version", action="version", version=f"sldv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        exc = missing_requirement(mod)
        if exc is not None:
            _add_missing(sub, mod.NAME, mod.HELP, getattr(mod, "EXTRA", None), exc)
        elif only is not None and mod.NAME != only:
            sub.add_parser(mod.NAME, help=mod.HELP)
        else:
            _add_command(sub, mod)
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
    """The "what to install" runner of subcommand ``name`` when its packages are missing, else None."""
    for mod in _command_modules():
        if mod.NAME == name:
            exc = missing_requirement(mod)
            return None if exc is None else _missing(name, getattr(mod, "EXTRA", None), exc)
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
    names = {mod.NAME for mod in _command_modules()} | set(KNOWN_PLUGIN_COMMANDS)
    names |= {name for name, *_ in _plugin_commands()} if argv and argv[0] not in names else set()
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


_NOTES: list[tuple[str, bool]] = []


def note(text: str, *, with_errors: bool = False) -> None:
    """Say what the command's result rests on (a geometry without units, an implausible size).

    The notes are printed on stderr when the command ends (``sldv NAME: note: ...``, one line each).
    ``with_errors``: a note that may be the cause of an error (an implausible size: wrong units) also
    joins the one line of an error the command ends with.
    """
    _NOTES.append((one_line(text), bool(with_errors)))


def run_command(name: str, func, args) -> int:
    """Run a subcommand: SLDVErrors become one line on stderr and exit status 1, not a traceback."""
    _NOTES.clear()
    try:
        status = int(func(args) or 0)
        for text, _ in _NOTES:
            print(f"sldv {name}: note: {text}", file=sys.stderr)
        return status
    except SLDVError as exc:
        notes = "".join(f" (note: {text})" for text, with_errors in _NOTES if with_errors)
        print(f"sldv {name}: error: {one_line(exc)}{notes}", file=sys.stderr)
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


# The range-checked number types of every command's numeric options (plugins' commands too): defined
# in _options, which reads ``note`` above, so imported last.
from ._options import Number, at_least, between, number, positive  # noqa: E402

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
