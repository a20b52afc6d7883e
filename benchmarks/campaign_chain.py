"""Benchmark: the campaign chain at scale (issue 9 targets), each figure beside a lower bound.

1. 100 000 points x 3 placements x 1 line: create + bulk append + fuse_campaign (stored) +
   CSV export (target < 10 s), beside the sum of the bounds measured in the same run: SQLite
   inserting the same measurement rows in one transaction, a batched numpy.linalg.solve of the
   same 3x3 systems, and writing the same CSV bytes.
2. 10 000 points x 3 placements x 1600 lines: ``c.store_fusion(fuse_campaign_blocks(c))``
   (what ``sldv fuse`` runs) in a fresh process (target < 5 s, peak RSS < 500 MB, from
   ``VmHWM``; the median of 5 runs, the first of which writes the file's first result and the
   others replace it), beside the sum of its bounds measured in the same run: a raw SELECT of
   the stored input, a batched solve of the same size and SQLite inserting the result's bytes
   in one transaction. A process that only streams ``iter_stack`` is shown too.
3. ``aim`` against a 1 000 000-triangle mesh at 1 000 points: the first call (builds the VTK
   locator), the second (the cached locator), and the locator build alone.

Run: ``python benchmarks/campaign_chain.py [--dir FOLDER] [--skip-big] [--skip-aim]``. Files
(about 800 MB for the big one) go to a temporary folder removed at the end unless ``--dir``.
"""

from __future__ import annotations

import os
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
from sldv_core.sim import SimulatedRig  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=str(REPO))


def _row(label: str, seconds: float, bound: float | None = None, note: str = "") -> None:
    extra = "" if bound is None else f"   lower bound {bound:7.3f} s  (x{seconds / bound:.1f})"
    print(f"  {label:<58s} {seconds:7.3f} s{extra}  {note}", flush=True)


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _scene(n: int, seed: int):
    """n points on the simulated plate's top face and the rig's three heads, with the inputs that aim at them."""
    rig = SimulatedRig.default(seed=seed, n_points=16)
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-140, 140, n), rng.uniform(-90, 90, n), np.full(n, 2.5)]
    inputs = [rig.scanner.inverse(h.structure_to_head(pts))[0] for h in rig.heads]
    return rig, pts, inputs


def bench_one_line(folder: Path, n: int = 100_000) -> None:
    from sldv_core import Pose, fuse_campaign
    from sldv_core.atomic import atomic_write_text
    from sldv_core.campaign import load_fusion, ods_csv
    from sldv_core.fusion import line_of_sight

    rig, pts, inputs = _scene(n, 1)
    ids = [str(k) for k in range(1, n + 1)]
    truth = rig.velocity(pts)
    e = np.stack([line_of_sight(rig.scanner, h, x) for h, x in zip(rig.heads, inputs)], axis=1)
    rng = np.random.default_rng(2)
    values = np.einsum("phi,pi->ph", e, truth) + 0.2 * (rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3)))
    path = folder / "one_line.sldv"
    cov6 = np.diag([1e-8] * 3 + [0.25] * 3)
    print(f"100 000-point chain: {n} points x 3 placements x 1 line (target: all four steps < 10 s)")

    def create():
        c = Campaign.create(
            path,
            overwrite=True,
            point_ids=ids,
            points=pts,
            normals=np.tile([0, 0, 1.0], (n, 1)),
            meta={"ldv_sigma_mm_s": 0.2},
        )
        c.close()

    def append():
        with Campaign.open(path) as c:
            for j, h in enumerate(rig.heads):
                pid = c.add_placement(rig.scanner, pose=Pose(h.rotation, h.translation, cov6))
                c.append_measurements(pid, ids, values[:, j : j + 1], frequency_hz=[rig.frequency_hz], inputs=inputs[j])

    def fuse():
        with Campaign.open(path) as c:
            return c.store_fusion(fuse_campaign(c))

    def export():
        with Campaign.open(path, readonly=True) as c:
            text = ods_csv(c, load_fusion(c))
        atomic_write_text(folder / "ods.csv", text)
        return text

    t_create, _ = _timed(create)
    t_append, _ = _timed(append)
    t_fuse, res = _timed(fuse)
    t_export, text = _timed(export)
    ok = res.fused
    err = np.sqrt((np.abs(res.velocity[ok, :, 0] - truth[ok]) ** 2).sum(axis=1))
    # Bounds, same run: the rows SQLite holds inserted alone; one batched solve; the CSV bytes written alone.
    conn = sqlite3.connect(path)
    rows = conn.execute(f"SELECT {store.MEASUREMENT_COLUMNS} FROM measurements").fetchall()
    conn.close()
    b_insert = raw_insert_bound(folder, rows)
    b_solve = min(_timed(lambda: np.linalg.solve(e, values[:, :, None]))[0] for _ in range(3))
    with Campaign.open(path, readonly=True) as c:
        b_stream, _ = _timed(lambda: [b.values.shape for b in c.iter_stack()])
    raw = folder / "raw.csv"
    numbers = np.concatenate(
        [
            np.repeat(pts, 1, axis=0),
            res.velocity[:, :, 0].real,
            res.velocity[:, :, 0].imag,
            np.sqrt(np.einsum("pii->pi", res.covariance)),
        ],
        axis=1,
    ).tolist()
    b_write = _timed(lambda: raw.write_text("\n".join(",".join("%.17g" % x for x in r) for r in numbers)))[0]
    _row("create the campaign (100 000 points, normals)", t_create)
    _row("3 bulk appends (one transaction each)", t_append, b_insert, "(bound: SQLite inserting the same rows)")
    _row(
        "store_fusion(fuse_campaign()): stream, fuse, write back",
        t_fuse,
        b_stream + b_solve,
        f"(bound: iter_stack alone {b_stream:.3f} s + batched solve {b_solve:.3f} s)",
    )
    _row(
        "export the stored ODS to CSV",
        t_export,
        b_write,
        f"(bound: formatting and writing the same numbers, {len(text) / 1e6:.0f} MB)",
    )
    total = t_create + t_append + t_fuse + t_export
    _row("total: create + bulk append + fuse + export (target < 10 s)", total, b_insert + b_stream + b_solve + b_write)
    print(f"  fused {int(ok.sum())} of {n}; rms error vs truth {np.sqrt((err**2).mean()):.3f} mm/s", flush=True)


_MAKE_BIG = """
import sys
import numpy as np
sys.path.insert(0, sys.argv[4])
from benchmarks.campaign_chain import _scene
from sldv_core import Pose
from sldv_core.campaign import Campaign
path, n, lines = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rig, pts, inputs = _scene(n, 3)
rng = np.random.default_rng(3)
c = Campaign.create(path, overwrite=True, point_ids=[str(k) for k in range(n)], points=pts,
                    meta={"ldv_sigma_mm_s": 0.2})
freq = np.linspace(1.0, 800.0, lines)
cov6 = np.diag([1e-8] * 3 + [0.25] * 3)
for j, h in enumerate(rig.heads):
    pid = c.add_placement(rig.scanner, pose=Pose(h.rotation, h.translation, cov6))
    for a in range(0, n, 1000):  # 1000 points per bulk append: the creating process stays small too
        k = min(1000, n - a)
        vals = rng.normal(size=(k, lines)) + 1j * rng.normal(size=(k, lines))
        c.append_measurements(pid, [str(i) for i in range(a, a + k)], vals, frequency_hz=freq,
                              inputs=inputs[j][a:a + k])
c.close()
"""

_FUSE = """
import sys, time
import numpy as np
from sldv_core.campaign import Campaign, fuse_campaign_blocks


def hwm_mb():
    # VmHWM: this process's peak RSS (reset by exec, unlike ru_maxrss, which a child inherits)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024


mode, path, block = sys.argv[1], sys.argv[2], int(sys.argv[3])
before = hwm_mb()
t0 = time.perf_counter()
with Campaign.open(path) as c:
    if mode == "fuse":
        res = c.store_fusion(fuse_campaign_blocks(c, lines_per_block=block))
        n = int(res.fused.sum())
    else:  # streaming alone: the same blocks as fuse_campaign reads them, every value touched
        n = 0
        for b in c.iter_stack(lines_per_block=block, reuse=True):
            n += int(np.isfinite(b.values).sum())
t = time.perf_counter() - t0
print(t, before, hwm_mb(), n)
"""

REPEATS = 5  # each timed step runs this many times (fresh processes); the median is printed


def _median(values) -> float:
    return float(np.median(values))


def _settled() -> None:
    # Flush what earlier steps left dirty, so that a step is not charged for their writeback.
    os.sync()


def _bounds(folder: Path, path: Path, n: int, lines: int) -> tuple[float, float, float, float]:
    """Lower bounds of one fusion, same run: a raw SELECT of the input, a batched solve, SQLite inserting the result."""
    conn = sqlite3.connect(path)
    t_raw, _ = _timed(
        lambda: sum(
            len(r[0])
            for r in conn.execute("SELECT head FROM measurements UNION ALL SELECT data FROM measurement_chunks")
        )
    )
    conn.close()
    rng = np.random.default_rng(5)
    est, y = rng.standard_normal((n, 3, 3)), rng.standard_normal((n, 3, 2 * 256))
    out = np.empty((n, 3, 2 * 256))
    n_blocks = -(-lines // 256)
    t_solve = min(_timed(lambda: [np.matmul(est, y, out=out) for _ in range(n_blocks)])[0] for _ in range(3))
    # The result's bytes (the fused velocity, complex128), inserted in one transaction into a file
    # with the campaign's page size, as 8 MB rows.
    piece = rng.standard_normal((8 << 20) // 8).tobytes()
    n_rows = -(-n * 3 * lines * 16 // len(piece))

    def raw_insert():
        raw = folder / "raw_result.sqlite"
        c = sqlite3.connect(raw, isolation_level=None)
        c.execute(f"PRAGMA page_size={store.PAGE_SIZE}")
        c.execute("PRAGMA synchronous=FULL")
        c.execute("CREATE TABLE t (k INTEGER PRIMARY KEY, data BLOB)")
        _settled()
        t0 = time.perf_counter()
        c.execute("BEGIN IMMEDIATE")
        c.executemany("INSERT INTO t VALUES (?, ?)", [(k, piece) for k in range(n_rows)])
        c.execute("COMMIT")
        t = time.perf_counter() - t0
        c.close()
        raw.unlink()
        return t

    inserts = [raw_insert() for _ in range(REPEATS)]
    # The first insert grows a file with pages this process has not used yet; the later ones reuse
    # the pages the previous one freed (on this virtual machine new pages cost much more).
    return t_raw, t_solve, _median(inserts), inserts[0]


def _run(mode: str, path: Path, block: int) -> list:
    _settled()
    p = subprocess.run(
        [sys.executable, "-c", _FUSE, mode, str(path), str(block)], check=True, env=ENV, capture_output=True, text=True
    )
    return [float(x) for x in p.stdout.split()]


def bench_big(folder: Path, n: int = 10_000, lines: int = 1600) -> None:
    path = folder / "big.sldv"
    print(
        f"big fusion: {n} points x 3 placements x {lines} lines (targets: < 5 s, peak RSS < 500 MB); "
        f"median of {REPEATS} fresh processes each",
        flush=True,
    )
    if not path.exists():
        t_make, _ = _timed(
            lambda: subprocess.run(
                [sys.executable, "-c", _MAKE_BIG, str(path), str(n), str(lines), str(REPO)], check=True, env=ENV
            )
        )
        _row("create it (30 bulk appends; not a target)", t_make, note=f"file {path.stat().st_size / 2**20:.0f} MB")
    t_raw, t_solve, t_insert, t_first = _bounds(folder, path, n, lines)
    bound = t_raw + t_solve + t_insert
    print(
        f"  lower bound {bound:.3f} s = raw SELECT of the input {t_raw:.3f} s + batched solve {t_solve:.3f} s "
        f"+ SQLite inserting the result's {n * 3 * lines * 16 / 1e6:.0f} MB in one transaction {t_insert:.3f} s "
        f"(median of {REPEATS}; the first, into pages not used before, {t_first:.3f} s)",
        flush=True,
    )
    for block in (256, 128):
        streams = [_run("stream", path, block) for _ in range(REPEATS)]
        # The first fusion of a file writes into new pages; each later one replaces the stored result
        # (the old one is deleted at the commit and its pages reused by the next).
        fuses = [_run("fuse", path, block) for _ in range(REPEATS)]
        t_s, rss_s = _median([r[0] for r in streams]), _median([r[2] for r in streams])
        t_f, rss_f = _median([r[0] for r in fuses]), max(r[2] for r in fuses)
        _row(
            f"sldv fuse's store_fusion(fuse_campaign_blocks()), {block} lines per block",
            t_f,
            bound,
            f"(runs {', '.join(f'{r[0]:.2f}' for r in fuses)} s; streaming alone {t_s:.3f} s)",
        )
        print(
            f"  {'  its peak RSS (target < 500 MB)':<58s} {rss_f:7.0f} MB   lower bound {rss_s:5.0f} MB "
            f"(streaming alone; {fuses[0][1]:.0f} MB after imports); {int(fuses[0][3])} points fused",
            flush=True,
        )


def bench_aim(n_side: int = 708, n_points: int = 1000) -> None:
    from scipy.spatial.transform import Rotation

    import sldv_core.geometry._visibility as vis
    from sldv_core import aim
    from sldv_core.geometry import TriangleMesh
    from sldv_core.pose import Pose, Scanner

    if vis.ray_engine() != "vtk":
        print("aim: VTK is not installed; the locator benchmark needs it")
        return
    xs = np.linspace(-500, 500, n_side)
    x, y = np.meshgrid(xs, xs)
    z = 20.0 * np.sin(x / 60.0) * np.cos(y / 80.0)
    idx = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    mesh = TriangleMesh(np.c_[x.ravel(), y.ravel(), z.ravel()], np.r_[np.c_[a, b, c], np.c_[a, c, d]])
    rng = np.random.default_rng(4)
    px, py = rng.uniform(-400, 400, n_points), rng.uniform(-400, 400, n_points)
    pts = np.c_[px, py, 20.0 * np.sin(px / 60.0) * np.cos(py / 80.0)]
    sc = Scanner.from_preset("zeng-1996")
    pose = Pose(Rotation.from_euler("x", 180, degrees=True), [0.0, 0.0, 2500.0])
    print(f"aim: {mesh.n_faces} triangles, {n_points} points (the locator built once per mesh)", flush=True)
    t_first, r1 = _timed(lambda: aim(sc, pose, pts, mesh=mesh, engine="vtk"))
    t_second, r2 = _timed(lambda: aim(sc, pose, pts, mesh=mesh, engine="vtk"))
    built = []
    real = vis._build_locator
    vis._build_locator = lambda m, v: built.append(1) or real(m, v)  # count the builds of a third call
    try:
        fresh = TriangleMesh(mesh.vertices, mesh.faces)
        t_third, r3 = _timed(lambda: aim(sc, pose, pts, mesh=fresh, engine="vtk"))
    finally:
        vis._build_locator = real
    assert np.array_equal(r1.visible, r2.visible) and np.array_equal(r1.visible, r3.visible)
    _row("aim, first call (normals from the mesh + visibility)", t_first)
    _row("aim, second call on the same mesh (cached locator)", t_second)
    _row(
        f"aim on a new mesh object: {len(built)} locator build(s)",
        t_third,
        t_second,
        "(bound: the cached call; the difference is one build)",
    )


def main(argv=None) -> None:
    ap = parser(__doc__)
    ap.add_argument("--skip-big", action="store_true", help="skip the 10 000 x 3 x 1600 campaign (800 MB)")
    ap.add_argument("--skip-aim", action="store_true", help="skip the 1 000 000-triangle aim")
    ap.add_argument("--skip-one-line", action="store_true", help="skip the 100 000-point chain")
    args = ap.parse_args(argv)
    with bench_folder(args.dir, "sldv-chain-bench-") as folder:
        if not args.skip_one_line:
            bench_one_line(folder)
        if not args.skip_big:
            bench_big(folder)
        if not args.skip_aim:
            bench_aim()


if __name__ == "__main__":
    main()
