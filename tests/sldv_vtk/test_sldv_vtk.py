"""sldv_vtk: core data as VTK data, checked against the core's own numbers (and inside ParaView's pvpython)."""

from __future__ import annotations

import doctest
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

vtk_np = pytest.importorskip("vtkmodules.util.numpy_support")

REPO = Path(__file__).resolve().parents[2]
try:
    import sldv_vtk
except ImportError:  # not installed: the source tree's copy
    sys.path.insert(0, str(REPO / "plugin"))
    import sldv_vtk

from vtkmodules.vtkCommonDataModel import vtkPolyData, vtkUnstructuredGrid
from vtkmodules.vtkFiltersSources import vtkCubeSource

from sldv_core import Campaign, InputError, Pose, ShapeMismatchError, fuse
from sldv_core.sim import plate_mesh
from sldv_vtk import (
    LOS_GRAZING,
    LOS_HIDDEN,
    LOS_VISIBLE,
    REASON_CODES,
    campaign_fusion,
    campaign_multiblock,
    fusion_point_arrays,
    head_polydata,
    lines_of_sight_polydata,
    mesh_to_polydata,
    ods_displacement,
    points_polydata,
    polydata_to_mesh,
    position_ellipsoid_polydata,
)


def _np(arr):
    return vtk_np.vtk_to_numpy(arr)


def test_docstring_examples():
    for mod in (sldv_vtk.geometry, sldv_vtk.results, sldv_vtk.campaign):
        assert doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


def test_mesh_round_trip_keeps_vertices_faces_and_area():
    mesh = plate_mesh(nx=5, ny=3, clamp_mm=None)
    pd = mesh_to_polydata(mesh)
    assert pd.GetNumberOfPoints() == len(mesh.vertices) and pd.GetNumberOfPolys() == mesh.n_faces
    back = polydata_to_mesh(pd)
    np.testing.assert_array_equal(back.vertices, mesh.vertices)
    np.testing.assert_array_equal(back.faces, mesh.faces)


def test_polydata_to_mesh_triangulates_a_cube_and_extracts_a_volume_surface():
    cube = vtkCubeSource()
    cube.SetXLength(10), cube.SetYLength(20), cube.SetZLength(30)
    cube.Update()
    m = polydata_to_mesh(cube.GetOutput())  # 6 quads -> 12 triangles
    assert m.n_faces == 12
    assert m.face_areas().sum() == pytest.approx(2 * (10 * 20 + 20 * 30 + 10 * 30))
    # One hexahedron as an unstructured grid: its surface is the same 6 faces.
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import VTK_HEXAHEDRON

    grid = vtkUnstructuredGrid()
    pts = vtkPoints()
    for p in [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]:
        pts.InsertNextPoint(*p)
    grid.SetPoints(pts)
    grid.InsertNextCell(VTK_HEXAHEDRON, 8, list(range(8)))
    m = polydata_to_mesh(grid)
    assert m.n_faces == 12 and m.face_areas().sum() == pytest.approx(6.0)


def test_polydata_to_mesh_refuses_a_point_cloud_and_non_vtk_input():
    with pytest.raises(InputError, match="no faces"):
        polydata_to_mesh(points_polydata([[0, 0, 0], [1, 0, 0], [0, 1, 0]]))
    with pytest.raises(InputError, match="no faces"):
        polydata_to_mesh(vtkPolyData())
    with pytest.raises(InputError, match="expected a VTK data set; got list"):
        polydata_to_mesh([[0, 0, 0]])
    with pytest.raises(InputError, match="must be a sldv_core.TriangleMesh; got str"):
        mesh_to_polydata("plate.unv")


def test_points_polydata_arrays_and_errors():
    pts = np.arange(12.0).reshape(4, 3)
    pd = points_polydata(pts, {"vec": pts * 2, "flag": [True, False, True, True]})
    np.testing.assert_array_equal(_np(pd.GetPoints().GetData()), pts)
    np.testing.assert_array_equal(_np(pd.GetPointData().GetArray("vec")), pts * 2)
    assert _np(pd.GetPointData().GetArray("flag")).tolist() == [1, 0, 1, 1]
    assert pd.GetNumberOfVerts() == 4
    with pytest.raises(ShapeMismatchError, match="array 'x' has \\(3,\\) rows for 4 points"):
        points_polydata(pts, {"x": [1, 2, 3]})
    with pytest.raises(ShapeMismatchError, match="points must have shape \\(n, 3\\); got \\(2, 2\\)"):
        points_polydata([[0, 0], [1, 1]])
    with pytest.raises(InputError, match=r"^points contains NaN or infinity \(first at index \(1, 0\)\)$"):
        points_polydata([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(InputError, match="complex"):
        points_polydata(pts, {"v": pts * 1j})


def test_lines_of_sight_states_lengths_and_incidence():
    head = [0.0, 0.0, 1000.0]
    pts = [[0, 0, 0], [30, 40, 0], [0, 0, 10]]
    pd = lines_of_sight_polydata(head, pts, visible=[True, True, False], incidence_deg=[10, 80, 80])
    assert pd.GetNumberOfLines() == 3
    cd = pd.GetCellData()
    assert _np(cd.GetArray("state")).tolist() == [LOS_VISIBLE, LOS_GRAZING, LOS_HIDDEN]
    np.testing.assert_allclose(_np(cd.GetArray("length_mm")), [1000.0, np.hypot(50, 1000), 990.0])
    # Each line joins the head (point 0) to its point.
    conn = _np(pd.GetLines().GetConnectivityArray()).reshape(-1, 2)
    assert conn[:, 0].tolist() == [0, 0, 0] and conn[:, 1].tolist() == [1, 2, 3]
    with pytest.raises(ShapeMismatchError, match="visible has 2 values for 3 points"):
        lines_of_sight_polydata(head, pts, visible=[True, False])


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-180, 180),
    st.floats(-80, 80),
    st.floats(-180, 180),
    st.lists(st.floats(-5000, 5000), min_size=3, max_size=3),
)
def test_head_glyph_axes_follow_the_pose(yaw, pitch, roll, t):
    pose = Pose(Rotation.from_euler("zyx", [yaw, pitch, roll], degrees=True), t)
    pd = head_polydata(pose, size_mm=40.0)
    pts = _np(pd.GetPoints().GetData())
    np.testing.assert_allclose(pts[8], t, atol=1e-9)  # the axes' common origin is T
    np.testing.assert_allclose((pts[9:12] - pts[8]) / 40.0, pose.rotation.as_matrix().T, atol=1e-9)
    np.testing.assert_allclose(_np(pd.GetFieldData().GetArray("R")).reshape(3, 3), pose.rotation.as_matrix())
    part = _np(pd.GetCellData().GetArray("part"))
    assert sorted(part.tolist()) == [0] * 6 + [1, 2, 3]


def test_head_glyph_errors():
    with pytest.raises(
        InputError, match=r"pose must have .rotation and .translation \(a Pose or PoseResult\); got tuple"
    ):
        head_polydata((np.eye(3), np.zeros(3)), size_mm=10)
    with pytest.raises(InputError, match="size_mm must be a positive number"):
        head_polydata(Pose(Rotation.identity(), [0, 0, 0]), size_mm=0)


def test_position_ellipsoid_semi_axes_from_the_covariance():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    c = a @ a.T + np.eye(3)
    cov = np.zeros((6, 6))
    cov[3:, 3:] = c
    pose = Pose(Rotation.identity(), [100.0, 0, 0], cov)
    pd = position_ellipsoid_polydata(pose, confidence=0.95, exaggeration=2.0)
    pts = _np(pd.GetPoints().GetData()) - [100.0, 0, 0]
    # Every surface point has Mahalanobis radius 2 * sqrt(chi2_3(0.95)) = 2 * 2.7955.
    r = np.sqrt(np.einsum("pi,ij,pj->p", pts, np.linalg.inv(c), pts))
    np.testing.assert_allclose(r, 2 * 2.795483, rtol=1e-5)
    assert position_ellipsoid_polydata(Pose(Rotation.identity(), [0, 0, 0])) is None


def _fusion_case():
    rng = np.random.default_rng(0)
    n = 6
    e = rng.normal(size=(n, 3, 3))
    e /= np.linalg.norm(e, axis=2, keepdims=True)
    v_true = rng.normal(size=(n, 3)) + 1j * rng.normal(size=(n, 3))
    v_los = np.einsum("phi,pi->ph", e, v_true)[:, :, None]
    v_los[5, 2] = np.nan  # point 5: seen by 2 heads only
    return fuse(e, v_los, ldv_sigma_mm_s=0.1, sign=1), v_true


def test_fusion_point_arrays_against_the_core():
    res, v_true = _fusion_case()
    normals = np.tile([0.0, 0.0, 2.0], (6, 1))
    a = fusion_point_arrays(res, normals=normals)
    np.testing.assert_allclose(a["velocity_real"][:5], v_true.real[:5], atol=1e-9)
    np.testing.assert_allclose(a["velocity_imag"][:5], v_true.imag[:5], atol=1e-9)
    np.testing.assert_allclose(a["magnitude"][:5], np.linalg.norm(v_true[:5], axis=1), atol=1e-9)
    np.testing.assert_allclose(a["out_of_plane"][:5], np.abs(v_true[:5, 2]), atol=1e-9)
    np.testing.assert_allclose(a["in_plane"][:5, :2], np.abs(v_true[:5, :2]), atol=1e-9)
    assert a["fused"].tolist() == [1] * 5 + [0]
    assert a["reason"].tolist() == [0] * 5 + [REASON_CODES["too few heads"]]
    assert a["n_heads"].tolist() == [3] * 5 + [2]
    assert np.isnan(a["velocity_real"][5]).all()
    # 95 %: 1.96 x the largest standard deviation from the core's covariance (real + imaginary part).
    c_re, c_im = res.line_covariance(0)
    expected = 1.96 * np.sqrt(np.linalg.eigvalsh((c_re + c_im)[:5])[:, -1])
    np.testing.assert_allclose(a["uncertainty_95"][:5], expected)
    assert np.isnan(a["uncertainty_95"][5])
    assert set(a) == set(sldv_vtk.ARRAY_NAMES)


def test_ods_displacement_is_the_real_part_at_the_phase():
    res, v_true = _fusion_case()
    for phase in (0.0, 37.0, 90.0):
        d = ods_displacement(res, phase_deg=phase)
        np.testing.assert_allclose(d[:5], (v_true[:5] * np.exp(1j * np.radians(phase))).real, atol=1e-9)
        assert (d[5] == 0).all()
    with pytest.raises(InputError, match="line 3 does not exist: the fusion result has 1 lines"):
        ods_displacement(res, line=3)
    with pytest.raises(InputError, match="expected a sldv_core.FusionResult; got dict"):
        fusion_point_arrays({"velocity": 1})


def test_a_line_of_minus_one_or_a_phase_of_nan_is_refused_not_drawn():
    # -1 used to be the last line, and NaN drew every point as standing still, both without a word
    res, _ = _fusion_case()
    three = fuse(np.eye(3)[None].repeat(2, axis=0), np.ones((2, 3, 3)) * 1j)  # 2 points, 3 lines
    for line in (-1, 1.5, True, float("nan")):
        with pytest.raises(
            InputError, match=r"^line (-1 does not exist: the fusion result has 3 lines|must be an integer; got)"
        ):
            sldv_vtk.velocity_line(three, line)
    assert sldv_vtk.velocity_line(three, 2.0).tolist() == [[1j, 1j, 1j]] * 2  # a whole float (a slider's) is a line
    for phase in (float("nan"), float("inf")):
        with pytest.raises(InputError, match=r"^phase_deg must be a finite number; got (nan|inf)$"):
            ods_displacement(res, phase_deg=phase)
    with pytest.raises(InputError, match=r"^line -1 does not exist: the fusion result has 1 lines$"):
        fusion_point_arrays(res, line=-1)


def _demo_campaign(tmp_path):
    from sldv_core.demo import run_demo

    run_demo(tmp_path, n_points=30, picture=False)
    return Campaign.load(tmp_path / "campaign.sldv")


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return _demo_campaign(tmp_path_factory.mktemp("demo"))


def test_campaign_multiblock_blocks_and_arrays(demo):
    fusion = campaign_fusion(demo)
    assert fusion.fused.sum() > 0.8 * len(demo.points)
    mb = campaign_multiblock(demo, fusion=fusion)
    names = [mb.GetMetaData(k).Get(mb.NAME()) for k in range(mb.GetNumberOfBlocks())]
    assert names == ["structure", "points", "heads", "lines_of_sight"]
    structure, points, heads, lines = (mb.GetBlock(k) for k in range(4))
    assert structure.GetNumberOfPolys() == demo.mesh.n_faces
    np.testing.assert_array_equal(_np(points.GetPoints().GetData()), demo.points)
    np.testing.assert_allclose(_np(points.GetPointData().GetArray("velocity_real")), fusion.velocity[:, :, 0].real)
    ids = points.GetPointData().GetAbstractArray("point_id")
    assert [ids.GetValue(k) for k in range(ids.GetNumberOfValues())] == demo.point_ids
    assert heads.GetNumberOfBlocks() == len(demo.placements) == lines.GetNumberOfBlocks()
    for k, (pid, pl) in enumerate(demo.placements.items()):
        assert heads.GetMetaData(k).Get(mb.NAME()) == pid
        np.testing.assert_allclose(_np(heads.GetBlock(k).GetFieldData().GetArray("T"))[0], pl.pose.translation)
        assert lines.GetBlock(k).GetNumberOfLines() == len(demo.measured_points(pid))


def test_campaign_fusion_errors():
    c = Campaign(point_ids=["a"], points=[[0, 0, 0]])
    with pytest.raises(InputError, match="fusion needs at least 3 placements; the campaign has 0"):
        campaign_fusion(c)
    with pytest.raises(InputError, match="expected a sldv_core.Campaign; got str"):
        campaign_multiblock("run.sldv")


PVPYTHON_SCRIPT = r"""
import sys, json
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import numpy as np
from scipy.spatial.transform import Rotation
import sldv_vtk
from sldv_core import Pose
from sldv_core.sim import plate_mesh
m = plate_mesh(nx=4, ny=3, clamp_mm=None)
back = sldv_vtk.polydata_to_mesh(sldv_vtk.mesh_to_polydata(m))
pd = sldv_vtk.head_polydata(Pose(Rotation.from_euler("z", 30, degrees=True), [1, 2, 3]), size_mm=10)
import vtkmodules.vtkCommonCore as cc
same = bool(np.array_equal(back.faces, m.faces))
print("SLDV-JSON " + json.dumps({"vtk": cc.vtkVersion.GetVTKVersion(), "same": same, "bounds": list(pd.GetBounds())}))
"""


def test_sldv_vtk_runs_in_paraview_pvpython(tmp_path):
    if shutil.which("pvpython") is None:
        pytest.skip("pvpython is required (Debian package paraview); ./dev/test installs it as root")
    script = tmp_path / "check.py"
    script.write_text(PVPYTHON_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    proc = subprocess.run(
        ["pvpython", "--force-offscreen-rendering", str(script), str(REPO), str(REPO / "plugin")],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("SLDV-JSON ")), None)
    assert line is not None, f"pvpython printed no result (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    import json

    out = json.loads(line[len("SLDV-JSON ") :])
    assert out["same"] is True
    assert not out["vtk"].startswith("9.7")  # ParaView's own VTK, not the venv's
