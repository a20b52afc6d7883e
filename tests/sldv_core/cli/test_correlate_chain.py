"""The rehearsal on the user's structure: an FE plate model (UNV, metres) -> simulated rig in FE mode K ->
registration, aiming, scan into a campaign -> ``sldv correlate`` finds mode K.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

from uffwriter import elements_2412, write_uff  # noqa: E402

from sldv_core import (  # noqa: E402
    Campaign,
    PoseOptions,
    SimulatedRig,
    aim,
    estimate_pose,
    make_scan_list,
    read_geometry,
    read_modes,
)
from sldv_core.cli import main  # noqa: E402
from sldv_core.cli.correlate import fused_ods  # noqa: E402

_spec = importlib.util.spec_from_file_location(
    "_modes_uff", Path(__file__).resolve().parents[1] / "geometry" / "test_modes_uff.py"
)
_m = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_m)


def plate_unv(path):
    """The analytic plate (nodes in metres, dataset 164) with its quadrilateral shell elements and 5 modes."""
    xyz, freq, shapes, ids = _m.write_plate_unv(path, dataset=55)
    nx, ny = 9, 7  # plate_modes' grid, x-major
    grid = ids.reshape(nx, ny)
    quads = [
        [grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1]] for i in range(nx - 1) for j in range(ny - 1)
    ]
    write_uff(path, [elements_2412((k + 1, 94, q) for k, q in enumerate(quads))], append=True)  # thin shell quads
    return xyz, freq, shapes, ids


def simulate_campaign(rig, path):
    camp = Campaign.create(
        path,
        overwrite=True,
        name="rehearsal",
        mesh=rig.mesh,
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
    )
    with camp:
        for k in range(len(rig.heads)):
            targets = rig.register(k)
            res = estimate_pose(
                rig.scanner,
                targets.points,
                targets.inputs,
                names=targets.names,
                options=PoseOptions(input_sigma=rig.input_sigma),
            )
            pid = camp.add_placement(rig.scanner, targets=targets, pose=res, true_pose=rig.heads[k])
            scan = make_scan_list(
                aim(rig.scanner, res.pose, rig.measurement_points, normals=rig.normals, mesh=rig.mesh, engine="numpy"),
                rig.point_ids,
            )
            for point_id, inputs in zip(scan.point_ids, scan.inputs):
                value = rig.measure_los(k, inputs[None, :])
                if np.isfinite(value).all():  # a beam aimed at a free edge may miss it (the pose is estimated)
                    camp.append_measurement(pid, point_id, value, frequency_hz=[rig.frequency_hz], inputs=inputs)
    return path


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory):
    d = tmp_path_factory.mktemp("rehearsal")
    xyz, freq, shapes, ids = plate_unv(d / "plate.unv")
    geometry = read_geometry(d / "plate.unv")
    modes = read_modes(d / "plate.unv")
    rig = SimulatedRig.from_geometry(geometry, modes=modes, mode=3, seed=4)
    return d, rig, simulate_campaign(rig, d / "run.sldv"), freq


def test_the_rig_stands_on_the_fe_model(rehearsal):
    d, rig, _, freq = rehearsal
    g = read_geometry(d / "plate.unv")
    assert g.units == "m" and g.n_triangles == 2 * 8 * 6 and g.n_nodes == 63
    assert rig.frequency_hz == pytest.approx(freq[2], rel=1e-5)
    assert sorted(rig.point_ids, key=int) == [str(i) for i in sorted(g.node_ids)]
    assert len(rig.targets) == 8 and all(n.startswith("N") for n in rig.targets.names)
    # the truth is FE mode 3 at the nodes, 100 mm/s peak
    truth = rig.velocity(rig.measurement_points)
    assert np.abs(truth[:, :2]).max() == 0 and np.abs(truth).max() == pytest.approx(100.0)


def test_fused_ods_matches_the_truth(rehearsal):
    _, rig, camp_path, _ = rehearsal
    camp = Campaign.load(camp_path)
    ids, vel, freq = fused_ods(camp)
    assert ids == list(camp.point_ids)
    truth = rig.velocity(camp.points)
    ok = np.isfinite(vel[:, :, 0]).all(axis=1)
    assert ok.sum() >= 0.9 * len(ok)
    err = np.abs(vel[ok, :, 0] - truth[ok])
    assert np.sqrt((err**2).mean()) < 2.0  # mm/s, against 100 mm/s peak and 0.2 mm/s LDV noise


def test_sldv_correlate_finds_the_mode(rehearsal, capsys):
    d, rig, camp_path, freq = rehearsal
    assert main(["correlate", str(camp_path), str(d / "plate.unv"), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (line,) = out["lines"]
    assert line["matched_by"] == "id" and out["ods"] == "fused now"
    assert line["best"]["mode"] == 3 and line["best"]["mac"] > 0.99
    assert [m["mode"] for m in line["modes"]] == [1, 2, 3, 4, 5]
    assert max(m["mac"] for m in line["modes"] if m["mode"] != 3) < 0.05
    # by position (points in mm against FE nodes in metres, converted), with a tolerance; the rig measures
    # free-edge nodes 7-8 mm inside the edge
    assert (
        main(
            [
                "correlate",
                str(camp_path),
                str(d / "plate.unv"),
                "--match",
                "position",
                "--tolerance",
                "10",
                "--frequency",
                str(freq[2]),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    far = re.search(r"matched by position, farthest ([0-9.]+) mm", text)
    assert far and 5.0 < float(far.group(1)) < 10.0
    best = [ln for ln in text.splitlines() if "<- best" in ln]
    assert len(best) == 1 and best[0].split()[0] == "3"


def test_sldv_correlate_errors(rehearsal, tmp_path):
    d, rig, camp_path, _ = rehearsal
    two = Campaign.create(tmp_path / "two.sldv", point_ids=rig.point_ids, points=rig.measurement_points)
    for k in range(2):
        two.add_placement(rig.scanner, pose=rig.heads[k])
    two.close()
    geometry_only = Path(__file__).resolve().parents[2] / "data" / "uff" / "oros_modal_cylinder_15_2412.uff"
    cases = [
        ([str(tmp_path / "two.sldv"), str(d / "plate.unv")], "fusion needs at least 3 placements; the campaign has 2"),
        ([str(tmp_path / "none.sldv"), str(d / "plate.unv")], "none.sldv"),
        ([str(camp_path), str(geometry_only)], "no normal-mode results"),
        ([str(camp_path), str(tmp_path)], "is a directory"),
        # the FE file read as if in mm: its nodes (in metres) are ~1000x too close together
        (
            [str(camp_path), str(d / "plate.unv"), "--match", "position", "--tolerance", "10", "--units", "mm"],
            "points are farther than 10 mm from every node",
        ),
    ]
    for argv, message in cases:
        proc = subprocess.run(
            [sys.executable, "-m", "sldv_core.cli", "correlate", *argv], capture_output=True, text=True
        )
        assert proc.returncode == 1, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("sldv correlate: error: ") and message in lines[0], proc.stderr


def test_exported_fused_ods_reads_back_as_a_nodal_ods(rehearsal, tmp_path):
    from sldv_core import FileFormatError, export_uff, read_ods

    _, rig, camp_path, _ = rehearsal
    camp = Campaign.load(camp_path)
    _, vel, freq = fused_ods(camp)
    export_uff(tmp_path / "ods.uff", camp, ods=vel, ods_frequency_hz=freq, spectra=False)
    ids, values, f = read_ods(tmp_path / "ods.uff")
    assert f == pytest.approx(freq[0], rel=1e-6)
    ok = np.isfinite(vel[:, :, 0]).all(axis=1)
    assert sorted(ids.tolist()) == sorted(int(p) for p, good in zip(camp.point_ids, ok) if good)
    rows = [camp.point_ids.index(str(i)) for i in ids]
    np.testing.assert_allclose(values, vel[rows, :, 0], rtol=1e-5, atol=1e-4)  # pyuff writes 6 digits
    with pytest.raises(FileFormatError, match=r"no nodal velocity or mode shape \(UFF dataset 55 or 2414\)"):
        read_ods(Path(__file__).resolve().parents[2] / "data" / "uff" / "testlab_wireframe_15_82.uff")


def test_sldv_correlate_uses_the_stored_fusion(rehearsal, tmp_path, capsys):
    import shutil

    d, rig, camp_path, freq = rehearsal
    path = shutil.copy(camp_path, tmp_path / "stored.sldv")
    camp = Campaign.open(path)
    # a stored result that is exactly FE mode 4 on every second point: correlate must read it, not re-fuse
    ids = camp.point_ids[::2]
    modes = read_modes(d / "plate.unv")
    truth = modes.shapes[3, modes.node_index(ids)].astype(complex)
    w = camp.fusion_writer(
        placement_ids=list(camp.placements), point_ids=ids, frequency_hz=[freq[3]], point_arrays={}, info={"by": "test"}
    )
    w.write_block(slice(0, 1), {"velocity": truth[:, :, None]})
    w.commit()
    camp.close()
    assert main(["correlate", str(path), str(d / "plate.unv"), "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ods"] == "stored fusion"
    (line,) = out["lines"]
    assert line["n_points"] == len(ids) and line["best"]["mode"] == 4
    assert line["best"]["mac"] == pytest.approx(1.0, abs=1e-9)
    assert main(["correlate", str(path), str(d / "plate.unv"), "--refuse", "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ods"] == "fused now" and out["lines"][0]["best"]["mode"] == 3
