"""`sldv scan` into a campaign it may not write: one clear line, and the mirrors never move.

The file is made really unwritable: as root (who ignores file modes) it is made
immutable with ``chattr +i``; otherwise its mode and its folder's are read-only.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.aiming import ScanList
from sldv_core.campaign import Campaign
from sldv_core.sim import SimulatedRig

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture()
def unwritable():
    undo = []

    def make(path: Path) -> None:
        if os.geteuid() == 0:
            chattr = shutil.which("chattr")
            assert chattr, "chattr (e2fsprogs) is needed to make a file unwritable for root"
            subprocess.run([chattr, "+i", str(path)], check=True)
            undo.append([chattr, "-i", str(path)])
        else:
            os.chmod(path, 0o444)
            os.chmod(path.parent, 0o555)
            undo.append(lambda: os.chmod(path.parent, 0o755))
        assert not os.access(path, os.W_OK)

    yield make
    for u in undo:
        subprocess.run(u, check=True) if isinstance(u, list) else u()


def test_scan_into_a_read_only_campaign_fails_before_the_mirrors_move(start_sim, tmp_path, unwritable):
    sim = start_sim()
    camp = tmp_path / "ro.sldv"
    with Campaign.create(camp, point_ids=["a", "b"], points=np.zeros((2, 3))) as c:
        c.add_placement(SimulatedRig.default(n_points=1).scanner)
    ScanList(["a", "b"], [[0.5, 0.5], [1.0, -1.0]]).save(tmp_path / "s.csv")
    unwritable(camp)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli.scan",
            str(tmp_path / "s.csv"),
            "--out",
            str(camp),
            "--placement",
            "P1",
            "--port",
            str(sim.port),
        ],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        f"sldv scan: error: {camp}: read-only: this user may not write the campaign file (or its folder)"
    ]
    assert sim.requests == 0  # the controller was never asked anything: no mirror moved
    assert Campaign.load(camp).n_measurements == 0
