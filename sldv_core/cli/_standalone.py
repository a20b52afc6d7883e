"""Run one subcommand module on its own (``python -m sldv_core.cli.<module>``), as ``sldv`` would."""

from __future__ import annotations

import argparse
import sys

from ..exceptions import SLDVError


def standalone(mod, argv=None) -> int:
    p = argparse.ArgumentParser(prog=f"sldv {mod.NAME}", description=mod.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    mod.add_arguments(p)
    args = p.parse_args(argv)
    args.command = mod.NAME
    try:
        return int(mod.run(args) or 0)
    except SLDVError as exc:
        print(f"sldv {mod.NAME}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sldv {mod.NAME}: interrupted", file=sys.stderr)
        return 130
