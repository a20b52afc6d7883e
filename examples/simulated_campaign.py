"""A 3D SLDV campaign end to end on the simulated rig, with the public API.

Register each of three head placements on targets, aim at the measurement
grid, scan (each measurement appended durably to the campaign file), then fuse
the line-of-sight velocities into the 3D operational deflection shape and
compare it with the known truth.

Run: python examples/simulated_campaign.py [OUTPUT_FOLDER]  (the campaign file is kept only with a folder)
"""

import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np

from sldv_core.aiming import aim, make_scan_list
from sldv_core.campaign import Campaign, fuse_campaign
from sldv_core.pose import PoseOptions, estimate_pose
from sldv_core.sim import SimulatedRig

# The visibility check (points hidden behind the structure) needs VTK; without it aim() skips that check.
mesh_if_vtk = None
# Give a folder to keep the campaign file; otherwise it goes to a temporary folder removed at exit.
scratch = tempfile.TemporaryDirectory()
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(scratch.name)
rig = SimulatedRig.default(seed=1, n_points=60)
if importlib.util.find_spec("vtkmodules") is not None:
    mesh_if_vtk = rig.mesh
path = out / "example.sldv"
campaign = Campaign.create(
    path,
    overwrite=True,
    name="example",
    mesh=rig.mesh,
    point_ids=rig.point_ids,
    points=rig.measurement_points,
    normals=rig.normals,
)

fit = PoseOptions(input_sigma=rig.input_sigma)  # the rig's input noise is known: the ml fit need not estimate it
for k in range(len(rig.heads)):
    targets = rig.register(k)  # aim at the registration targets: inputs with noise
    pose = estimate_pose(rig.scanner, targets.points, targets.inputs, names=targets.names, options=fit)
    pid = campaign.add_placement(rig.scanner, targets=targets, pose=pose, true_pose=rig.heads[k])
    scan = make_scan_list(
        aim(rig.scanner, pose.pose, rig.measurement_points, normals=rig.normals, mesh=mesh_if_vtk), rig.point_ids
    )
    for point_id, inputs in zip(scan.point_ids, scan.inputs):
        value = rig.measure_los(k, inputs[None, :])
        campaign.append_measurement(pid, point_id, value, frequency_hz=[rig.frequency_hz], inputs=inputs)
    print(
        f"{pid}: pose error {np.linalg.norm(pose.translation - rig.heads[k].translation):.2f} mm, "
        f"{len(scan)} points measured"
    )
campaign.close()

loaded = Campaign.load(path)
# Point ids, LDV signs, lines of sight (from the stored inputs) and pose covariances all come from the file.
result = fuse_campaign(loaded, ldv_sigma_mm_s=rig.ldv_sigma_mm_s)  # fusing only reads the campaign
velocity = result.velocity[:, :, 0]  # the one frequency line
loaded.store_fusion(result)  # kept with the campaign: sldv report, export and the viewers show it
assert loaded.load_fusion().velocity.tobytes() == result.velocity.tobytes()

truth = rig.velocity(loaded.points)
ok = result.fused
error = np.sqrt((np.abs(velocity[ok] - truth[ok]) ** 2).sum(axis=1))
n_points = len(result.point_ids)
print(
    f"fused {ok.sum()} of {n_points} points; rms error {np.sqrt((error**2).mean()):.3f} mm/s "
    f"(truth rms {np.sqrt((np.abs(truth) ** 2).sum(axis=1).mean()):.1f} mm/s)"
)
assert ok.sum() >= 0.9 * n_points and np.sqrt((error**2).mean()) < 2.0
