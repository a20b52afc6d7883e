"""Run one subcommand module on its own (``python -m sldv_core.cli.<module>``), as ``sldv`` would."""

from __future__ import annotations

import argparse
import sys

from . import missing_message, run_command


def standalone(mod, argv=None) -> int:
    p = argparse.ArgumentParser(
        prog=f"sldv {mod.NAME}", description=mod.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    mod.add_arguments(p)
    args = p.parse_args(argv)
    args.command = mod.NAME
    return run_command(mod.NAME, mod.run, args)


def missing_extra(name: str, extra: str, exc: ImportError, module: str) -> None:
    """A subcommand module's optional import failed: exit 2 saying what to install when the module
    runs as a script (``python -m sldv_core.cli.<module>``, as ``sldv`` would say it), else re-raise.

    Call it from the module's ``except ImportError`` with ``__name__`` as ``module``.
    """
    if module == "__main__":
        print(missing_message(name, extra, exc), file=sys.stderr)
        sys.exit(2)
    raise exc
