"""A 1000-point scan against the controller simulator with zero settle time. Target: over 100 points/s.

The scan list comes from aiming head 0 of SimulatedRig.default(n_points=1000);
measurements go to a campaign file (SQLite, durable on every append) and, for
comparison, to an in-memory sink.

    .venv/bin/python benchmarks/modbus_scan.py [--n 1000]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _modbus_common import SimProcess

from sldv_core.aiming import aim, make_scan_list
from sldv_core.campaign import Campaign
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions
from sldv_core.modbus.runner import MemorySink, run_scan
from sldv_core.sim import SimulatedRig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    args = ap.parse_args()
    rig = SimulatedRig.default(seed=0, n_points=args.n)
    sl = make_scan_list(aim(rig.scanner, rig.heads[0], rig.measurement_points), rig.point_ids)
    print(f"{len(sl)}-point scan of head 0 (SimulatedRig.default), simulator settle 0 s, measure period 0 s")
    with (
        SimProcess("--rig", "default", "--head", "0", "--settle", "0", "--measure-period", "0") as sim,
        ScannerController("127.0.0.1", sim.port, options=ControllerOptions(poll_interval_s=0.0)) as ctl,
    ):
        rep = run_scan(ctl, sl, MemorySink(), "H0")
        print(
            f"  in-memory sink : {len(rep.measured)} points in {rep.elapsed_s:.2f} s = {rep.points_per_s:.0f} points/s"
        )
        with tempfile.TemporaryDirectory() as tmp:
            camp = Campaign.create(Path(tmp) / "bench.sldv", point_ids=rig.point_ids, points=rig.measurement_points)
            pid = camp.add_placement(rig.scanner)
            rep = run_scan(ctl, sl, camp, pid)
            camp.close()
            n_file = len(Campaign.load(Path(tmp) / "bench.sldv").measurements)
        print(
            f"  campaign file  : {len(rep.measured)} points in {rep.elapsed_s:.2f} s = "
            f"{rep.points_per_s:.0f} points/s ({n_file} in the file)"
        )
    print(f"  target > 100 points/s: {'met' if rep.points_per_s > 100 else 'NOT met'}")


if __name__ == "__main__":
    main()
