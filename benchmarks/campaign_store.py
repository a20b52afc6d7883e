"""Benchmark: the campaign store at scale (issue 9 targets), each figure beside a lower bound.

Prints
- creating a campaign of 100 000 points (target < 2 s);
- 100 000 points x 3 placements x 1 line: create + bulk append (part of the < 10 s
  create/append/fuse/export target), beside SQLite inserting the same row bytes in one
  transaction (the lower bound);
- reading those 300 000 measurements back (``Campaign.load``, ``iter_measurements``,
  ``iter_stack``), median and spread of several runs, each beside the bound measured in the same
  run (a raw ``SELECT`` of the same rows with ``zlib.crc32`` and ``np.frombuffer``) and checked
  against what was written (count and a CRC of the values' and inputs' bytes); target within x1.5;
- opening that file and a 10 000 x 3 x 1600-line file (target < 1 s at any size);
- peak RSS of a process that opens the 10 000 x 3 x 1600 file and streams ``iter_stack``
  over it (target < 500 MB overall), measured with ``resource.getrusage`` in a subprocess,
  beside the same process's RSS before streaming.

Run: ``python benchmarks/campaign_store.py [--dir FOLDER] [--skip-big] [--only-read] [--runs N]``. The files (about
800 MB for the big one) go to a temporary folder removed at the end unless ``--dir`` is given.
"""

from __future__ import annotations

import functools
import os
import resource
import sqlite3
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))  # _campaign_bench, also when imported as benchmarks.<name>

from _campaign_bench import bench_folder, parser, raw_insert_bound  # noqa: E402

from sldv_core.campaign import Campaign, _head  # noqa: E402
from sldv_core.campaign import _store as store  # noqa: E402
from sldv_core.pose import Scanner  # noqa: E402

SCANNER = Scanner.from_preset("chen-zhu-2016")


def _row(label: str, seconds, bound=None, note: str = "") -> None:
    """``seconds`` and ``bound`` are (wall, cpu) pairs: on a shared machine the CPU time is the steadier one."""
    text = f"{seconds[0]:7.3f} s (cpu {seconds[1]:6.3f})" if isinstance(seconds, tuple) else f"{seconds:7.3f} s"
    if isinstance(bound, float):  # a wall time only (SQLite's insert bound)
        text += f"   bound {bound:7.3f} s (x{seconds[0] / max(bound, 1e-9):.1f} wall)"
    elif bound is not None:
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
    c.close()
    return path, values, inputs


def _median_spread(samples) -> tuple:
    """(median wall, median cpu, min cpu, max cpu) of (wall, cpu) samples."""
    wall, cpu = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    return float(np.median(wall)), float(np.median(cpu)), float(cpu.min()), float(cpu.max())


def _raw_read(path: Path, columns: str, inputs_at: int, head_at: int):
    """The bound: a raw SELECT of the rows, zlib.crc32 over each row's blobs, np.frombuffer of its values."""
    conn = sqlite3.connect(path)
    crc32, frombuffer, sums, values = zlib.crc32, np.frombuffer, 0, []
    for row in conn.execute(f"SELECT {columns} FROM measurements ORDER BY seq"):
        ib, head = row[inputs_at], row[head_at]
        sums += crc32(head, crc32(ib))
        values.append(frombuffer(head, "<c16"))
    conn.close()
    return sums, values


def bench_read(path: Path, values: np.ndarray, inputs: np.ndarray, runs: int = 5) -> None:
    """Campaign.load, iter_measurements and iter_stack of the one-line file, each beside its bound, ``runs`` times.

    Each pass is checked against what was written (count and a CRC of every value's bytes in append
    order), so that a figure is the time of the real work; the bound is measured in the same run,
    interleaved with the passes it bounds.
    """
    n_rows = values.shape[0] * values.shape[1]
    want_values = zlib.crc32(np.ascontiguousarray(values).tobytes())  # append order: placement, then point
    want_inputs = zlib.crc32(np.ascontiguousarray(inputs).tobytes())

    def load():
        return Campaign.load(path).measurements

    def iterate():
        with Campaign.open(path, readonly=True) as c:
            return list(c.iter_measurements())

    def stack():
        with Campaign.open(path, readonly=True) as c:
            return list(c.iter_stack())

    def check_measurements(ms) -> None:
        assert len(ms) == n_rows, len(ms)
        assert zlib.crc32(b"".join(m.value.tobytes() for m in ms)) == want_values, "values differ from those written"
        assert zlib.crc32(b"".join(m.inputs.tobytes() for m in ms)) == want_inputs, "inputs differ from those written"

    def check_stack(blocks) -> None:
        (b,) = blocks
        assert b.values.shape == (values.shape[1], values.shape[0], 1), b.values.shape
        assert zlib.crc32(np.ascontiguousarray(b.values.transpose(1, 0, 2)).tobytes()) == want_values
        assert zlib.crc32(np.ascontiguousarray(b.inputs.transpose(1, 0, 2)).tobytes()) == want_inputs

    def check_raw(out) -> None:
        _, vals = out
        assert len(vals) == n_rows and zlib.crc32(b"".join(v.tobytes() for v in vals)) == want_values

    full = (store.MEASUREMENT_COLUMNS, 7, 9)  # every column; inputs and head are the 8th and 10th
    streamed = (store.STREAM_COLUMNS, 7, 8)
    cases = [
        ("Campaign.load (every measurement as an object)", load, check_measurements, full),
        ("iter_measurements (batch=256)", iterate, check_measurements, full),
        ("iter_stack (one block of the 1 line)", stack, check_stack, streamed),
    ]
    print(
        f"  reading {n_rows} measurements of 1 line: median of {runs} runs (cpu spread min-max), beside the bound "
        "(raw SELECT + zlib.crc32 + np.frombuffer of the same rows); target: within x1.5 of it"
    )
    bounds = []
    for label, fn, check, (columns, inputs_at, head_at) in cases:
        got, bound = [], []
        for _ in range(runs):
            t, out = _timed(fn)
            check(out)
            del out
            got.append(t)
            t, out = _timed(functools.partial(_raw_read, path, columns, inputs_at, head_at))
            check_raw(out)
            del out
            bound.append(t)
        g, b = _median_spread(got), _median_spread(bound)
        bounds.append(b[1])
        print(
            f"  {label:<50s} {g[0]:6.2f} s (cpu {g[1]:5.2f}, {g[2]:.2f}-{g[3]:.2f})   bound {b[0]:5.2f} s "
            f"(cpu {b[1]:5.2f}, {b[2]:.2f}-{b[3]:.2f})   x{g[1] / b[1]:.2f} cpu, x{g[0] / b[0]:.2f} wall "
            f"({'within' if g[1] <= 1.5 * b[1] else 'beyond'} x1.5)"
        )
    conn = sqlite3.connect(path)
    t_check, _ = _timed(lambda: conn.execute("PRAGMA integrity_check").fetchall())
    conn.close()
    _row("  of load's time: PRAGMA integrity_check (not in the bound)", t_check)
    _budget(path, load_bound=bounds[0], n_rows=n_rows, t_check=t_check[1])


def _budget(path: Path, *, load_bound: float, n_rows: int, t_check: float) -> None:
    """What the x1.5 target leaves ``load`` a row, beside what it must do anyway (measured now, CPU times)."""
    conn = sqlite3.connect(path)
    t_select, _ = _timed(
        lambda: conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements ORDER BY seq").fetchall()
    )
    _, head = _head.read_head(conn, str(path))
    t_refs, _ = _timed(lambda: store.check_references(conn, str(path), head.point_index, head.placements))
    conn.close()
    left = 1.5 * load_bound - t_select[1] - t_check - t_refs[1]
    print(
        f"  x1.5 of load's bound ({1.5 * load_bound:.2f} s cpu) - the SELECT alone ({t_select[1]:.2f} s) - "
        f"integrity check ({t_check:.2f} s) - reference checks ({t_refs[1]:.2f} s) leaves {left:.2f} s: "
        f"{left / n_rows * 1e6:.2f} us a row for its two CRCs, other checks and its Measurement"
    )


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
    ap.add_argument("--only-read", action="store_true", help="only the 300 000 one-line file: load, iterate, stack")
    ap.add_argument("--runs", type=int, default=5, help="runs of each read, for the median and spread (default 5)")
    ap.add_argument("--reuse", action="store_true", help="with --dir: reuse a big file made by an earlier run")
    args = ap.parse_args(argv)
    with bench_folder(args.dir, "sldv-bench-") as folder:
        print(f"campaign store (format {store.FORMAT_VERSION}, {store.CHUNK_LINES} lines per chunk), files in {folder}")
        if args.only_read:
            bench_read(*bench_one_line(folder), runs=args.runs)
        elif not args.only_big:
            bench_points(folder)
            bench_read(*bench_one_line(folder), runs=args.runs)
        if not (args.skip_big or args.only_read):
            bench_big(folder, reuse=args.reuse)
        print(f"  (this process's peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)")


if __name__ == "__main__":
    main()
