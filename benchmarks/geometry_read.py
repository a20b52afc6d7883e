"""Time read_geometry on generated UNV files of a plate of quadrilateral shells and a block of bricks.

Prints, for each size: nodes, elements, the file size, the time to read the raw text (a lower bound: the
file must be read), pyuff's own parse of the node datasets, and the whole read_geometry. Seeded and
deterministic (the meshes are regular grids). Run: .venv/bin/python benchmarks/geometry_read.py [--sizes 10000,100000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sldv_core import read_geometry  # noqa: E402


def write_unv(path: Path, kind: str, n_elements: int) -> tuple[int, int]:
    if kind == "quads":
        nx = ny = max(1, int(round(np.sqrt(n_elements))))
        nz = 0
    else:
        nx = ny = nz = max(1, int(round(n_elements ** (1 / 3))))
    shape = (nx + 1, ny + 1, nz + 1)
    ids = np.arange(1, np.prod(shape) + 1).reshape(shape)
    g = np.stack(np.meshgrid(*(np.arange(s) * 10.0 for s in shape), indexing="ij"), axis=-1).reshape(-1, 3)
    out = ["    -1", "  2411"]
    for nid, (x, y, z) in zip(ids.ravel(), g):
        out.append(f"{nid:10d}{1:10d}{1:10d}{11:10d}")
        out.append(f"{x:25.16E}{y:25.16E}{z:25.16E}")
    out += ["    -1", "    -1", "  2412"]
    label = 0
    if kind == "quads":
        a, b = ids[:-1, :-1, 0].ravel(), ids[1:, :-1, 0].ravel()
        c, d = ids[1:, 1:, 0].ravel(), ids[:-1, 1:, 0].ravel()
        for q in zip(a, b, c, d):
            label += 1
            out.append(f"{label:10d}{94:10d}{1:10d}{1:10d}{7:10d}{4:10d}")
            out.append("".join(f"{n:10d}" for n in q))
    else:
        i = ids
        corners = [
            i[:-1, :-1, :-1],
            i[1:, :-1, :-1],
            i[1:, 1:, :-1],
            i[:-1, 1:, :-1],
            i[:-1, :-1, 1:],
            i[1:, :-1, 1:],
            i[1:, 1:, 1:],
            i[:-1, 1:, 1:],
        ]
        for h in zip(*(c.ravel() for c in corners)):
            label += 1
            out.append(f"{label:10d}{115:10d}{1:10d}{1:10d}{7:10d}{8:10d}")
            out.append("".join(f"{n:10d}" for n in h))
    out.append("    -1")
    path.write_text("\n".join(out) + "\n")
    return len(g), label


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="10000,100000", help="element counts, comma-separated")
    args = ap.parse_args()
    import pyuff

    print(
        f"{'mesh':<8} {'nodes':>8} {'elements':>9} {'MB':>6} {'raw read s':>11} {'pyuff nodes s':>14} "
        f"{'read_geometry s':>16} {'triangles':>10}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("quads", "bricks"):
            for n in (int(s) for s in args.sizes.split(",")):
                f = Path(tmp) / f"{kind}{n}.unv"
                n_nodes, n_el = write_unv(f, kind, n)
                t0 = time.perf_counter()
                f.read_bytes()
                raw = time.perf_counter() - t0
                t0 = time.perf_counter()
                pyuff.UFF(str(f)).read_sets(0)
                nodes_t = time.perf_counter() - t0
                t0 = time.perf_counter()
                g = read_geometry(f)
                total = time.perf_counter() - t0
                print(
                    f"{kind:<8} {n_nodes:>8} {n_el:>9} {f.stat().st_size / 1e6:>6.1f} {raw:>11.3f} "
                    f"{nodes_t:>14.2f} {total:>16.2f} {g.n_triangles:>10}"
                )


if __name__ == "__main__":
    main()
