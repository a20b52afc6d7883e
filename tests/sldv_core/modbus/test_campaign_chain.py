"""The whole campaign chain with the real command line against `sldv controller-sim` on loopback.

Empty file -> geometry (a shared OROS Modal UFF export) and its nodes as points -> three
registered placements -> scan lists -> scans over Modbus TCP against the simulator playing that
structure in a known nodal ODS -> fusion -> export, each step a `sldv` subprocess; the fused ODS
read back from the CSV export must match the simulator's truth.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[3]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
SEED = 4
CYLINDER = ROOT / "tests" / "data" / "uff" / "oros_modal_cylinder_15_2412.uff"  # shared: OROS Modal export


def sldv(*args, ok=True):
    p = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=ROOT,
        timeout=120,
    )
    if ok:
        assert p.returncode == 0, f"sldv {' '.join(map(str, args))}: {p.stderr}"
    assert "Traceback" not in p.stderr, p.stderr
    return p


def write_ods_uff(path: Path, geometry) -> np.ndarray:
    """A nodal ODS of the structure (UFF dataset 55, as sldv exports one): the simulator's truth."""
    from sldv_core import Campaign
    from sldv_core.geometry import export_uff

    x, y, z = geometry.nodes.T
    # Smooth and fully 3D: bending about two axes, a breathing mode, a twist; complex (phase varies).
    ods = np.c_[
        60.0 * np.cos(z / 40.0) + 25j * y / 83.0,
        45.0 * np.sin(z / 50.0 + 0.3) - 30j * x / 83.0,
        20.0 + 35.0 * (x / 83.0) ** 2 + 10j * z / 50.0,
    ]
    c = Campaign(point_ids=[str(n) for n in geometry.node_ids], points=geometry.nodes)
    export_uff(path, c, ods=ods, ods_frequency_hz=[120.0], spectra=False)
    return ods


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
    from sldv_core import read_geometry
    from sldv_core.geometry import read_ods

    pytest.importorskip("pyuff")
    geometry = read_geometry(CYLINDER)
    write_ods_uff(tmp_path / "ods.uff", geometry)
    ids, ods, _ = read_ods(tmp_path / "ods.uff")  # as the simulator reads it (6 significant digits)
    assert ids.tolist() == geometry.node_ids.tolist()
    # The simulator's rig, built in-process the same way, stands in for the operator's knowledge of
    # where the targets are and what the mirror feedback reads on them.
    rig = SimulatedRig.from_geometry(geometry, ods=ods, frequency_hz=120.0, seed=SEED)
    sim_args = [
        "--geometry",
        str(CYLINDER),
        "--ods",
        str(tmp_path / "ods.uff"),
        "--seed",
        str(SEED),
        "--settle",
        "0",
        "--measure-period",
        "0",
    ]

    run = tmp_path / "run.sldv"
    # A grid over the surface: points inside the facets (beams aimed at rim nodes can slip past the edge).
    out = sldv("campaign", "new", run, "--geometry", CYLINDER, "--grid", "12").stdout
    n_points = int(
        re.search(rf"created {re.escape(str(run))}: (\d+) measurement points from a 12 mm grid", out).group(1)
    )
    assert n_points > 100 and "normals: from the nearest surface triangle" in out
    rig.scanner.save(tmp_path / "head.toml")
    for k in range(len(rig.heads)):
        pid = f"P{k + 1}"
        # What `sldv register-targets` records while the operator aims at each target.
        (tmp_path / f"{pid}_targets.csv").write_text(rig.register(k).to_csv())
        out = sldv(
            "campaign",
            "add-placement",
            run,
            "--id",
            pid,
            "--targets",
            tmp_path / f"{pid}_targets.csv",
            "--scanner",
            tmp_path / "head.toml",
            "--input-sigma",
            rig.input_sigma,
        ).stdout
        assert f"stored placement {pid} in {run}" in out and "method: ml" in out
        out = sldv("aim", run, "--placement", pid, "--out", tmp_path / f"{pid}.scan.csv").stdout
        assert f"wrote {tmp_path / f'{pid}.scan.csv'}" in out
        server = cli_server("--head", str(k), *sim_args)
        # Exit status 3: some beams aimed at nodes on the rims slip past the edge (signal lost); the
        # scan lists them and the rest is stored.
        scan = sldv(
            "scan",
            tmp_path / f"{pid}.scan.csv",
            "--out",
            run,
            "--placement",
            pid,
            "--port",
            server.port,
            "--quiet",
            ok=False,
        )
        assert scan.returncode in (0, 3), scan.stderr
        got = re.search(
            r"placement \S+: (\d+) measured, 0 already in the file, (\d+) failed, of (\d+) points", scan.stdout
        )
        assert got, scan.stdout
        n_ok, n_failed, n_all = map(int, got.groups())
        assert n_ok >= 0.9 * n_all and n_ok + n_failed == n_all, scan.stdout
        server.kill()

    info = sldv("info", run).stdout
    assert "placements: 3" in info and "fused ODS: none" in info
    fused = sldv("fuse", run, "--ldv-sigma", rig.ldv_sigma_mm_s).stdout
    assert f"stored the fused ODS in {run}" in fused
    sldv("export", run, "--csv", tmp_path / "ods.csv")
    report = sldv("report", run).stdout
    assert "Head placements" in report and "condition number of E" in report and "vs truth" not in report

    # The fused ODS against the simulator's truth at the same points.
    rows = [r for r in csv.DictReader(line for line in open(tmp_path / "ods.csv") if not line.startswith("#"))]
    assert len(rows) == n_points
    done = [r for r in rows if r["fused"] == "1"]
    assert len(done) >= 30, f"only {len(done)} of {n_points} points fused"
    est = np.array([[complex(float(r[f"v{c}_re"]), float(r[f"v{c}_im"])) for c in "xyz"] for r in done])
    truth = rig.velocity(np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in done]))
    err = np.sqrt((np.abs(est - truth) ** 2).sum(axis=1))
    ref = np.sqrt((np.abs(truth) ** 2).sum(axis=1).mean())
    # LDV noise 0.2 mm/s per part and poses from 8 targets: errors well under 5 % of the motion
    # LDV noise 0.2 mm/s per part and poses from 8 targets: about 0.5 mm/s. A beam aimed with an estimated
    # pose at a point beside an edge may land on another surface: at most 2 such points are allowed.
    good = err < 0.03 * ref
    assert ref > 40.0 and good.sum() >= len(err) - 2, np.sort(err)[-5:]
    assert np.sqrt((err[good] ** 2).mean()) < 1.0
    sd = np.array([[float(r[f"s{c}_re"]) for c in "xyz"] for r in done])
    z = (est.real - truth.real)[good] / sd[good]
    assert 0.4 < np.sqrt((z**2).mean()) < 2.0  # errors in line with the stated uncertainty
