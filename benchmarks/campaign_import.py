"""Benchmark: importing another instrument's readings (``sldv campaign import``), each figure beside its bound.

Prints
- the import of 10 000 points x 3 placements x 1600 lines with beam directions
  (``Campaign.import_measurements``: the checks, where the beams meet, one transaction per
  placement), beside SQLite inserting the very rows the file then holds in one transaction
  (read back from the file, so the bound stores the same bytes), and checked against what was
  imported (count and a CRC of every reading's bytes read back);
- reading a CSV of spectra (``read_readings_csv``) of 2 000 points x 200 lines, beside Python's
  ``csv`` module parsing the same file into floats (the bound), checked by the values read.

Run: ``python benchmarks/campaign_import.py [--dir FOLDER] [--points N] [--lines N] [--runs N]``. The
campaign (about 800 MB at the default size) goes to a temporary folder removed at the end unless
``--dir`` is given.
"""

from __future__ import annotations

import csv
import sqlite3
import sys
import time
import zlib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from _campaign_bench import bench_folder, parser, raw_insert_bound  # noqa: E402

from sldv_core.campaign import Campaign, ImportedReadings, read_readings_csv  # noqa: E402
from sldv_core.campaign import _store as store  # noqa: E402


def _heads_and_points(n: int, rng) -> tuple[np.ndarray, list, np.ndarray]:
    side = int(np.ceil(np.sqrt(n)))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * (600.0 / side)
    pts = np.column_stack([g, rng.normal(0, 1.0, n)])
    heads = np.array([[300.0, 1400.0, 1600.0], [-900.0, -500.0, 1600.0], [1500.0, -500.0, 1600.0]])
    return pts, [str(k + 1) for k in range(n)], heads


def bench_import(folder: Path, n: int, n_lines: int, runs: int) -> None:
    rng = np.random.default_rng(0)
    pts, ids, heads = _heads_and_points(n, rng)
    freq = np.linspace(10.0, 1610.0, n_lines)
    readings = []
    for h in heads:
        d = h - pts
        e = d / np.linalg.norm(d, axis=1)[:, None]
        vals = (rng.normal(size=(n, n_lines)) + 1j * rng.normal(size=(n, n_lines))).astype(complex)
        readings.append(ImportedReadings.from_arrays(ids, freq, vals, directions=e, source="benchmark"))
    want = zlib.crc32(b"".join(np.ascontiguousarray(r.values).tobytes() for r in readings))
    path = folder / "import.sldv"
    for run in range(runs):
        c = Campaign.create(path, overwrite=True, point_ids=ids, points=pts, normals=np.tile([0, 0, 1.0], (n, 1)))
        t0 = time.perf_counter()
        for k, r in enumerate(readings):
            c.import_measurements(f"H{k + 1}", r)
        t = time.perf_counter() - t0
        c.close()
        # Proof of the work: every reading is in the file, bit for bit.
        with Campaign.open(path, readonly=True) as c:
            got = zlib.crc32(
                b"".join(
                    np.ascontiguousarray(
                        np.array([c.measurement(f"H{k + 1}", p).value for p in ids], dtype=complex)
                    ).tobytes()
                    for k in range(3)
                )
            )
        assert got == want, "the file does not hold what was imported"
        conn = sqlite3.connect(path)
        rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements").fetchall()
        chunks = conn.execute("SELECT seq, chunk, data, crc FROM measurement_chunks").fetchall()
        conn.close()
        bound = raw_insert_bound(folder, rows, chunks)
        print(
            f"  run {run + 1}: import {n} points x 3 placements x {n_lines} lines: {t:7.2f} s   "
            f"bound (SQLite insert of the same {len(rows)} rows + {len(chunks)} chunks) {bound:6.2f} s   "
            f"x{t / bound:.2f}   (read back: CRC matches)"
        )
        del rows, chunks


def bench_csv(folder: Path, n: int = 2000, n_lines: int = 200, runs: int = 3) -> None:
    rng = np.random.default_rng(1)
    path = folder / "readings.csv"
    lines = ["point_id,frequency_hz,re,im,ex,ey,ez"]
    vals = rng.normal(size=(n, n_lines)) + 1j * rng.normal(size=(n, n_lines))
    e = rng.normal(size=(n, 3))
    e /= np.linalg.norm(e, axis=1)[:, None]
    freq = np.arange(1, n_lines + 1) * 2.0
    for i in range(n):
        tail = ",".join(repr(float(x)) for x in e[i])
        lines += [
            f"{i + 1},{float(freq[k])!r},{float(vals[i, k].real)!r},{float(vals[i, k].imag)!r},{tail}"
            for k in range(n_lines)
        ]
    path.write_text("\n".join(lines) + "\n")
    for run in range(runs):
        t0 = time.perf_counter()
        r = read_readings_csv(path)
        t = time.perf_counter() - t0
        assert np.array_equal(r.values, vals), "the values read are not those written"
        t0 = time.perf_counter()
        with open(path, newline="") as fh:
            rows = csv.reader(fh)
            next(rows)
            parsed = [(row[0], float(row[1]), complex(float(row[2]), float(row[3]))) for row in rows]
        b = time.perf_counter() - t0
        assert len(parsed) == n * n_lines
        print(
            f"  run {run + 1}: read_readings_csv of {n} points x {n_lines} lines ({n * n_lines} rows): {t:6.2f} s   "
            f"bound (csv.reader to floats) {b:5.2f} s   x{t / b:.2f}"
        )


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--lines", type=int, default=1600)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    with bench_folder(args.dir, "sldv-import-bench-") as folder:
        print("Import into a campaign (beam directions, one transaction per placement)")
        bench_import(folder, args.points, args.lines, args.runs)
        print("Reading a CSV of spectra")
        bench_csv(folder, runs=args.runs)


if __name__ == "__main__":
    main()
