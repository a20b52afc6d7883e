"""Rehearse a test on an FE model and correlate the fused ODS with the FE modes (MAC).

An FE model of a simply supported plate (450 x 300 mm, thin-shell quadrilaterals, nodes in metres, its first
five modes) is written as a UNV file with pyuff. sldv reads its geometry and modes, puts the simulated rig on
it vibrating in mode 3, registers three head placements, aims, scans into a campaign, fuses, and prints the
MAC of the fused ODS against every FE mode. Needs pyuff (pip install 'sldv[uff]').
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyuff

from sldv_core import (
    Campaign,
    PoseOptions,
    SimulatedRig,
    aim,
    correlate,
    estimate_pose,
    fuse_campaign,
    make_scan_list,
    read_geometry,
    read_modes,
)

# ---- the FE model: nodes (m), quadrilateral shells (FE descriptor 94), modes sin(m pi x/a) sin(n pi y/b)
a, b, nx, ny = 0.45, 0.30, 10, 7
x, y = np.meshgrid(np.linspace(0, a, nx), np.linspace(0, b, ny), indexing="ij")
xyz = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
ids = np.arange(1, len(xyz) + 1)
grid = ids.reshape(nx, ny)
orders = [(1, 1), (2, 1), (1, 2), (3, 1), (2, 2)]
freq = [50.0 * ((m / a) ** 2 + (n / b) ** 2) / ((1 / a) ** 2 + (1 / b) ** 2) for m, n in orders]
sets = [
    dict(
        type=164,
        units_code=1,
        units_description="SI: Meter (newton)",
        temp_mode=2,
        length=1.0,
        force=1.0,
        temp=1.0,
        temp_offset=273.15,
    ),
    pyuff.prepare_15(
        node_nums=ids.tolist(),
        def_cs=[0] * len(ids),
        disp_cs=[0] * len(ids),
        color=[1] * len(ids),
        x=xyz[:, 0],
        y=xyz[:, 1],
        z=xyz[:, 2],
    ),
]
for k, ((m, n), f) in enumerate(zip(orders, freq)):
    w = np.sin(m * np.pi * xyz[:, 0] / a) * np.sin(n * np.pi * xyz[:, 1] / b)
    sets.append(
        pyuff.prepare_55(
            model_type=1,
            analysis_type=2,
            data_ch=2,
            spec_data_type=8,
            data_type=2,
            n_data_per_node=3,
            load_case=1,
            mode_n=k + 1,
            freq=f,
            modal_m=1.0,
            modal_damp_vis=0.0,
            modal_damp_his=0.0,
            node_nums=ids,
            r1=0 * w,
            r2=0 * w,
            r3=w,
            id1=f"mode {k + 1}",
            id2="NONE",
            id3="NONE",
            id4="NONE",
            id5="NONE",
        )
    )
model = Path("plate_model.unv")
pyuff.UFF(str(model)).write_sets(sets, mode="overwrite")
with open(model, "a") as fh:  # the elements, dataset 2412, in its fixed-width text form
    fh.write("    -1\n  2412\n")
    for label, (i, j) in enumerate(((i, j) for i in range(nx - 1) for j in range(ny - 1)), start=1):
        quad = (grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1])
        fh.write(f"{label:10d}{94:10d}{1:10d}{1:10d}{7:10d}{4:10d}\n" + "".join(f"{q:10d}" for q in quad) + "\n")
    fh.write("    -1\n")

# ---- read it: geometry in mm, modes
geometry = read_geometry(model)
modes = read_modes(model)
print(geometry.describe())
print(modes.summary())

# ---- the rehearsal: the simulated rig on the model, in FE mode 3, registered, aimed, scanned
rig = SimulatedRig.from_geometry(geometry, modes=modes, mode=3, seed=7)
campaign = Campaign.create(
    "rehearsal.sldv",
    overwrite=True,
    name="plate rehearsal",
    mesh=rig.mesh,
    point_ids=rig.point_ids,
    points=rig.measurement_points,
    normals=rig.normals,
    meta={"ldv_sigma_mm_s": rig.ldv_sigma_mm_s},
)
with campaign:
    for k in range(len(rig.heads)):
        targets = rig.register(k)
        fit = PoseOptions(input_sigma=rig.input_sigma)
        pose = estimate_pose(rig.scanner, targets.points, targets.inputs, names=targets.names, options=fit)
        pid = campaign.add_placement(rig.scanner, targets=targets, pose=pose)
        scan = make_scan_list(
            aim(rig.scanner, pose.pose, rig.measurement_points, normals=rig.normals, mesh=rig.mesh), rig.point_ids
        )
        for point_id, inputs in zip(scan.point_ids, scan.inputs):
            value = rig.measure_los(k, inputs[None, :])
            if np.isfinite(value).all():
                campaign.append_measurement(pid, point_id, value, frequency_hz=[rig.frequency_hz], inputs=inputs)
        print(f"placement {pid}: {len(targets)} targets, {len(scan)} points scanned")
    fusion = fuse_campaign(campaign)

# ---- correlate: the campaign's point ids are the FE node ids
result = correlate(fusion.velocity[:, :, 0], fusion.point_ids, modes, frequency_hz=rig.frequency_hz)
print(result.summary())
print(f"best match: FE mode {result.best_mode_number} at {result.best_frequency_hz:.4g} Hz, MAC {result.best_mac:.4f}")
assert result.best_mode_number == 3 and result.best_mac > 0.99
