"""Readings that three instruments would export, for the simulated plate: the files `sldv campaign import` reads.

Run: ``python examples/instrument_readings.py [FOLDER]`` (default ``import-demo``). It writes FOLDER/run.sldv
(the plate's campaign, no placements yet), and what each instrument would give for one head placement:
H1.csv (a three-head 3D SLDV's export: spectra with beam directions, in m/s), H2.uff with H2.beams.csv (a
scanning vibrometer's UFF spectra, the beams beside), H3.uff with H3.beams.csv (a single-point LDV on a DAQ:
time series of the steady sine, each with the shaker's reference channel). docs/campaign-workflow.md imports
them.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pyuff

from sldv_core import Campaign, SimulatedRig

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "import-demo")
out.mkdir(exist_ok=True)
rig = SimulatedRig.default(seed=2, n_points=60, ldv_sigma_mm_s=0.0)
Campaign.create(
    out / "run.sldv",
    overwrite=True,
    name="imported plate",
    mesh=rig.mesh,
    point_ids=rig.point_ids,
    points=rig.measurement_points,
    normals=rig.normals,
).close()
x, v, f0 = rig.measurement_points, rig.velocity(rig.measurement_points), rig.frequency_hz
beams = []
for head in rig.heads:
    d = head.translation - x
    beams.append(d / np.linalg.norm(d, axis=1)[:, None])
los = [np.einsum("ij,ij->i", e, v) for e in beams]

# H1, a three-head 3D SLDV's export: spectra with beam directions, in m/s.
rows = ["point_id,frequency_hz,re,im,ex,ey,ez"]
for pid, val, e in zip(rig.point_ids, los[0] / 1000, beams[0]):
    rows.append(f"{pid},{f0},{val.real},{val.imag},{e[0]},{e[1]},{e[2]}")
(out / "H1.csv").write_text("\n".join(rows) + "\n")


def record(node, xs, data, func_type, ent="LDV"):
    return dict(
        type=58,
        binary=0,
        func_type=func_type,
        rsp_node=int(node),
        rsp_dir=0,
        ref_node=0,
        ref_dir=0,
        id1="LDV",
        id2="NONE",
        id3="NONE",
        id4="NONE",
        id5="NONE",
        rsp_ent_name=ent,
        ref_ent_name="REF",
        ordinate_spec_data_type=11,
        ordinate_len_unit_exp=1,
        orddenom_spec_data_type=0,
        ordinate_axis_units_lab="mm/s",
        abscissa_spacing=1,
        abscissa_spec_data_type=17 if func_type == 1 else 18,
        data=data,
        x=np.asarray(xs, float),
    )


def beams_csv(path, e):
    path.write_text("point_id,ex,ey,ez\n" + "".join(f"{p},{a},{b},{c}\n" for p, (a, b, c) in zip(rig.point_ids, e)))


# H2, a 1D scanning vibrometer's UFF export: spectra (two lines), beams beside.
uff = pyuff.UFF(str(out / "H2.uff"))
uff.write_sets(
    [record(p, [f0, f0 + 1], np.array([val, val]), 0) for p, val in zip(rig.point_ids, los[1])], mode="overwrite"
)
beams_csv(out / "H2.beams.csv", beams[1])

# H3, a single-point LDV on a DAQ: 1 s of the steady sine per point, each with the shaker's reference
# channel (node 999), recorded one point at a time, so each record starts at another phase.
rng = np.random.default_rng(0)
t = np.arange(4096) / 4096.0
sets = []
for p, val in zip(rig.point_ids, los[2]):
    phase = rng.uniform(0, 2 * np.pi)
    sets.append(record(999, t, np.cos(2 * np.pi * f0 * t + phase), 1, ent="REF"))
    sets.append(record(p, t, np.real(val * np.exp(1j * (2 * np.pi * f0 * t + phase))), 1))
pyuff.UFF(str(out / "H3.uff")).write_sets(sets, mode="overwrite")
beams_csv(out / "H3.beams.csv", beams[2])
print(f"wrote {out}/H1.csv, H2.uff, H3.uff and the beams; the plate vibrates at {f0:.3f} Hz")
