"""Aim + measure round trip to the controller simulator on loopback (settle time excluded: --settle 0).

Target: median under 5 ms. The simulator runs in its own process (pymodbus
asyncio server), the client is the synchronous ScannerController.

    .venv/bin/python benchmarks/modbus_roundtrip.py [--n 1000]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _modbus_common import SimProcess

from sldv_core.aiming import aim
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions
from sldv_core.sim import SimulatedRig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    args = ap.parse_args()
    rig = SimulatedRig.default(seed=0, n_points=150)
    inputs = aim(rig.scanner, rig.heads[0], rig.measurement_points).inputs
    pts = inputs[np.random.default_rng(0).integers(0, len(inputs), args.n + 50)]
    with (
        SimProcess("--rig", "default", "--head", "0", "--settle", "0", "--measure-period", "0") as sim,
        ScannerController("127.0.0.1", sim.port, options=ControllerOptions(poll_interval_s=0.0)) as ctl,
    ):
        for x, y in pts[:50]:  # warm up
            ctl.aim_and_measure(x, y)
        req0 = ctl.transport.stats["requests"]
        times = []
        for x, y in pts[50:]:
            t0 = time.perf_counter()
            ctl.aim_and_measure(x, y)
            times.append(time.perf_counter() - t0)
        reqs = (ctl.transport.stats["requests"] - req0) / args.n
    ms = np.array(times) * 1e3
    print(
        f"aim + measure round trip over Modbus TCP loopback, {args.n} points of SimulatedRig.default head 0, settle 0 s"
    )
    print(
        f"  median {statistics.median(ms):.3f} ms   p10 {np.percentile(ms, 10):.3f} ms   "
        f"p90 {np.percentile(ms, 90):.3f} ms   max {ms.max():.3f} ms"
    )
    print(
        f"  requests per aim + measure: {reqs:.2f}   (target: median < 5 ms: "
        f"{'met' if statistics.median(ms) < 5 else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
