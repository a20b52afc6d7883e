"""Plan the head placements for the demo's plate, then rehearse the plan on the simulated rig.

1. ``plan_placements``: where to stand (a room above the plate, 1-3 m away), with the predicted
   condition numbers and 1-sigma of the fused velocity; the demo's own heads are evaluated beside it.
2. ``SimulatedRig.with_heads(plan)``: the same rig with its heads where the plan says; register
   each head (ml pose), measure and fuse, and compare the errors with the prediction.
"""

import numpy as np

import sldv_core as sldv
from sldv_core.sim import plate_mesh

rig = sldv.SimulatedRig.default(seed=1, n_points=60)
mesh = plate_mesh(nx=6, ny=4)  # the rig's plate and clamp, coarsely meshed: the same surfaces
room = [[-2500.0, -2500.0, 300.0], [2800.0, 2700.0, 3000.0]]
plan = sldv.plan_placements(
    mesh,
    rig.measurement_points,
    rig.normals,
    room=room,
    targets=rig.targets,
    options=sldv.PlanOptions(
        ldv_sigma_mm_s=rig.ldv_sigma_mm_s,
        input_sigma=rig.input_sigma,
        n_directions=200,
        max_candidates=200,
        n_starts=3,
    ),
)
print(plan.summary())
demo = sldv.plan_placements(mesh, rig.measurement_points, rig.normals, existing=rig.heads, targets=rig.targets)
print(
    f"\nthe demo's heads: {int(demo.covered.sum())}/{len(demo.points)} points covered, condition median "
    f"{demo.condition_median:.3f}"
)

# Rehearsal: 20 simulated campaigns at the planned placements.
rehearsal = rig.with_heads(plan)
truth = rig.velocity(rig.measurement_points)
sq = np.zeros(len(truth))
for trial in range(20):
    e = np.empty((len(truth), len(plan.heads), 3))
    los = np.empty((len(truth), len(plan.heads)), complex)
    for k in range(len(plan.heads)):
        ts = rehearsal.register(k)
        fit = sldv.PoseOptions(input_sigma=rehearsal.input_sigma)
        pose = sldv.estimate_pose(rehearsal.scanner, ts.points, ts.inputs, names=ts.names, options=fit)
        inputs = rehearsal.scanner.inverse(pose.structure_to_head(rig.measurement_points))[0]
        e[:, k] = sldv.line_of_sight(rehearsal.scanner, pose, inputs)
        los[:, k] = rehearsal.measure_los(k, inputs)
    fused = sldv.fuse(e, los, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)
    err = fused.velocity - truth
    sq += (np.abs(err.real) ** 2 + np.abs(err.imag) ** 2).sum(axis=1)
ratio = np.sqrt(sq / (6 * 20)) / plan.sigma_mm_s
print(
    f"\nrehearsal, 20 campaigns: RMS error / predicted 1-sigma over the {len(ratio)} points: median "
    f"{np.median(ratio):.3f} (min {ratio.min():.3f}, max {ratio.max():.3f})"
)
