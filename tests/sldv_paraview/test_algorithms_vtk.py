"""The plugin's algorithm classes in plain VTK (the PyVista environment's VTK, no ParaView): decorators are no-ops."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

vtk_np = pytest.importorskip("vtkmodules.util.numpy_support")

from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkPolyData, vtkTable  # noqa: E402
from vtkmodules.vtkFiltersSources import vtkPlaneSource  # noqa: E402

import sldv_core  # noqa: E402
from sldv_core import Campaign  # noqa: E402
from sldv_vtk.selection import index_selection, selected_point_ids  # noqa: E402
from sldv_vtk.tables import pose_from_field_data, scanner_from_field_data, table_to_targets, targets_table  # noqa: E402

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
PLUGIN_FILE = ROOT / "plugin" / "sldv_paraview" / "plugins" / "SLDVPlugin.py"


@pytest.fixture(scope="module")
def plugin():
    spec = importlib.util.spec_from_file_location("SLDVPlugin", PLUGIN_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def source(data):
    """A trivial producer of ``data`` for an input port."""
    from vtkmodules.vtkCommonExecutionModel import vtkTrivialProducer

    p = vtkTrivialProducer()
    p.SetOutput(data)
    return p


def run(alg, *inputs):
    producers = [source(data) for data in inputs]
    # the producers must outlive the update: the connection alone does not keep a Python-made one alive
    alg.producers = producers
    for port, producer in enumerate(producers):
        alg.SetInputConnection(port, producer.GetOutputPort())
    alg.Update()
    return [alg.GetOutputDataObject(k) for k in range(alg.GetNumberOfOutputPorts())]


def field(data, name):
    arr = data.GetFieldData().GetAbstractArray(name)
    return (
        None
        if arr is None
        else (
            vtk_np.vtk_to_numpy(arr) if arr.IsNumeric() else [arr.GetValue(i) for i in range(arr.GetNumberOfValues())]
        )
    )


def point_array(data, name):
    return vtk_np.vtk_to_numpy(data.GetPointData().GetArray(name))


@pytest.fixture(scope="module")
def chen_zhu(tmp_path_factory):
    from pathlib import Path

    return sldv_core.read_targets(Path(__file__).parents[1] / "data" / "chen_zhu2016_table1.csv")


def chen_zhu_scanner():
    return sldv_core.Scanner.from_preset("chen-zhu-2016", separation_mm=34.5)


def test_the_plugin_is_plain_vtk_here(plugin):
    assert "paraview" not in sys.modules
    assert plugin.SLDVPose.__mro__[1].__name__ == "SLDVAlgorithm"
    assert plugin.SLDVPose.__mro__[1].__module__ == "sldv_vtk.algorithm"  # the plumbing both plugins share


def test_pose_from_table_equals_estimate_pose(plugin, chen_zhu):
    alg = plugin.SLDVPose()
    alg.SetPreset("chen-zhu-2016")
    alg.SetSeparation(34.5)
    (out,) = run(alg, targets_table(chen_zhu))
    ref = sldv_core.estimate_pose(chen_zhu_scanner(), chen_zhu.points, chen_zhu.inputs, names=chen_zhu.names)
    assert alg.last_error == ""
    np.testing.assert_allclose(field(out, "R").reshape(3, 3), ref.R, atol=1e-12)
    np.testing.assert_allclose(field(out, "T").ravel(), ref.T, atol=1e-9)
    np.testing.assert_allclose(field(out, "Covariance").reshape(6, 6), ref.covariance, rtol=1e-12)
    np.testing.assert_allclose(field(out, "residual_mm"), ref.residual_mm, rtol=1e-12)
    assert [n for n, o in zip(field(out, "target_name"), field(out, "outlier")) if o] == ref.excluded
    # the stored pose and scanner come back for the downstream filters
    pose = pose_from_field_data(out.GetFieldData())
    np.testing.assert_allclose(pose.translation, ref.T, atol=1e-9)
    assert scanner_from_field_data(out.GetFieldData()) == chen_zhu_scanner()


def test_every_method_runs_and_reference_methods_use_range0(plugin, chen_zhu):
    for method in sldv_core.METHODS:
        alg = plugin.SLDVPose()
        alg.SetSeparation(34.5)
        alg.SetMethod(method)
        (out,) = run(alg, targets_table(chen_zhu))
        assert alg.last_error == "", (method, alg.last_error)
        ref = sldv_core.estimate_pose(
            chen_zhu_scanner(), chen_zhu.points, chen_zhu.inputs, method=method, initial_ranges=chen_zhu.initial_ranges
        )
        np.testing.assert_allclose(field(out, "T").ravel(), ref.T, atol=1e-9)


def test_pose_on_a_selection_equals_the_table_pose(plugin, chen_zhu, rng):
    pts = np.vstack([chen_zhu.points, rng.uniform(-300, 300, (20, 3))])
    order = rng.permutation(len(pts))
    mesh = sldv_vtk_points(pts[order])
    ids = [int(np.flatnonzero(order == k)[0]) for k in range(len(chen_zhu))]
    inputs = vtkTable()
    for name, col in (("vx", chen_zhu.inputs[:, 0]), ("vy", chen_zhu.inputs[:, 1])):
        arr = vtk_np.numpy_to_vtk(np.ascontiguousarray(col), deep=True)
        arr.SetName(name)
        inputs.AddColumn(arr)
    alg = plugin.SLDVPose()
    alg.SetSeparation(34.5)
    (out,) = run(alg, mesh, inputs, index_selection(ids))
    ref = sldv_core.estimate_pose(chen_zhu_scanner(), chen_zhu.points, chen_zhu.inputs)
    assert alg.last_error == ""
    np.testing.assert_allclose(field(out, "T").ravel(), ref.T, atol=1e-9)
    assert field(out, "target_name") == [f"point {i}" for i in ids]


def sldv_vtk_points(points):
    import sldv_vtk

    return sldv_vtk.points_polydata(points, {})


@pytest.mark.parametrize(
    "case, message",
    [
        ("no input columns", "the targets table lacks the column(s) vx, vy (it has: name, range0, x, y, z)"),
        ("three targets", "TooFewTargetsError"),
        ("mesh without selection", "SLDVPose needs a point selection (Selection) and a table"),
        ("scanner file and separation", "Separation goes with Preset"),
        ("missing scanner file", "no such scanner file"),
    ],
)
def test_pose_errors_are_reported_with_an_empty_output(plugin, chen_zhu, case, message, tmp_path):
    alg = plugin.SLDVPose()
    table = targets_table(chen_zhu)
    inputs = [table]
    if case == "no input columns":
        table.RemoveColumnByName("vx")
        table.RemoveColumnByName("vy")
    elif case == "three targets":
        inputs = [targets_table(chen_zhu.subset(["1", "2", "3"]))]
    elif case == "mesh without selection":
        inputs = [sldv_vtk_points(chen_zhu.points)]
    elif case == "scanner file and separation":
        chen_zhu_scanner().save(tmp_path / "head.toml")
        alg.SetScannerFile(str(tmp_path / "head.toml"))
        alg.SetSeparation(30.0)
    else:
        alg.SetScannerFile(str(tmp_path / "nowhere.toml"))
    (out,) = run(alg, *inputs)
    assert message in alg.last_error and alg.last_error.startswith("SLDVPose: ")
    assert out.GetNumberOfPoints() == 0 and out.GetNumberOfCells() == 0
    assert field(out, "sldv_error") == [alg.last_error]


def test_selection_order_and_errors(rng):
    plane = vtkPlaneSource()
    plane.SetResolution(3, 3)
    plane.Update()
    ds = plane.GetOutput()
    assert selected_point_ids(index_selection([9, 2, 9, 5]), ds).tolist() == [9, 2, 5]
    with pytest.raises(sldv_core.InputError, match="picks point 99, but the data set has 16 points"):
        selected_point_ids(index_selection([99]), ds)
    from vtkmodules.vtkCommonDataModel import vtkSelectionNode

    cells = index_selection([1])
    cells.GetNode(0).SetFieldType(vtkSelectionNode.CELL)
    with pytest.raises(sldv_core.InputError, match="the selection holds cells, not points"):
        selected_point_ids(cells, ds)


def test_table_names_from_numbers_and_bad_values():
    table = vtkTable()
    for name, values in (
        ("Name", [1.0, 2.0]),
        ("x", [0, 1.0]),
        ("y", [0, 0.0]),
        ("z", [0, 0.0]),
        ("vx", [0.5, np.nan]),
        ("vy", [0, 0.0]),
    ):
        arr = vtk_np.numpy_to_vtk(np.array(values, dtype=float), deep=True)
        arr.SetName(name)
        table.AddColumn(arr)
    with pytest.raises(sldv_core.InputError, match="column 'vx' has a non-finite value in row 2"):
        table_to_targets(table)
    table.GetColumnByName("vx").SetValue(1, 0.25)
    ts = table_to_targets(table)
    assert ts.names == ["1", "2"] and ts.inputs[:, 0].tolist() == [0.5, 0.25]


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "sldv_core.cli", "demo", "--out", str(out), "--no-picture", "--quiet", "--points", "60"],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert proc.returncode == 0, proc.stderr
    return out / "campaign.sldv"


def core_fusion(c):
    values, inputs, _ = c.stack()
    e = np.tile([0.0, 0.0, 1.0], values.shape[:2] + (1,))
    for j, pl in enumerate(c.placements.values()):
        have = np.isfinite(inputs[:, j]).all(axis=1)
        e[have, j] = sldv_core.line_of_sight(pl.scanner, pl.pose, inputs[have, j])
    return sldv_core.fuse(e, values, sign=[pl.ldv_sign for pl in c.placements.values()])


def test_campaign_reader_then_fusion(plugin, campaign_file):
    reader = plugin.SLDVCampaignReader()
    reader.SetFileName(str(campaign_file))
    reader.SetPhase(90.0)
    structure, points, heads, lines = run(reader)
    assert reader.last_error == ""
    c = Campaign.load(campaign_file)
    fusion = core_fusion(c)
    ok = fusion.fused
    vel = fusion.velocity[:, :, 0]
    assert structure.GetNumberOfCells() == c.mesh.n_faces
    np.testing.assert_allclose(vtk_np.vtk_to_numpy(points.GetPoints().GetData()), c.points)
    np.testing.assert_allclose(point_array(points, "velocity_real")[ok], vel.real[ok], rtol=1e-9, atol=1e-9)
    # phase 90 deg: Re(v e^{i pi/2}) = -Im(v)
    np.testing.assert_allclose(point_array(points, "ods_displacement")[ok], -vel.imag[ok], rtol=1e-9, atol=1e-9)
    assert heads.GetNumberOfBlocks() == 3 and lines.GetNumberOfBlocks() == 3
    np.testing.assert_allclose(field(points, "frequency_hz"), c.stack()[2])
    assert reader.GetTimestepValues() == pytest.approx(c.stack()[2].tolist())
    for port in range(4):  # every output says which frequency line it holds
        got = reader.GetOutputDataObject(port).GetInformation().Get(vtkDataObject.DATA_TIME_STEP())
        assert got == pytest.approx(c.stack()[2][0])

    fus = plugin.SLDVFusion()
    fus.SetLDVSigma(0.05)
    fus.SetPhase(90.0)
    (out,) = run(fus, points)
    assert fus.last_error == ""
    np.testing.assert_allclose(point_array(out, "velocity_imag")[ok], vel.imag[ok], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(point_array(out, "ods_displacement")[ok], -vel.imag[ok], rtol=1e-9, atol=1e-9)
    assert np.isfinite(point_array(out, "uncertainty_95")[ok]).all()
    np.testing.assert_array_equal(point_array(out, "n_heads"), fusion.n_heads)

    # fusion of the reader's arrays with one head's readings dropped: nothing is fused any more
    points.GetPointData().RemoveArray("los_real_P2")
    (out,) = run(plugin.SLDVFusion(), points)
    assert out.GetNumberOfPoints() == 0


def test_lines_of_sight_filter_equals_aim(plugin, campaign_file, chen_zhu):
    c = Campaign.load(campaign_file)
    reader = plugin.SLDVCampaignReader()
    reader.SetFileName(str(campaign_file))
    structure, points, _, _ = run(reader)
    pose = plugin.SLDVPose()
    (head,) = run(pose, targets_table(chen_zhu))
    los = plugin.SLDVLinesOfSight()
    (out,) = run(los, head, points, structure)
    assert los.last_error == ""
    res = sldv_core.estimate_pose(sldv_core.Scanner.from_preset("chen-zhu-2016"), chen_zhu.points, chen_zhu.inputs)
    aimed = sldv_core.aim(res.scanner, res, c.points, normals=c.normals, mesh=c.mesh)
    assert out.GetNumberOfLines() == len(c.points)
    np.testing.assert_array_equal(
        vtk_np.vtk_to_numpy(out.GetCellData().GetArray("visible")).astype(bool), aimed.visible
    )
    np.testing.assert_allclose(
        vtk_np.vtk_to_numpy(out.GetCellData().GetArray("incidence_deg")), aimed.incidence_deg, rtol=1e-9
    )
    # a plain poly data as heads: no pose to use
    (out,) = run(plugin.SLDVLinesOfSight(), vtkPolyData(), points)
    assert out.GetNumberOfCells() == 0


@pytest.mark.parametrize("content", [b"", b"SQLite format 3\x00" + b"\x00" * 200, b"garbage\n" * 50])
def test_corrupt_campaign_is_reported(plugin, tmp_path, content):
    path = tmp_path / "bad.sldv"
    path.write_bytes(content)
    reader = plugin.SLDVCampaignReader()
    reader.SetFileName(str(path))
    outs = run(reader)
    assert reader.last_error.startswith("SLDVCampaignReader: FileFormatError: ")
    assert all(o.GetNumberOfPoints() == 0 for o in outs[:2])
    assert reader.GetTimestepValues() is None


def test_missing_and_directory_campaign(plugin, tmp_path):
    for name, text in (
        (str(tmp_path / "nope.sldv"), "FileFormatError"),
        (str(tmp_path), "FileFormatError"),
        ("", "no campaign file given"),
    ):
        reader = plugin.SLDVCampaignReader()
        reader.SetFileName(name)
        run(reader)
        assert text in reader.last_error, reader.last_error


def test_uff_reader_geometry(plugin):
    from pathlib import Path

    for name in ("oros_modal_cylinder_15_2412.uff", "testlab_wireframe_15_82.uff"):
        path = Path(__file__).parents[1] / "data" / "uff" / name
        g = sldv_core.read_geometry(path)
        reader = plugin.SLDVUFFReader()
        reader.SetFileName(str(path))
        (out,) = run(reader)
        assert reader.last_error == ""
        np.testing.assert_allclose(vtk_np.vtk_to_numpy(out.GetPoints().GetData()), g.nodes)
        np.testing.assert_array_equal(point_array(out, "node_id"), g.node_ids)
        if g.mesh is not None:
            assert out.GetNumberOfPolys() == g.mesh.n_faces
        else:
            assert out.GetNumberOfLines() == g.n_lines


def write_modes_uff(path, rng):
    """Four nodes and two real modes (datasets 15 and 55, analysis type 2), written with pyuff."""
    pyuff = pytest.importorskip("pyuff")
    ids = np.array([11, 12, 13, 14])
    xyz = np.array([[0, 0, 0], [100, 0, 0], [100, 50, 0], [0, 50, 0.0]])
    shapes = rng.normal(size=(2, 4, 3))
    sets = [
        pyuff.prepare_15(
            node_nums=ids.tolist(),
            def_cs=[0] * 4,
            disp_cs=[0] * 4,
            color=[1] * 4,
            x=xyz[:, 0],
            y=xyz[:, 1],
            z=xyz[:, 2],
        )
    ]
    for k, f in enumerate((12.5, 40.0)):
        perm = rng.permutation(4)
        s = shapes[k][perm]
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
                node_nums=ids[perm],
                r1=s[:, 0],
                r2=s[:, 1],
                r3=s[:, 2],
                id1="t",
                id2="NONE",
                id3="NONE",
                id4="NONE",
                id5="NONE",
            )
        )
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")
    return ids, xyz, shapes


def test_uff_reader_modes_follow_the_requested_time(plugin, tmp_path, rng):
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

    path = tmp_path / "modes.uff"
    ids, xyz, shapes = write_modes_uff(path, rng)
    modes = sldv_core.read_modes(path)
    reader = plugin.SLDVUFFReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    assert reader.GetTimestepValues() == [12.5, 40.0]
    for k, t in enumerate((12.5, 40.0)):
        reader.UpdateTimeStep(t)
        out = reader.GetOutputDataObject(0)
        assert reader.last_error == ""
        order = [list(modes.node_ids).index(i) for i in ids]  # read_modes keeps the file's node order
        np.testing.assert_allclose(point_array(out, "mode_shape"), np.real(modes.shapes[k][order]), atol=1e-12)
        # the numbers written, node by node (dataset 55 keeps 6 significant digits)
        np.testing.assert_allclose(point_array(out, "mode_shape"), shapes[k], rtol=1e-5, atol=1e-6)
        assert field(out, "mode").tolist() == [k]
        assert out.GetInformation().Get(vtkDataObject.DATA_TIME_STEP()) == t  # stamped with its mode
    reader.UpdateTimeStep(39.0)  # between steps: the nearest mode, and the output says which
    assert reader.GetOutputDataObject(0).GetInformation().Get(vtkDataObject.DATA_TIME_STEP()) == 40.0
    assert reader.GetOutputInformation(0).Get(sddp.TIME_STEPS()) == (12.5, 40.0)


def test_uff_reader_bad_file(plugin, tmp_path):
    bad = tmp_path / "bad.uff"
    bad.write_text("this is not a universal file\n")
    reader = plugin.SLDVUFFReader()
    reader.SetFileName(str(bad))
    (out,) = run(reader)
    assert reader.last_error.startswith("SLDVUFFReader: ") and out.GetNumberOfPoints() == 0


# ------------------------------------------------------------------ the getargspec fix, in this (plain) Python
def test_sitecustomize_adds_getargspec_and_runs_the_one_it_hides(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "sitecustomize.py").write_text("import os\nos.environ['SLDV_CHAINED'] = 'yes'\n")
    compat = ROOT / "plugin" / "sldv_paraview" / "compat"
    code = (
        "import inspect, os\n"
        "def f(self, a, b=2, *rest): pass\n"
        "spec = inspect.getargspec(f)\n"
        "print(spec.args, spec.varargs, spec.defaults, os.environ.get('SLDV_CHAINED'))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(compat), str(other)])),
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[0] == "['self', 'a', 'b'] rest (2,) yes"


def test_docstring_examples_of_the_new_sldv_vtk_modules():
    import doctest

    import sldv_vtk.readings
    import sldv_vtk.selection
    import sldv_vtk.tables

    for mod in (sldv_vtk.tables, sldv_vtk.selection, sldv_vtk.readings):
        result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.attempted > 0 and result.failed == 0, mod.__name__


def test_uff_reader_units_property_and_notes(plugin, tmp_path, rng):
    # the file's numbers read in the unit the user gives; a file without units says so in its output
    path = tmp_path / "modes.uff"
    write_modes_uff(path, rng)
    reader = plugin.SLDVUFFReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.last_error == ""
    base = vtk_np.vtk_to_numpy(reader.GetOutputDataObject(0).GetPoints().GetData()).copy()
    notes = field(reader.GetOutputDataObject(0), "sldv_notes") or []
    assert any("declares no units" in n for n in notes)
    kinds = field(reader.GetOutputDataObject(0), "sldv_note_kinds") or []
    assert len(kinds) == len(notes) and "no-units" in kinds
    reader.SetUnits("m")
    reader.Update()
    metres = vtk_np.vtk_to_numpy(reader.GetOutputDataObject(0).GetPoints().GetData())
    np.testing.assert_allclose(metres, 1000.0 * base)
    assert not any("declares no units" in n for n in (field(reader.GetOutputDataObject(0), "sldv_notes") or []))
