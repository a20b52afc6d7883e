"""Run one subcommand module on its own (``python -m sldv_core.cli.<module>``), as ``sldv`` would."""

from __future__ import annotations

import argparse

from . import run_command


def standalone(mod, argv=None) -> int:
    p = argparse.ArgumentParser(prog=f"sldv {mod.NAME}", description=mod.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    mod.add_arguments(p)
    args = p.parse_args(argv)
    args.command = mod.NAME
    return run_command(mod.NAME, mod.run, args)
