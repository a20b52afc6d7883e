"""Benchmark: the campaign store at scale (issue 9 targets), each figure beside a lower bound.

Prints
- creating a campaign of 100 000 points (target < 2 s);
- 100 000 points x 3 placements x 1 line: create + bulk append (part of the < 10 s
  create/append/fuse/export target), beside SQLite inserting the same row bytes in one
  transaction (the lower bound), and one streamed pass of ``iter_stack`` beside a raw read of
  the same bytes;
- opening that file and a 10 000 x 3 x 1600-line file (target < 1 s at any size);
- peak RSS of a process that opens the 10 000 x 3 x 1600 file and streams ``iter_stack``
  over it (target < 500 MB overall), measured with ``resource.getrusage`` in a subprocess,
  beside the same process's RSS before streaming.

Run: ``python benchmarks/campaign_store.py [--dir FOLDER] [--skip-big]``. The files (about
800 MB for the big one) go to a temporary folder removed at the end unless ``--dir`` is given.
"""

from __future__ import annotations

import os
import resource
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))  # _campaign_bench, also when imported as benchmarks.<name>

from _campaign_bench import bench_folder, parser, raw_insert_bound  # noqa: E402

from sldv_core.campaign import Campaign  # noqa: E402
from sldv_core.campaign import _store as store  # noqa: E402
from sldv_core.pose import Scanner  # noqa: E402

SCANNER = Scanner.from_preset("chen-zhu-2016")


def _row(label: str, seconds, bound=None, note: str = "") -> None:
    """``seconds`` and ``bound`` are (wall, cpu) pairs: on a shared machine the CPU time is the steadier one."""
    text = f"{seconds[0]:7.3f} s (cpu {seconds[1]:6.3f})" if isinstance(seconds, tuple) else f"{seconds:7.3f} s"
    if bound is not None:
        text += f"   bound {bound[0]:7.3f} s (cpu {bound[1]:6.3f}; x{seconds[1] / max(bound[1], 1e-9):.1f} cpu)"
    print(f"  {label:<56s} {text}  {note}")


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return (time.perf_counter() - t0, time.process_time() - c0), out


def bench_points(folder: Path, n: int = 100_000) -> None:
    rng = np.random.default_rng(0)
    ids, xyz, nrm = [f"p{k}" for k in range(n)], rng.normal(size=(n, 3)), np.tile([0.0, 0.0, 1.0], (n, 1))
    t, c = _timed(
        lambda: Campaign.create(folder / "points.sldv", overwrite=True, point_ids=ids, points=xyz, normals=nrm)
    )
    c.close()
    t_open, c = _timed(lambda: Campaign.open(folder / "points.sldv"))
    c.close()
    _row(f"create {n} points (ids, xyz, normals)", t)
    _row("open it", t_open)


def bench_one_line(folder: Path, n: int = 100_000) -> None:
    rng = np.random.default_rng(1)
    ids = [str(k) for k in range(n)]
    xyz = rng.normal(size=(n, 3))
    values = rng.normal(size=(3, n, 1)) + 1j * rng.normal(size=(3, n, 1))
    inputs = rng.uniform(-5, 5, size=(3, n, 2))
    path = folder / "one_line.sldv"

    def build():
        c = Campaign.create(path, overwrite=True, point_ids=ids, points=xyz)
        for j in range(3):
            pid = c.add_placement(SCANNER)
            c.append_measurements(pid, ids, values[j], frequency_hz=[45.0], inputs=inputs[j])
        return c

    t_build, c = _timed(build)
    c.close()
    # The bound: the very rows this file holds, inserted by SQLite alone.
    conn = sqlite3.connect(path)
    rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements").fetchall()
    conn.close()
    bound = raw_insert_bound(folder, rows)
    _row(f"{n} points x 3 x 1 line: create + 3 bulk appends", t_build, bound, "(bound: insert only)")
    t_open, c = _timed(lambda: Campaign.open(path, readonly=True))
    _row("open it", t_open)
    t_stack, _ = _timed(lambda: [b.values.shape for b in c.iter_stack()])
    conn = sqlite3.connect(path)
    t_raw, _ = _timed(lambda: conn.execute(f"SELECT {store.STREAM_COLUMNS} FROM measurements").fetchall())
    conn.close()
    _row("stream iter_stack over it (checks every row's CRC)", t_stack, t_raw, "(bound: raw SELECT)")
    t_load, _ = _timed(lambda: Campaign.load(path))
    _row("Campaign.load it whole (every measurement as an object)", t_load)
    c.close()


_MAKE_BIG = """
import sys
import numpy as np
from sldv_core.campaign import Campaign
from sldv_core.pose import Scanner
path, n, lines = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(2)
c = Campaign.create(path, overwrite=True, point_ids=[str(k) for k in range(n)], points=rng.normal(size=(n, 3)))
freq = np.linspace(1.0, 800.0, lines)
for j in range(3):
    pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    for a in range(0, n, 1000):  # 1000 points per bulk append: the creating process stays small too
        k = min(1000, n - a)
        vals = rng.normal(size=(k, lines)) + 1j * rng.normal(size=(k, lines))
        c.append_measurements(pid, [str(i) for i in range(a, a + k)], vals, frequency_hz=freq,
                              inputs=rng.uniform(-5, 5, (k, 2)))
c.close()
"""

_STREAM = """
import resource, sys, time
import numpy as np
from sldv_core.campaign import Campaign
t0, c0 = time.perf_counter(), time.process_time()
c = Campaign.open(sys.argv[1], readonly=True)
t_open, c_open = time.perf_counter() - t0, time.process_time() - c0
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0, c0 = time.perf_counter(), time.process_time()
total = 0.0
for b in c.iter_stack(lines_per_block=int(sys.argv[2])):
    total += float(b.values[::97, :, ::31].real.sum())  # touch the block lightly: the figures are iter_stack's
t_stream, c_stream = time.perf_counter() - t0, time.process_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
# Linux keeps ru_maxrss across fork + exec (it would report the parent's peak if larger); VmHWM starts afresh.
hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(t_open, c_open, t_stream, c_stream, before / 1024, peak / 1024, hwm / 1024, total)
"""


def bench_big(folder: Path, n: int = 10_000, lines: int = 1600, *, reuse: bool = False) -> None:
    path = folder / "big.sldv"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    if not (reuse and path.exists()):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _MAKE_BIG, str(path), str(n), str(lines)], check=True, env=env)
        t_make = time.perf_counter() - t0
        _row(
            f"{n} points x 3 x {lines} lines: create (30 bulk appends)",
            t_make,
            note=f"file {path.stat().st_size / 2**20:.0f} MB",
        )
    conn = sqlite3.connect(path)
    t_raw, _ = _timed(
        lambda: sum(
            len(r[0])
            for r in conn.execute("SELECT head FROM measurements UNION ALL SELECT data FROM measurement_chunks")
        )
    )
    conn.close()
    for block in (256, 128):
        out = subprocess.run(
            [sys.executable, "-c", _STREAM, str(path), str(block)], check=True, env=env, capture_output=True, text=True
        ).stdout.split()
        t_open, c_open, t_stream, c_stream, before, peak, hwm = (float(x) for x in out[:7])
        _row("open it (fresh process)", (t_open, c_open))
        _row(f"stream iter_stack, {block} lines per block", (t_stream, c_stream), t_raw, "(bound: raw SELECT)")
        print(
            f"  {'peak RSS of that process (target < 500 MB)':<56s} {hwm:7.0f} MB   (VmHWM; getrusage "
            f"ru_maxrss {peak:.0f} MB, {before:.0f} MB after open; one block of values: "
            f"{n * 3 * block * 16 / 2**20:.0f} MB)"
        )


def main(argv=None) -> None:
    ap = parser(__doc__)
    ap.add_argument("--skip-big", action="store_true", help="skip the 10 000 x 3 x 1600 file (800 MB)")
    ap.add_argument("--only-big", action="store_true", help="only the 10 000 x 3 x 1600 file")
    ap.add_argument("--reuse", action="store_true", help="with --dir: reuse a big file made by an earlier run")
    args = ap.parse_args(argv)
    with bench_folder(args.dir, "sldv-bench-") as folder:
        print(f"campaign store (format {store.FORMAT_VERSION}, {store.CHUNK_LINES} lines per chunk), files in {folder}")
        if not args.only_big:
            bench_points(folder)
            bench_one_line(folder)
        if not args.skip_big:
            bench_big(folder, reuse=args.reuse)
        print(f"  (this process's peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)")


if __name__ == "__main__":
    main()
