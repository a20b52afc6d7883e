"""Start-up of the command line: `sldv --help` and light commands, beside their bound in the same run.

The bound is what any sldv command must pay: `import numpy, scipy.optimize` in a fresh interpreter.
Target (issue: interactive speed): every `--help`, and every command that needs neither VTK nor
pymodbus, within 1.3 times of it. Each run proves it did the work: its output lists every command
(or holds the command's own help), and it imported none of pyvista, VTK, matplotlib or pymodbus.

Run: ``.venv/bin/python benchmarks/cli_startup.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout, installed or not
HEAVY = ("pyvista", "vtkmodules", "matplotlib", "pymodbus")
PROBE = (
    "import sys, json, io, contextlib\n"
    "from sldv_core.cli import main\n"
    "buf = io.StringIO()\n"
    "with contextlib.redirect_stdout(buf):\n"
    "    try:\n        main({argv!r})\n    except SystemExit:\n        pass\n"
    "heavy = sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r})\n"
    "sys.stdout.write(json.dumps({{'out': buf.getvalue(), 'heavy': heavy}}))\n"
)


def _time(cmd: list[str], env: dict) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugin")]))
    bound = [_time([sys.executable, "-c", "import numpy, scipy.optimize"], env)[0] for _ in range(args.repeats)]
    b = statistics.median(bound)
    print(f"cli start-up, median of {args.repeats} fresh interpreters (this machine)")
    print(f"  bound: import numpy, scipy.optimize          {b:6.3f} s")
    from sldv_core import cli

    for argv, proof in (
        (["--help"], [m.replace("_", "-") for m in cli.COMMAND_MODULES] + list(cli.KNOWN_PLUGIN_COMMANDS)),
        (["pose", "--help"], ["TARGETS.csv"]),
        (["scan", "--help"], ["--placement"]),
        (["info", "--help"], ["campaign"]),
    ):
        times = []
        for _ in range(args.repeats):
            t, raw = _time([sys.executable, "-c", PROBE.format(argv=argv, heavy=HEAVY)], env)
            times.append(t)
        res = json.loads(raw)
        missing = [p for p in proof if p not in res["out"]]
        assert not missing, f"sldv {' '.join(argv)} did not print {missing}"
        assert not res["heavy"], f"sldv {' '.join(argv)} imported {res['heavy']}"
        m = statistics.median(times)
        print(f"  sldv {' '.join(argv):38s} {m:6.3f} s  = {m / b:4.2f} x bound (target <= 1.3)")


if __name__ == "__main__":
    main()
