"""The whole campaign chain with the real command line against `sldv controller-sim` on loopback.

Empty file -> geometry and points -> three registered placements -> scan lists
-> scans over Modbus TCP -> fusion -> export, each step a `sldv` subprocess;
the fused ODS read back from the CSV export must match the simulator's truth.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
SEED = 4


def sldv(*args, ok=True):
    p = subprocess.run([sys.executable, "-m", "sldv_core.cli", *map(str, args)], capture_output=True, text=True,
                       env=ENV, cwd=ROOT, timeout=120)
    if ok:
        assert p.returncode == 0, f"sldv {' '.join(map(str, args))}: {p.stderr}"
    assert "Traceback" not in p.stderr, p.stderr
    return p


def write_obj(path: Path, mesh) -> None:
    """The structure as a Wavefront OBJ file, as a CAD export would give it."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces.tolist()]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def long_guard():
    """This test runs a dozen subprocesses: a longer guard than the Modbus tests' 30 s."""
    import signal

    def expired(signum, frame):
        raise TimeoutError("the campaign chain exceeded its 240 s guard")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(240)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def test_the_whole_chain_from_an_empty_file_to_the_fused_ods(tmp_path, cli_server, long_guard):
    pytest.importorskip("vtkmodules")  # the OBJ geometry is read through VTK
    rig = SimulatedRig.default(seed=SEED)
    # The structure and a subset of the simulator's measurement grid (ids kept).
    write_obj(tmp_path / "plate.obj", rig.mesh)
    pick = np.arange(0, len(rig.point_ids), 3)
    with open(tmp_path / "points.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "x", "y", "z"])
        for i in pick:
            w.writerow([rig.point_ids[i], *map(repr, rig.measurement_points[i].tolist())])
    run = tmp_path / "run.sldv"
    out = sldv("campaign", "new", run, "--geometry", tmp_path / "plate.obj", "--units", "mm",
               "--points", tmp_path / "points.csv").stdout
    assert f"created {run}: {len(pick)} measurement points" in out and "normals: from the nearest" in out

    for k in range(len(rig.heads)):
        pid = f"P{k + 1}"
        # What `sldv register-targets` records while the operator aims at each target.
        (tmp_path / f"{pid}_targets.csv").write_text(rig.register(k).to_csv())
        rig.scanner.save(tmp_path / "head.toml")
        out = sldv("campaign", "add-placement", run, "--id", pid, "--targets", tmp_path / f"{pid}_targets.csv",
                   "--scanner", tmp_path / "head.toml", "--input-sigma", rig.input_sigma).stdout
        assert f"stored placement {pid} in {run}" in out and "method: ml" in out
        out = sldv("aim", run, "--placement", pid, "--out", tmp_path / f"{pid}.scan.csv").stdout
        assert f"wrote {tmp_path / f'{pid}.scan.csv'}" in out
        server = cli_server("--head", str(k), "--seed", str(SEED), "--settle", "0", "--measure-period", "0")
        scan = sldv("scan", tmp_path / f"{pid}.scan.csv", "--out", run, "--placement", pid, "--port", server.port,
                    "--quiet")
        assert "measured" in scan.stdout
        server.kill()

    info = sldv("info", run).stdout
    assert "placements: 3" in info and "fused ODS: none" in info
    fused = sldv("fuse", run, "--ldv-sigma", rig.ldv_sigma).stdout
    assert f"stored the fused ODS in {run}" in fused
    sldv("export", run, "--csv", tmp_path / "ods.csv")
    report = sldv("report", run).stdout
    assert "Head placements" in report and "condition number of E" in report and "vs truth" not in report

    # The fused ODS against the simulator's truth at the same points.
    rows = [r for r in csv.DictReader(line for line in open(tmp_path / "ods.csv") if not line.startswith("#"))]
    assert [r["point_id"] for r in rows] == [rig.point_ids[i] for i in pick]
    done = [r for r in rows if r["fused"] == "1"]
    assert len(done) >= 0.85 * len(pick)
    est = np.array([[complex(float(r[f"v{c}_re"]), float(r[f"v{c}_im"])) for c in "xyz"] for r in done])
    xyz = np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in done])
    truth = rig.velocity(xyz)
    err = np.sqrt((np.abs(est - truth) ** 2).sum(axis=1))
    ref = np.sqrt((np.abs(truth) ** 2).sum(axis=1).mean())
    # LDV noise 0.2 mm/s and poses good to ~1 mm: about 0.5 mm/s rms on ~100 mm/s
    assert np.sqrt((err**2).mean()) < 2.0 and err.max() < 5.0 and ref > 50.0
    sd = np.array([[float(r[f"s{c}_re"]) for c in "xyz"] for r in done])
    z = (est.real - truth.real) / sd
    assert np.sqrt((z**2).mean()) < 2.5  # errors in line with the stated uncertainty
