"""Wall time of `sldv demo` (whole simulated campaign), as a user runs it: a fresh interpreter each time.

Run: .venv/bin/python benchmarks/demo_time.py [--repeat 3] [--points 150]
Prints the wall time of each run (interpreter start and imports included) and the demo's own figure.
"""

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# `sldv demo` once the subcommand is registered; the module's own parser until then.
RUNNER = """
import argparse, sys
from sldv_core import cli
if any(name == "demo" for _, name, *_ in cli._SUBCOMMANDS):
    sys.exit(cli.main(["demo", *sys.argv[1:]]))
from sldv_core.cli import demo
p = argparse.ArgumentParser(prog="sldv demo")
demo.add_arguments(p)
sys.exit(demo.run(p.parse_args(sys.argv[1:])))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--points", type=int, default=150)
    args = ap.parse_args()
    walls = []
    for k in range(args.repeat):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", RUNNER, "--out", out, "--points", str(args.points)],
                capture_output=True,
                text=True,
                cwd=REPO,
            )
            wall = time.perf_counter() - t0
            if proc.returncode:
                sys.exit(f"sldv demo failed:\n{proc.stderr}")
            inner = re.search(r"wall time: ([0-9.]+) s", proc.stdout).group(1)
            n = re.search(r"\((\d+) measurements\)", proc.stdout).group(1)
        walls.append(wall)
        print(
            f"run {k + 1}: sldv demo --points {args.points}: {wall:.2f} s wall "
            f"(pipeline {inner} s, {n} measurements appended)"
        )
    print(
        f"sldv demo wall time: best {min(walls):.2f} s, median {sorted(walls)[len(walls) // 2]:.2f} s "
        f"over {len(walls)} runs (target: under 60 s)"
    )


if __name__ == "__main__":
    main()
