"""A campaign in progress (any number of placements, nothing fused) in pv.read, sldv view and the follower."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
Image = pytest.importorskip("PIL.Image")

from sldv_core import Campaign, SimulatedRig, aim  # noqa: E402

N_P2 = 10  # points P2 has measured so far


def _in_progress(path, *, n_points=40):
    """P1 scanned, P2 scanned in part (N_P2 points, the next 5 recorded as to measure, 1 failed), P3 not registered."""
    rig = SimulatedRig.default(seed=2, n_points=n_points)
    c = Campaign.create(path, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points)
    for k in range(2):
        pid = c.add_placement(rig.scanner, pose=rig.heads[k])
        x = aim(rig.scanner, rig.heads[k], rig.measurement_points).inputs
        n = len(rig.point_ids) if k == 0 else N_P2
        for point, inputs in zip(rig.point_ids[:n], x[:n]):
            c.append_measurement(pid, point, rig.measure_los(k, inputs[None]), frequency_hz=[45.0], inputs=inputs)
    c.record_scan_status("P2", {p: ("to measure", "") for p in rig.point_ids[N_P2 : N_P2 + 5]})
    c.record_scan_status("P2", {rig.point_ids[N_P2 + 5]: ("failed", "signal not OK (level 0 %)")})
    c.add_placement(rig.scanner)  # P3: not registered yet
    c.close()
    return rig


def test_pv_read_shows_the_heads_lines_measured_points_and_what_is_missing(tmp_path):
    rig = _in_progress(tmp_path / "run.sldv")
    with _no_warning():
        mb = pv.read(tmp_path / "run.sldv")
    assert list(mb["heads"].keys()) == ["P1", "P2"]
    assert mb["lines_of_sight"]["P1"].n_cells == len(rig.point_ids) and mb["lines_of_sight"]["P2"].n_cells == N_P2
    count = mb["points"]["n_heads_measured"]
    assert count.tolist() == [2] * N_P2 + [1] * (len(rig.point_ids) - N_P2)
    assert mb.field_data["sldv_missing"][0] == (
        "not fused yet: 2 (P1, P2) of the 3 registered placements fusion needs; not registered: P3; "
        f"0 of {len(rig.point_ids)} points measured by 3 heads"
    )
    assert "velocity_real" not in mb["points"].point_data


class _no_warning:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
        return False


def test_sldv_view_opens_a_campaign_that_cannot_be_fused(tmp_path):
    rig = _in_progress(tmp_path / "run.sldv")
    shot = tmp_path / "view.png"
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli",
            "view",
            tmp_path / "run.sldv",
            "--off-screen",
            "--screenshot",
            shot,
            "--window-size",
            "640x480",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == (
        "sldv view: note: run.sldv: placement 'P3' has no estimated pose; register it first: "
        "showing the scan's progress"
    )
    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    green = (g > 130) & (r < 80) & (b < 100)
    red = (r > 180) & (g < 70) & (b < 70)
    assert green.sum() > 50 and red.sum() > 5  # P2 shown (the last to scan): measured and the failed point
    assert len(rig.point_ids) == 40


def test_the_follower_reads_only_what_was_appended_since_its_last_look(tmp_path):
    from sldv_pyvista.follow import STATUS_COLOURS, CampaignFollower

    rig = _in_progress(tmp_path / "run.sldv")
    reader = Campaign.open(tmp_path / "run.sldv", readonly=True)
    p = pv.Plotter(off_screen=True, window_size=(400, 300))
    f = CampaignFollower(p, reader, follow=False)
    n = len(rig.point_ids)
    c = f.counts()
    assert c["measurements"] == n + N_P2 and f.shown == "P2"
    assert c["placements"]["P2"] == {
        "measured": N_P2,
        "to measure": 5,
        "failed": 1,
        "hidden": 0,
        "out of range": 0,
        "not in the scan": n - N_P2 - 6,
    }
    colours = f._points.point_data["sldv_colour"]
    assert tuple(colours[0]) == STATUS_COLOURS["measured"] and tuple(colours[N_P2]) == STATUS_COLOURS["to measure"]
    assert tuple(colours[N_P2 + 5]) == STATUS_COLOURS["failed"]
    # another handle (a scan) appends: the next look reads those rows only
    x = aim(rig.scanner, rig.heads[1], rig.measurement_points).inputs
    with Campaign.open(tmp_path / "run.sldv") as w:
        for k in range(N_P2, N_P2 + 3):
            w.append_measurement(
                "P2", rig.point_ids[k], rig.measure_los(1, x[k][None]), frequency_hz=[45.0], inputs=x[k]
            )
    c = f.refresh()
    assert c["measurements"] == n + N_P2 + 3 and c["placements"]["P2"]["measured"] == N_P2 + 3
    assert c["placements"]["P2"]["to measure"] == 2 and f.last[1] == rig.point_ids[N_P2 + 2]
    assert f.plotter.actors["sldv lines P2"].mapper.dataset.n_cells == N_P2 + 3
    # the readings of P2 as colours: |v| from dark to bright, measured points only
    assert f.toggle_readings() == "readings"
    colours = np.array(f._points.point_data["sldv_colour"], int)
    amp = np.abs([complex(reader.measurement("P2", p).value[0]) for p in rig.point_ids[: N_P2 + 3]])
    brightness = colours[: N_P2 + 3].sum(axis=1)
    assert np.corrcoef(amp, brightness)[0, 1] > 0.99
    assert f.next_placement() == "P3" and f.counts()["placements"]["P3"]["not in the scan"] == n
    # a record damaged meanwhile: the timer's look says so once, in one line and in the window, and goes on
    import sqlite3

    with Campaign.open(tmp_path / "run.sldv") as w:
        w.record_scan_status("P2", {rig.point_ids[20]: ("failed", "no signal")})
    with sqlite3.connect(tmp_path / "run.sldv") as db:
        db.execute("UPDATE scan_status SET reason = 'fine' WHERE reason = 'no signal'")
    f._last_look = -np.inf
    f._on_timer()
    assert f.error == (
        f"FileFormatError: {tmp_path / 'run.sldv'}: damaged campaign file (the scan status of point "
        f"{rig.point_ids[20]!r} from placement 'P2' fails its checksum)"
    )
    assert "sldv error" in p.actors
    f.close()
    p.close()
