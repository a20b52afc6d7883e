"""The SLDV plugin's proxies inside ParaView (pvbatch, pvpython), against sldv_core's own answers."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import sldv_core
from sldv_core import Campaign
from sldv_core.pose._ml import COST_GAIN_TOL

pytestmark = pytest.mark.paraview

# Tolerances of the comparisons across Python environments. ParaView's Python (Debian's numpy 1.24 on
# Debian's OpenBLAS) and the venv (numpy 2, another BLAS, other CPU kernels) round differently: an
# iterative fit stops at a slightly different point, and a direct solve differs in its last digits.
#
# The pose fit (Levenberg-Marquardt, sldv_core.pose._ml.solve) stops when a step gains less than
# COST_GAIN_TOL (1e-14) of the cost. Near the minimum the cost is quadratic in the parameters, so two
# builds stop within about sqrt(1e-14) = 1e-7 (relative) of each other. Seen: 5.6e-10 relative on T.
# 1e-7 on T is still 10^4 times below the registration targets' noise.
POSE_RTOL = float(np.sqrt(COST_GAIN_TOL))
# The rotation matrix's elements are at most 1: the same bound, absolute.
POSE_R_ATOL = POSE_RTOL
# A covariance is evaluated at the stopping point: it moves by its sensitivity times the pose's
# difference (first order), about 10x POSE_RTOL for these well-conditioned fits.
POSE_COVARIANCE_RTOL = 10 * POSE_RTOL
# Fusion is a direct weighted least-squares solve per point of condition at most max_condition (100 by
# default), through lines of sight whose trigonometry differs in its last bits between libms: about
# condition x machine epsilon x a few operations (1e-12). 1e-9 leaves a margin of 1e3 and is still 10^5
# below the LDV noise of any test here.
FUSION_RTOL = 1e-9


def cli_pose(csv_path) -> dict:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sldv_core.cli",
            "pose",
            str(csv_path),
            "--preset",
            "chen-zhu-2016",
            "--separation",
            "34.5",
            "--format",
            "json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("tool", ["pvbatch", "pvpython"])
def test_pose_from_csv_table_equals_sldv_pose(run_checks, plain_csv, tool):
    csv_path = plain_csv()
    out, _ = run_checks("pose", csv_path, tool=tool)
    ref = cli_pose(csv_path)
    assert out["sldv_error"] is None
    # two Pythons (ParaView's and the venv) stop the same iterative fit at slightly different points:
    # tolerances from the fit's own convergence criterion (above)
    np.testing.assert_allclose(np.reshape(out["R"], (3, 3)), ref["R"], rtol=0, atol=POSE_R_ATOL)
    np.testing.assert_allclose(np.ravel(out["T"]), ref["T"], rtol=0, atol=POSE_RTOL * np.linalg.norm(ref["T"]))
    np.testing.assert_allclose(
        np.reshape(out["Covariance"], (6, 6)), ref["covariance"], rtol=POSE_COVARIANCE_RTOL, atol=1e-15
    )
    assert out["target_name"] == [str(k) for k in range(1, 13)]
    flagged = [n for n, o in zip(out["target_name"], out["outlier"]) if o]
    assert flagged == ref["excluded"]
    # head glyph (8 box corners + 4 axis points) and one line of sight per target (head + 12 points)
    assert out["n_points"] == 12 + 13 and out["n_cells"] == 9 + 12


def write_mesh_with_targets(path, targets, rng):
    """A triangulated point cloud whose points include the targets, at shuffled ids; returns the target ids."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    extra = rng.uniform(-200, 200, size=(30, 3))
    pts = np.vstack([targets.points, extra])
    order = rng.permutation(len(pts))
    shuffled = pts[order]
    ids = [int(np.where(order == k)[0][0]) for k in range(len(targets))]
    vp = vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(shuffled), deep=True))
    pd = vtkPolyData()
    pd.SetPoints(vp)
    tris = vtkCellArray()
    for k in range(0, len(pts) - 2, 3):
        tris.InsertNextCell(3, [k, k + 1, k + 2])
    pd.SetPolys(tris)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(str(path))
    w.SetInputData(pd)
    assert w.Write() == 1
    return ids


def test_pose_on_point_selection_equals_table_pose(run_checks, plain_csv, tmp_path, data_dir, rng):
    csv_path = plain_csv()
    targets = sldv_core.read_targets(data_dir / "chen_zhu2016_table1.csv")
    ids = write_mesh_with_targets(tmp_path / "mesh.vtp", targets, rng)
    # the user picks the targets in the table's order; the inputs table has only name, vx, vy
    inputs = tmp_path / "inputs.csv"
    inputs.write_text(
        "name,vx,vy\n" + "".join(f"{n},{float(x)!r},{float(y)!r}\n" for n, (x, y) in zip(targets.names, targets.inputs))
    )
    out, _ = run_checks("selection", tmp_path / "mesh.vtp", inputs, ",".join(map(str, ids)))
    table, _ = run_checks("pose", csv_path)
    assert out["sldv_error"] is None
    # two pvbatch processes: the same build, but compared at the fit's own tolerance (above)
    np.testing.assert_allclose(out["R"], table["R"], rtol=0, atol=POSE_R_ATOL)
    np.testing.assert_allclose(out["T"], table["T"], rtol=0, atol=POSE_RTOL * np.linalg.norm(table["T"]))
    assert out["target_name"] == targets.names


def core_fusion(path):
    """The campaign's fused velocity computed with sldv_core alone (stack, lines of sight, fuse)."""
    c = Campaign.load(path)
    values, inputs, freq = c.stack()
    n, h = values.shape[:2]
    e = np.tile([0.0, 0.0, 1.0], (n, h, 1))
    for j, pl in enumerate(c.placements.values()):
        have = np.isfinite(inputs[:, j]).all(axis=1)
        e[have, j] = sldv_core.line_of_sight(pl.scanner, pl.pose, inputs[have, j])
    return c, sldv_core.fuse(e, values, sign=[pl.ldv_sign for pl in c.placements.values()]), freq


def test_campaign_reader_and_fusion_match_the_core(run_checks, demo_campaign):
    out, _ = run_checks("campaign", demo_campaign)
    c, fusion, freq = core_fusion(demo_campaign)
    np.testing.assert_allclose(out["time_steps"], freq)
    assert out["structure"]["n_points"] == len(c.mesh.vertices)
    pts = out["points"]
    assert pts["sldv_error"] is None and pts["n_points"] == len(c.points)
    assert pts["placement_id"] == list(c.placements)
    vel = fusion.velocity[:, :, 0]
    ok = fusion.fused
    assert ok.sum() > 100
    # pvbatch against the venv: a direct solve in two builds (FUSION_RTOL, above)
    tol = dict(rtol=FUSION_RTOL, atol=FUSION_RTOL * np.abs(vel[ok]).max())
    for arrays in (pts["arrays"], out["fusion"]):
        np.testing.assert_allclose(np.array(arrays["velocity_real"])[ok], vel.real[ok], **tol)
        np.testing.assert_allclose(np.array(arrays["velocity_imag"])[ok], vel.imag[ok], **tol)
        np.testing.assert_array_equal(np.array(arrays["fused"], bool), ok)
        np.testing.assert_allclose(np.array(arrays["condition"])[ok], fusion.condition[ok], rtol=FUSION_RTOL)
        np.testing.assert_allclose(np.array(arrays["ods_displacement"])[ok], vel.real[ok], **tol)
    # the reader fuses with the pose covariances: an uncertainty on every fused point
    u95 = np.array(pts["arrays"]["uncertainty_95"])
    assert np.isfinite(u95[ok]).all() and (u95[ok] > 0).all()
    assert out["heads"]["n_blocks"] == 3
    for t, pl in zip(out["heads"]["T"], c.placements.values()):
        # stored in the file and read back: the same bits in both builds
        np.testing.assert_array_equal(np.ravel(t), pl.pose.translation)
    assert out["lines_of_sight"]["n_points"] == sum(len(c.measured_points(p)) + 1 for p in c.placements)


def test_lines_of_sight_filter_matches_aim(run_checks, demo_campaign, plain_csv):
    csv_path = plain_csv()
    out, _ = run_checks("lines", demo_campaign, csv_path)
    c = Campaign.load(demo_campaign)
    t = sldv_core.read_targets(csv_path)
    res = sldv_core.estimate_pose(sldv_core.Scanner.from_preset("chen-zhu-2016"), t.points, t.inputs)
    aimed = sldv_core.aim(res.scanner, res, c.points, normals=c.normals, mesh=c.mesh)
    assert out["sldv_error"] is None and out["n_lines"] == len(c.points)
    np.testing.assert_array_equal(np.array(out["cells"]["visible"], bool), aimed.visible)
    # The pose is an iterative fit, run here in two Pythons (pvbatch: numpy 1.24 on Debian's OpenBLAS;
    # the venv: numpy 2): the aim inherits the fit's tolerance (POSE_RTOL, above). It still
    # catches any real error (the targets' input noise is 2e-3).
    np.testing.assert_allclose(out["cells"]["incidence_deg"], aimed.incidence_deg, rtol=POSE_RTOL)
    np.testing.assert_allclose(np.column_stack([out["cells"]["vx"], out["cells"]["vy"]]), aimed.inputs, rtol=POSE_RTOL)


# ------------------------------------------------------------------ bad input: a message, an empty output, no crash
def assert_reported(out, proc, text):
    assert proc.returncode == 0
    assert out["n_points"] == 0, out
    assert out["sldv_error"] and text in out["sldv_error"][0], out["sldv_error"]
    assert text in proc.stderr, proc.stderr[-2000:]  # ParaView's output messages (stderr in pvbatch)
    assert "Traceback" not in proc.stderr


def test_table_without_input_columns(run_checks, tmp_path):
    bad = tmp_path / "no_inputs.csv"
    bad.write_text("name,x,y,z\n1,0,0,0\n2,1,0,0\n3,0,1,0\n4,0,0,1\n")
    out, proc = run_checks("bad-table", bad)
    assert_reported(out, proc, "the targets table lacks the column(s) vx, vy")


def test_too_few_selected_points(run_checks, tmp_path, data_dir, rng):
    targets = sldv_core.read_targets(data_dir / "chen_zhu2016_table1.csv").subset(["1", "2", "3"])
    ids = write_mesh_with_targets(tmp_path / "mesh.vtp", targets, rng)
    inputs = tmp_path / "inputs.csv"
    inputs.write_text("vx,vy\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in targets.inputs))
    out, proc = run_checks("bad-selection", tmp_path / "mesh.vtp", inputs, ",".join(map(str, ids)))
    assert_reported(out, proc, "TooFewTargetsError")


def test_selection_and_inputs_disagree(run_checks, tmp_path, data_dir, rng):
    targets = sldv_core.read_targets(data_dir / "chen_zhu2016_table1.csv")
    ids = write_mesh_with_targets(tmp_path / "mesh.vtp", targets, rng)
    inputs = tmp_path / "inputs.csv"
    inputs.write_text("vx,vy\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in targets.inputs))
    out, proc = run_checks("bad-selection", tmp_path / "mesh.vtp", inputs, ",".join(map(str, ids[:5])))
    assert_reported(out, proc, "5 points are selected but the table of inputs has 12 rows")


@pytest.mark.parametrize("content", [b"not a campaign at all\n" * 10, b""], ids=["garbage", "empty"])
def test_corrupt_campaign(run_checks, tmp_path, content):
    bad = tmp_path / "broken.sldv"
    bad.write_bytes(content)
    out, proc = run_checks("bad-campaign", bad)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    for port in ("structure", "points", "heads", "lines_of_sight"):
        assert out[port]["n_points"] == 0
        assert "FileFormatError" in out[port]["sldv_error"][0]
    assert "SLDVCampaignReader: FileFormatError" in proc.stderr


def test_truncated_campaign(run_checks, tmp_path, demo_campaign):
    bad = tmp_path / "truncated.sldv"
    bad.write_bytes(demo_campaign.read_bytes()[:5000])
    out, proc = run_checks("bad-campaign", bad)
    assert out["points"]["n_points"] == 0 and "FileFormatError" in out["points"]["sldv_error"][0]
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------------ the UFF reader in ParaView's Python
def pyuff_only_path(tmp_path):
    """A folder holding only pyuff (pure Python): pyuff installed for ParaView's Python, as the docs say."""
    import pyuff

    folder = tmp_path / "pyuff-for-paraview"
    folder.mkdir()
    (folder / "pyuff").symlink_to(__import__("pathlib").Path(pyuff.__file__).parent)
    return folder


@pytest.mark.parametrize("name", ["oros_modal_cylinder_15_2412.uff", "testlab_wireframe_15_82.uff"])
def test_uff_reader_in_pvbatch_matches_read_geometry(pv_tools, tmp_path, data_dir, name):
    pv_tools.require("pvbatch")
    path = data_dir / "uff" / name
    env = pv_tools.env()
    env["PYTHONPATH"] = os.pathsep.join([env["PYTHONPATH"], str(pyuff_only_path(tmp_path))])
    proc = subprocess.run(
        [
            "pvbatch",
            str(pv_tools.root / "tests" / "sldv_paraview" / "pv_plugin_checks.py"),
            str(pv_tools.plugin),
            "uff",
            str(path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    out = pv_tools.json_line(proc)
    g = sldv_core.read_geometry(path)
    assert out["sldv_error"] is None, out["sldv_error"]
    assert out["n_points"] == g.n_nodes
    assert out["arrays"]["node_id"] == g.node_ids.tolist()
    # triangles, or a wireframe: one vertex per node and its trace lines
    assert out["n_cells"] == (g.mesh.n_faces if g.mesh is not None else g.n_nodes + g.n_lines)


def test_uff_reader_without_pyuff_says_what_to_install(run_checks, data_dir):
    out, proc = run_checks("uff", data_dir / "uff" / "testlab_wireframe_15_82.uff")
    assert out["n_points"] == 0
    assert "SLDVUFFReader: MissingDependencyError" in out["sldv_error"][0]
    assert "pyuff" in out["sldv_error"][0]
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------------ the getargspec fix, in ParaView itself
LOAD_ONLY = (
    "from paraview.simple import *\n"
    "import sys\n"
    "LoadPlugin(sys.argv[1], ns=globals())\n"
    "print('SLDV-JSON ' + __import__('json').dumps({'proxies': sorted(k for k in globals() "
    "if k.startswith('SLDV'))}))\n"
)


@pytest.mark.parametrize("tool", ["pvpython", "pvbatch"])
def test_plugin_loads_with_the_fix_and_not_without_it_on_debian_5_11(pv_tools, tmp_path, tool):
    pv_tools.require(tool)
    script = tmp_path / "load.py"
    script.write_text(LOAD_ONLY)
    with_fix = subprocess.run(
        [tool, str(script), str(pv_tools.plugin)], capture_output=True, text=True, timeout=300, env=pv_tools.env()
    )
    assert pv_tools.json_line(with_fix)["proxies"] == [
        "SLDVCampaignReader",
        "SLDVFusion",
        "SLDVLinesOfSight",
        "SLDVPose",
        "SLDVUFFReader",
    ]
    version = subprocess.run([tool, "--version"], capture_output=True, text=True, timeout=60).stdout
    env = pv_tools.env()
    env["PYTHONPATH"] = str(pv_tools.root)
    without = subprocess.run(
        [tool, str(script), str(pv_tools.plugin)], capture_output=True, text=True, timeout=300, env=env
    )
    if "5.11" in version and sys.version_info >= (3, 11):
        # the failure the fix is for: ParaView's own module, before the plugin runs
        assert "cannot import name 'getargspec' from 'inspect'" in without.stderr
        assert without.returncode != 0
    else:  # 5.12+ needs no fix: the plugin loads either way
        assert pv_tools.json_line(without)["proxies"]


def test_a_campaign_in_progress_shows_its_heads_lines_and_measured_points(run_checks, tmp_path):
    # two registered placements (P1 scanned, P2 at 10 points) and P3 not registered: nothing to fuse yet
    rig = sldv_core.SimulatedRig.default(seed=2, n_points=40)
    path = tmp_path / "run.sldv"
    with Campaign.create(path, mesh=rig.mesh, point_ids=rig.point_ids, points=rig.measurement_points) as c:
        for k, n in ((0, 40), (1, 10)):
            pid = c.add_placement(rig.scanner, pose=rig.heads[k])
            x = sldv_core.aim(rig.scanner, rig.heads[k], rig.measurement_points).inputs[:n]
            c.append_measurements(pid, rig.point_ids[:n], rig.measure_los(k, x)[:, None], frequency_hz=[45.0], inputs=x)
        c.add_placement(rig.scanner)
    out, proc = run_checks("bad-campaign", path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    assert out["heads"]["n_blocks"] == 2 and out["points"]["n_points"] == 40
    from sldv_vtk import campaign_multiblock

    lines = campaign_multiblock(Campaign.load(path)).GetBlock(3)  # the venv's blocks: 40 lines from P1, 10 from P2
    assert [lines.GetBlock(k).GetNumberOfCells() for k in range(2)] == [40, 10]
    assert out["lines_of_sight"]["n_points"] == lines.GetNumberOfPoints()
    assert out["points"]["arrays"]["n_heads_measured"] == [2] * 10 + [1] * 30
    assert (
        "showing geometry only: placement 'P3' has no estimated pose; register it first (not fused yet: 2 (P1, P2) "
        "of the 3 registered placements fusion needs; not registered: P3; 0 of 40 points measured by 3 heads)"
    ) in proc.stderr
