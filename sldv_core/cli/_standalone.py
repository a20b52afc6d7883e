"""Run one subcommand module on its own (``python -m sldv_core.cli.<module>``), as ``sldv`` would."""

from __future__ import annotations

import argparse
import sys

from . import Parser, missing_message, missing_requirement, refuse_writing_over_inputs, run_command


def standalone(mod, argv=None) -> int:
    """Run ``mod`` as ``sldv`` would run it: what to install when its packages are missing (exit 2)."""
    exc = missing_requirement(mod)
    if exc is not None:
        print(missing_message(mod.NAME, getattr(mod, "EXTRA", None), exc), file=sys.stderr)
        return 2
    p = Parser(prog=f"sldv {mod.NAME}", description=mod.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mod.add_arguments(p)
    args = p.parse_args(argv)
    args.command = mod.NAME

    def run(a):
        refuse_writing_over_inputs(mod, a)
        return mod.run(a)

    return run_command(mod.NAME, run, args)
