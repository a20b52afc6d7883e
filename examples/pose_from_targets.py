"""Register a head from its targets: the published method beside sldv's maximum-likelihood method.

Run: python examples/pose_from_targets.py
"""

from pathlib import Path

import numpy as np

import sldv_core as sldv

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

targets = sldv.read_targets(DATA / "chen_zhu2016_table1.csv")
scanner = sldv.Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)

# The paper's method needs a tape-measured range per target...
paper = sldv.estimate_pose(
    scanner,
    targets.points,
    targets.inputs,
    method="chen-zhu-2016",
    initial_ranges=targets.initial_ranges,
    names=targets.names,
)
# ...ours needs none, reports its uncertainty and names targets that disagree.
ml = sldv.estimate_pose(scanner, targets.points, targets.inputs, names=targets.names)
print(ml.summary())

print("\nchen-zhu-2016 T (mm):", np.round(paper.translation, 2))
print("ml            T (mm):", np.round(ml.translation, 2), "+-", np.round(ml.std[3:], 2))

# Targets 1 and 3 sit at the extremes of the X voltage: free the X gain and they agree.
free_gain = sldv.PoseOptions(calibrate=["gain_x"])
cal = sldv.estimate_pose(scanner, targets.points, targets.inputs, names=targets.names, options=free_gain)
g = cal.calibration["gain_x"]
print(f"\nself-calibrated X gain: {g['value']:.4f} +- {g['std']:.4f} deg/V; excluded now: {cal.excluded or 'none'}")
every = sldv.estimate_pose(scanner, targets.points, targets.inputs, options=sldv.PoseOptions(detect_outliers=False))
print(
    f"rms residual over all 12 targets: {every.rms_residual_input:.4f} V with the nominal gain, "
    f"{cal.rms_residual_input:.4f} V with the calibrated one"
)
