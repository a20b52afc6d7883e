"""``sldv view --follow``: one refresh of a 10 000-point campaign in progress, against a raw read + a bare render.

The campaign: 10 000 points on the simulated rig's plate, three registered
placements, P1 and P2 scanned, P3 in progress (its plan recorded: every point
to measure). Before each refresh another connection (the scan's, in its own
process) appends ``--rows`` measurements of P3 in one transaction, and records
one failure. The follower (an off-screen 1280 x 800 plotter, EGL, that has
drawn its first frame) then refreshes: it reads the new rows and records,
recolours the 10 000 points, redraws P3's lines of sight (the placement shown:
only its lines are drawn) and the text, and renders.

Each run proves what it timed: after each refresh the counts equal the file's
(P3's measured points, its failures), P3's lines of sight have one cell per
measured point, and the frame read back (no re-render) differs from the one
before.

The bound, from the same scene in the same run, interleaved with the refreshes:
a raw ``SELECT`` of the same new rows (every column, one read-only connection,
no decoding) + one bare ``render()`` of the same scene. The target is a refresh
within 2 times that sum.

Run: .venv/bin/python benchmarks/plugin_follow.py [--points 10000] [--rows 100] [--repeats 9]
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "plugin"):  # run as `python benchmarks/x.py` from a checkout
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402

from sldv_core import Campaign, SimulatedRig, aim  # noqa: E402

SIZE = (1280, 800)
TARGET_RATIO = 2.0
FREQ = [45.0]

# The scan's side, in its own process: append the next rows of P3 in one transaction, and one failure.
WRITER = r"""
import sys
import numpy as np
from sldv_core import Campaign
path, start, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(start)
with Campaign.open(path) as c:
    ids = c.point_ids[start : start + n]
    vals = rng.normal(size=(n, 1)) + 1j * rng.normal(size=(n, 1))
    c.append_measurements("P3", ids[:-1], vals[:-1], frequency_hz=[45.0], inputs=rng.normal(size=(n - 1, 2)))
    c.record_scan_status("P3", {ids[-1]: ("failed", "signal not OK (level 0 %)")})
"""


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"benchmark check failed: {what}")


def make_campaign(path: Path, n_points: int, first: int) -> None:
    rig = SimulatedRig.default(seed=1, n_points=n_points)
    rng = np.random.default_rng(1)
    with Campaign.create(path, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points) as c:
        for k in range(3):
            pid = c.add_placement(rig.scanner, pose=rig.heads[k])
            x = aim(rig.scanner, rig.heads[k], rig.measurement_points).inputs
            n = len(rig.point_ids) if k < 2 else first
            vals = rng.normal(size=(n, 1)) + 1j * rng.normal(size=(n, 1))
            c.append_measurements(pid, rig.point_ids[:n], vals, frequency_hz=FREQ, inputs=x[:n])
        c.record_scan_status("P3", {p: ("to measure", "") for p in rig.point_ids[first:]})


def frame(p) -> np.ndarray:
    return np.asarray(p.screenshot(return_img=True)).copy()  # the last frame, read back (no render)


def raw_read(path: Path, after: int) -> float:
    t0 = time.perf_counter()
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, isolation_level=None)
    rows = db.execute("SELECT * FROM measurements WHERE seq > ? ORDER BY seq", (after,)).fetchall()
    status = db.execute("SELECT * FROM scan_status WHERE seq > 0 ORDER BY seq DESC LIMIT 1").fetchall()
    db.close()
    dt = time.perf_counter() - t0
    _check(len(rows) > 0 and len(status) == 1, "the raw read found the new rows")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--rows", type=int, default=100, help="measurements appended before each refresh")
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sldv-follow-bench-") as tmp:
        run(args, Path(tmp) / "run.sldv")


def run(args, path: Path) -> None:
    from sldv_pyvista.follow import CampaignFollower

    first = args.points // 2
    t0 = time.perf_counter()
    make_campaign(path, args.points, first)
    print(
        f"campaign: {args.points} points, P1 and P2 scanned, P3 at {first} ({time.perf_counter() - t0:.1f} s to make)"
    )

    p = pv.Plotter(off_screen=True, window_size=SIZE)
    campaign = Campaign.open(path, readonly=True)
    t0 = time.perf_counter()
    f = CampaignFollower(p, campaign, follow=False)
    p.show(auto_close=False)  # the first frame, as a shown window draws it (before it, render() draws nothing)
    t_open = time.perf_counter() - t0
    _check(f.counts()["placements"]["P3"]["measured"] == first, "the first look read P3's rows")
    before = frame(p)
    _check((before.min(axis=-1) < 200).sum() > 10_000, "the first frame was drawn")
    print(f"first look (open, read {2 * args.points + first} rows, draw, render): {t_open:.3f} s")

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    refresh, bound, read_s, render_s = [], [], [], []
    start = first
    for k in range(args.repeats):
        if start + args.rows > args.points:
            break
        mark = f._marks[0]
        subprocess.run([sys.executable, "-c", WRITER, str(path), str(start), str(args.rows)], check=True, env=env)
        t0 = time.perf_counter()
        counts = f.refresh()
        refresh.append(time.perf_counter() - t0)
        start += args.rows
        n3 = counts["placements"]["P3"]
        with Campaign.open(path, readonly=True) as c:
            measured = len(c.measured_points("P3"))
            failed = sum(1 for (pid, _), (s, _) in c.scan_status()[0].items() if pid == "P3" and s == "failed")
        _check(n3["measured"] == measured and n3["failed"] == failed, f"refresh {k}: counts equal the file's")
        _check(p.actors["sldv lines P3"].mapper.dataset.n_cells == measured, f"refresh {k}: lines of sight")
        after = frame(p)
        _check(np.abs(after.astype(int) - before).sum() > 0, f"refresh {k}: the frame changed")
        before = after
        # the bound: a raw read of the same new rows + one bare render of the same scene
        r = raw_read(path, mark)
        t0 = time.perf_counter()
        p.render()
        b = time.perf_counter() - t0
        read_s.append(r)
        render_s.append(b)
        bound.append(r + b)
    f.close()
    p.close()
    med, bmed = statistics.median(refresh), statistics.median(bound)
    print(f"{len(refresh)} refreshes of {args.rows - 1} new rows + 1 failure each, {SIZE[0]} x {SIZE[1]} off-screen")
    print(f"{'':<44}{'median s':>9}  {'min':>7}  {'max':>7}")
    print(f"{'refresh (read new rows, recolour, render)':<44}{med:>9.4f}  {min(refresh):>7.4f}  {max(refresh):>7.4f}")
    print(f"{'bound: raw SELECT of the rows + bare render':<44}{bmed:>9.4f}  {min(bound):>7.4f}  {max(bound):>7.4f}")
    print(f"{'  raw SELECT':<44}{statistics.median(read_s):>9.4f}")
    print(f"{'  bare render':<44}{statistics.median(render_s):>9.4f}")
    print(f"refresh / bound: x{med / bmed:.2f} (target {TARGET_RATIO:g})")


if __name__ == "__main__":
    main()
