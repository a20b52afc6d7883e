"""``sldv view --follow`` in a real window while ``sldv scan`` appends to the same file from another process."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")
pytest.importorskip("pymodbus")

from xwindow import xdotool  # noqa: E402  (the display fixture is our own Xvfb: conftest.py)

from sldv_core import Campaign, SimulatedRig, aim  # noqa: E402
from sldv_core.aiming import make_scan_list  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SLDV = [sys.executable, "-m", "sldv_core.cli"]
SEED, W, H = 3, 800, 600
BAD = 5  # the scan list's 6th point is aimed off the structure: no signal, a failed point


def _campaign(tmp_path):
    """The default rig's plate with two registered heads; P2's scan list (10 points hidden, one aimed off)."""
    rig = SimulatedRig.default(seed=SEED)
    path = tmp_path / "run.sldv"
    with Campaign.create(
        path, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points, normals=rig.normals
    ) as c:
        for k in range(2):
            c.add_placement(rig.scanner, pose=rig.heads[k])
    res = aim(rig.scanner, rig.heads[1], rig.measurement_points, normals=rig.normals, mesh=rig.mesh)
    sl = make_scan_list(res, rig.point_ids)
    inputs = np.array(sl.inputs)
    inputs[BAD] = [9.0, 9.0]  # past the plate's edge: the LDV sees nothing there
    sl = dataclasses.replace(sl, inputs=inputs)
    sl.save(tmp_path / "P2.scan.csv")
    return path, sl


class _Lines:
    """The lines a process prints, collected on a thread (its pipe never fills, it is never kept waiting)."""

    def __init__(self, stream, err):
        self.lines: list[str] = []
        self.err = err
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream):
        for line in stream:
            self.lines.append(line)

    def join(self):
        self._t.join(timeout=30)

    def counts(self) -> list[dict]:
        return [json.loads(s.split(" ", 1)[1]) for s in list(self.lines) if s.startswith("follow ")]

    def wait(self, test, timeout=60.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = [c for c in self.counts() if test(c)]
            if found:
                return found[0]
            time.sleep(0.1)
        raise AssertionError(f"no such count line in {timeout:g} s: {self.lines[-3:]}; {self.err.read_text()}")


def test_view_follows_a_scan_appending_from_another_process(display, tmp_path):
    path, sl = _campaign(tmp_path)
    shot = tmp_path / "follow.png"
    err = open(tmp_path / "viewer.err", "w")  # a file: read when something fails, never a full pipe
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    env["DISPLAY"] = display
    viewer = subprocess.Popen(
        [*SLDV, "view", path, "--follow", "--window-size", f"{W}x{H}", "--screenshot", shot],
        stdout=subprocess.PIPE,
        stderr=err,
        text=True,
        env=env,
        cwd=REPO,
    )
    sim = None
    try:
        out = _Lines(viewer.stdout, tmp_path / "viewer.err")
        first = out.wait(lambda c: True, timeout=120)  # the window is up and has looked once
        assert first["measurements"] == 0 and first["placements"]["P2"]["to measure"] == 0
        sim = subprocess.Popen(
            [*SLDV, "controller-sim", "--port", "0", "--head", "1", "--seed", str(SEED), "--settle", "0.03"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
        line = sim.stdout.readline()
        assert line.startswith("listening on "), sim.stderr.read()
        port = line.rsplit(":", 1)[1].strip()
        t0 = time.monotonic()
        scan = subprocess.run(
            [*SLDV, "scan", tmp_path / "P2.scan.csv", "--out", path, "--placement", "P2", "--port", port, "--quiet"],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=300,
        )
        scan_s = time.monotonic() - t0
        n = len(sl) - 1
        # the viewer never kept the scan waiting for the file: no lock error, every point stored
        assert scan.returncode == 3, scan.stderr
        assert f"placement P2: {n} measured, 0 already in the file, 1 failed" in scan.stdout
        assert "locked" not in scan.stderr and "Traceback" not in scan.stderr
        last = out.wait(lambda c: c["placements"]["P2"]["measured"] == n, timeout=30)
        found = xdotool(display, "search", "--name", "sldv view run.sldv")
        assert found.returncode == 0, found.stderr
        xdotool(display, "key", "--window", found.stdout.split()[0], "q")
        viewer.wait(timeout=60)
        out.join()
    finally:
        for proc in (viewer, sim):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
    err.close()
    assert viewer.returncode == 0, (tmp_path / "viewer.err").read_text()
    assert "Traceback" not in (tmp_path / "viewer.err").read_text()
    counts = out.counts()
    # the viewer looked while the scan ran: counts in between, each one growing, never ahead of the file
    seen = [c["placements"]["P2"]["measured"] for c in counts]
    assert seen == sorted(seen) and seen[-1] == n
    between = [m for m in seen if 0 < m < n]
    assert len(between) >= 2, (seen, scan_s)
    # ... and the last look is the file: measured, failed (with its reason), hidden
    with Campaign.open(path, readonly=True) as c:
        assert len(c.measured_points("P2")) == n
        status, _ = c.scan_status()
    failed = {pt: why for (pid, pt), (s, why) in status.items() if pid == "P2" and s == "failed"}
    hidden = [pt for (pid, pt), (s, _) in status.items() if pid == "P2" and s == "hidden"]
    assert list(failed) == [sl.point_ids[BAD]] and "signal not OK (level 0 %)" in failed[sl.point_ids[BAD]]
    assert last["placements"]["P2"] == {
        "measured": n,
        "to measure": 0,
        "failed": 1,
        "hidden": len(hidden),
        "out of range": 0,
        "not in the scan": len(sl) + len(sl.skipped) - n - 1 - len(hidden),
    }
    assert len(hidden) == len(sl.skipped) == 10
    assert last["placements"]["P1"]["measured"] == 0 and last["measurements"] == n
    # the picture: measured points green, the failed one red, the hidden ones blue
    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB")).astype(int)
    body = img[60 : H - 100, 100:]  # away from the text and the legend
    r, g, b = body[..., 0], body[..., 1], body[..., 2]
    assert ((g > 130) & (r < 80) & (b < 100)).sum() > 2000  # 139 green spheres
    assert ((r > 180) & (g < 70) & (b < 70)).sum() > 10  # the failed point
    assert ((b > 120) & (r < 90) & (g < 110)).sum() > 40  # the 10 hidden ones
