"""sldv's ParaView plugin: campaign and UFF readers, pose, lines of sight and fusion filters.

Load it in the GUI (Tools > Manage Plugins > Load New, or ``PV_PLUGIN_PATH`` set to
this folder), or in pvpython/pvbatch with ``LoadPlugin(path, ns=globals())``. The
proxies appear in the "SLDV" filter category under the Python names
``SLDVCampaignReader``, ``SLDVUFFReader``, ``SLDVPose``, ``SLDVLinesOfSight`` and
``SLDVFusion``. Debian's ParaView 5.11 on Python 3.11 needs
``plugin/sldv_paraview/compat`` on ``PYTHONPATH`` first (see docs/paraview-plugin.md).

Each algorithm's ``RequestData`` only converts VTK data, calls ``sldv_core`` and
converts back (the conversions are in ``sldv_vtk``). A bad input never raises into
ParaView: the error goes to ParaView's output messages (``vtkOutputWindow``), the
output is empty and carries the message as the field array ``sldv_error``.

Outside ParaView (plain VTK) the decorators are no-ops and the classes are
ordinary ``VTKPythonAlgorithmBase`` algorithms.
"""

from __future__ import annotations

import sys
from pathlib import Path


def _make_importable() -> None:
    """Find sldv_core and sldv_vtk installed, or else beside this file (a wheel) or in its checkout.

    In an installed wheel this file is ``site-packages/sldv_paraview/plugins/SLDVPlugin.py``, so both
    packages sit two folders up; in a checkout sldv_vtk is in ``plugin/`` and sldv_core one further up.
    ParaView's own Python (Debian's python3) does not see a venv, hence the search.
    """
    here = Path(__file__).resolve().parent
    for module in ("sldv_core", "sldv_vtk"):
        try:
            __import__(module)
        except ImportError:
            for folder in (here.parents[1], here.parents[2]):
                # Appended, not prepended: what ParaView's Python has itself (numpy, scipy) keeps precedence.
                if (folder / module).is_dir():
                    if str(folder) not in sys.path:
                        sys.path.append(str(folder))
                    break


_make_importable()

import numpy as np  # noqa: E402
from vtkmodules.util import numpy_support as nps  # noqa: E402
from vtkmodules.vtkCommonCore import vtkOutputWindow  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSet, vtkPolyData, vtkSelection, vtkTable  # noqa: E402
from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm, vtkStreamingDemandDrivenPipeline  # noqa: E402

try:
    from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy
except ImportError:  # plain VTK: the decorators only describe the proxies to ParaView

    class _NoDecorators:
        def __getattr__(self, name):
            return lambda *args, **kwargs: lambda obj: obj

    smproxy = smproperty = smdomain = smhint = _NoDecorators()

import sldv_core  # noqa: E402
import sldv_vtk  # noqa: E402
from sldv_core import Campaign, InputError, SLDVError  # noqa: E402
from sldv_vtk.algorithm import (  # noqa: E402
    FrequencySteps,
    SLDVAlgorithm,
    add_point_arrays,
    line_for_time,
    point_array,
    report_error,
    update_piece,
)
from sldv_vtk.geometry import string_array  # noqa: E402
from sldv_vtk.readings import empty_fusion_arrays, empty_like, placement_readings, readings_from_points  # noqa: E402
from sldv_vtk.selection import selected_point_ids  # noqa: E402
from sldv_vtk.tables import (  # noqa: E402
    add_field_arrays,
    pose_field_arrays,
    pose_from_field_data,
    scanner_from_field_data,
    table_inputs,
    table_to_targets,
)

paraview_plugin_name = "SLDV"
paraview_plugin_version = sldv_core.__version__

_MENU = '<ShowInMenu category="SLDV"/>'
_PRESETS = "".join(f'<String value="{p}"/>' for p in sldv_core.PRESETS)
_METHODS = "".join(f'<String value="{m}"/>' for m in sldv_core.METHODS)
SDDP = vtkStreamingDemandDrivenPipeline


# ---------------------------------------------------------------------------------------- campaign reader
@smproxy.reader(
    name="SLDVCampaignReader", label="SLDVCampaignReader", extensions="sldv", file_description="SLDV campaign files"
)
@smproperty.xml(
    '<OutputPort name="Structure" index="0"/><OutputPort name="Points" index="1"/>'
    '<OutputPort name="Heads" index="2"/><OutputPort name="LinesOfSight" index="3"/>'
)
class SLDVCampaignReader(FrequencySteps):
    """A campaign file: structure, points with the fused ODS, heads and lines of sight (4 output ports).

    Time steps are the frequency lines' frequencies (Hz): ParaView's time picks
    the line, which is how Animate Modes steps through them. The points carry
    ``sldv_vtk.fusion_point_arrays`` of that line, ``ods_displacement`` at
    ``Phase`` (for Warp By Vector) and the per-placement readings of
    ``sldv_vtk.readings.placement_readings``; field data ``frequency_hz`` and ``line``.
    """

    name = "SLDVCampaignReader"

    def __init__(self):
        SLDVAlgorithm.__init__(self, nInputPorts=0, nOutputPorts=4)
        self._filename = ""
        self._phase = 0.0
        self._max_condition = 0.0  # 0: the fusion the file holds (sldv fuse); > 0: fused here with it
        self._cache = None  # (key, campaign, fusion or error text, frequencies)

    def FillOutputPortInformation(self, port, info):
        info.Set(vtkDataObject.DATA_TYPE_NAME(), "vtkPolyData" if port < 2 else "vtkMultiBlockDataSet")
        return 1

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="sldv", file_description="SLDV campaign files")
    def SetFileName(self, name):
        if name != self._filename:
            self._filename = name
            self._cache = None
            self.Modified()

    @smproperty.doublevector(name="Phase", default_values=0.0)
    @smdomain.doublerange(min=0.0, max=360.0)
    def SetPhase(self, value):
        if value != self._phase:
            self._phase = float(value)
            self.Modified()

    @smproperty.doublevector(name="MaxCondition", default_values=0.0)
    def SetMaxCondition(self, value):
        """0 (the default) shows the fusion the file holds; a value fuses here with it (and says so)."""
        if value != self._max_condition:
            self._max_condition = float(value)
            self._cache = None
            self.Modified()

    def _load(self):
        path = Path(self._filename or "")
        if not self._filename:
            raise InputError("no campaign file given (FileName is empty)")
        key = (str(path), path.stat().st_mtime_ns if path.is_file() else None, self._max_condition)
        if self._cache is None or self._cache[0] != key:
            # Loaded whole: every time step reads the measured readings of its line from it. The
            # fusion gives the frequency axis (stack() copied every measurement again to find it).
            campaign = Campaign.load(path)
            try:
                fusion = sldv_vtk.campaign_fusion(
                    campaign, max_condition=self._max_condition if self._max_condition > 0 else None
                )
                freq = np.asarray(fusion.frequency_hz, dtype=float)
            except SLDVError as exc:  # a campaign not yet scanned or fused still shows its geometry
                fusion, freq = " ".join(str(exc).split()), np.zeros(0)
            self._cache = (key, campaign, fusion, freq)
        return self._cache[1:]

    def _frequencies(self) -> np.ndarray:
        try:
            return self._load()[2]
        except Exception:  # reported by RequestData, which runs next
            return np.zeros(0)

    @smproperty.doublevector(name="TimestepValues", information_only="1", si_class="vtkSITimeStepsProperty")
    def GetTimestepValues(self):
        """The frequency lines (Hz), which ParaView offers as time steps."""
        return self._frequencies().tolist() or None

    def execute(self, in_info, out_info):
        outputs = [vtkDataObject.GetData(out_info, port) for port in range(4)]
        campaign, fusion, freq = self._load()
        line = line_for_time(out_info, freq)
        fused = not isinstance(fusion, str)
        mb = sldv_vtk.campaign_multiblock(campaign, fusion=fusion if fused else None, line=line, phase_deg=self._phase)
        for port in range(4):
            outputs[port].ShallowCopy(mb.GetBlock(port))
        points = outputs[1]
        if not fused:
            missing = sldv_vtk.fusion_missing(campaign)  # a campaign in progress: what fusing still needs
            more = f" ({missing})" if missing else ""
            report_error(self.name, InputError(f"{self._filename}: showing geometry only: {fusion}{more}"))
        elif points.GetNumberOfPoints():
            arrays, pids, signs = placement_readings(campaign, line)
            add_point_arrays(points, arrays)
            points.GetFieldData().AddArray(string_array("placement_id", pids))
            add_field_arrays(
                points.GetFieldData(),
                {
                    "ldv_sign": np.array(signs, dtype=np.int32),
                    "frequency_hz": np.array([freq[line]]),
                    "line": np.array([line], dtype=np.int32),
                },
            )
        points.GetFieldData().AddArray(string_array("campaign", [campaign.name]))
        for note in fusion.notes if fused else ():  # also the points' field data sldv_notes
            vtkOutputWindow.GetInstance().DisplayWarningText(f"{self.name}: {self._filename}: note: {note}\n")
        if update_piece(out_info) > 0:  # under MPI, rank 0 holds the whole (small) campaign; the others its arrays
            for out in outputs:
                out.ShallowCopy(empty_like(out))


# ---------------------------------------------------------------------------------------- UFF reader
@smproxy.reader(
    name="SLDVUFFReader",
    label="SLDVUFFReader",
    extensions=["uff", "unv"],
    file_description="Universal File Format (UFF/UNV) geometry and mode shapes",
)
class SLDVUFFReader(FrequencySteps):
    """Nodes, elements and mode shapes of a UFF/UNV file (``sldv_core.read_geometry``/``read_modes``).

    Output: poly data of the nodes with triangles (or lines) and point arrays
    ``node_id`` and, with modes, ``mode_shape`` of the mode whose frequency is the
    requested time (time steps = the modes' frequencies, for Animate Modes).
    """

    name = "SLDVUFFReader"

    def __init__(self):
        SLDVAlgorithm.__init__(self, nInputPorts=0, nOutputPorts=1, outputType="vtkPolyData")
        self._filename = ""
        self._units = ""  # "" : what the file declares (else mm, and the output says so)
        self._cache = None

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions=["uff", "unv"], file_description="UFF files")
    def SetFileName(self, name):
        if name != self._filename:
            self._filename = name
            self._cache = None
            self.Modified()

    @smproperty.stringvector(name="Units", default_values="")
    def SetUnits(self, units):
        """The file's length unit (mm, m, in...), overriding what it declares; empty: the file's own."""
        if units != self._units:
            self._units = units or ""
            self._cache = None
            self.Modified()

    def _load(self):
        read_geometry = getattr(sldv_core, "read_geometry", None)
        if read_geometry is None:
            raise InputError("this sldv_core has no read_geometry(): update sldv to read UFF files")
        if not self._filename:
            raise InputError("no UFF file given (FileName is empty)")
        key = (self._filename, self._units)
        if self._cache is None or self._cache[0] != key:
            geometry = read_geometry(self._filename, units=self._units or None)
            try:
                modes = sldv_core.read_modes(self._filename, units=self._units or None)
            except SLDVError:  # geometry without mode shapes
                modes = None
            self._cache = (key, geometry, modes)
        return self._cache[1:]

    def _frequencies(self) -> np.ndarray:
        try:
            modes = self._load()[1]
        except Exception:  # reported by RequestData
            return np.zeros(0)
        return np.zeros(0) if modes is None else np.asarray(modes.frequencies_hz, dtype=float)

    @smproperty.doublevector(name="TimestepValues", information_only="1", si_class="vtkSITimeStepsProperty")
    def GetTimestepValues(self):
        """The modes' frequencies (Hz), which ParaView offers as time steps."""
        return self._frequencies().tolist() or None

    def execute(self, in_info, out_info):
        out = vtkPolyData.GetData(out_info)
        if update_piece(out_info) > 0:
            return
        geometry, modes = self._load()
        if geometry.mesh is not None:
            pd = sldv_vtk.mesh_to_polydata(geometry.mesh)
        else:
            pd = sldv_vtk.points_polydata(geometry.nodes, {})
            lines = np.asarray(geometry.lines, dtype=np.int64).reshape(-1, 2)
            if len(lines):
                from vtkmodules.vtkCommonDataModel import vtkCellArray

                cells = vtkCellArray()
                for a, b in lines:
                    cells.InsertNextCell(2, [int(a), int(b)])
                pd.SetLines(cells)
        out.ShallowCopy(pd)
        arrays = {"node_id": np.asarray(geometry.node_ids, dtype=np.int64)}
        if geometry.notes:  # no units declared, an implausible size, the node frames: with the data, and said
            texts = [n.text for n in geometry.notes]
            out.GetFieldData().AddArray(string_array("sldv_notes", texts))
            # their kinds beside them (GeometryNote.kind), as the PyVista reader gives: callers test the kind
            out.GetFieldData().AddArray(string_array("sldv_note_kinds", [n.kind for n in geometry.notes]))
            for note in texts:
                vtkOutputWindow.GetInstance().DisplayWarningText(f"{self.name}: {self._filename}: note: {note}\n")
        if modes is not None:
            freq = np.asarray(modes.frequencies_hz, dtype=float)
            k = line_for_time(out_info, freq)
            index = {int(n): i for i, n in enumerate(modes.node_ids)}
            shape = np.zeros((len(geometry.node_ids), 3))
            rows = [index.get(int(n), -1) for n in geometry.node_ids]
            have = np.array(rows) >= 0
            shape[have] = np.real(np.asarray(modes.shapes)[k][np.array(rows)[have]])
            arrays["mode_shape"] = shape
            add_field_arrays(out.GetFieldData(), {"frequency_hz": freq, "mode": np.array([k], dtype=np.int32)})
        add_point_arrays(out, arrays)
        if "mode_shape" in arrays:
            out.GetPointData().SetActiveVectors("mode_shape")


# ---------------------------------------------------------------------------------------- pose
@smproxy.filter(name="SLDVPose", label="SLDVPose")
@smhint.xml(_MENU)
@smproperty.input(name="Selection", port_index=2)
@smdomain.datatype(dataTypes=["vtkSelection"], composite_data_supported=False)
@smhint.xml("<Optional/><SelectionInput/>")
@smproperty.input(name="Inputs", port_index=1)
@smdomain.datatype(dataTypes=["vtkTable"], composite_data_supported=False)
@smhint.xml("<Optional/>")
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkTable", "vtkDataSet"], composite_data_supported=False)
class SLDVPose(SLDVAlgorithm):
    """A head's pose from registration targets: a targets table, or selected points plus a table of inputs.

    Output: the head glyph and its lines of sight to the targets (poly data),
    with the field arrays of ``sldv_vtk.tables.pose_field_arrays`` (``R``, ``T``,
    ``Covariance``, residuals and outlier flags per target, the scanner).
    """

    name = "SLDVPose"

    def __init__(self):
        SLDVAlgorithm.__init__(self, nInputPorts=3, nOutputPorts=1, outputType="vtkPolyData")
        self._preset = "chen-zhu-2016"
        self._scanner_file = ""
        self._separation = 0.0
        self._method = "ml"
        self._head_size = 0.0

    def FillInputPortInformation(self, port, info):
        types = {0: ("vtkTable", "vtkDataSet"), 1: ("vtkTable",), 2: ("vtkSelection",)}[port]
        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), types[0])
        for t in types[1:]:
            info.Append(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), t)
        if port > 0:
            info.Set(vtkAlgorithm.INPUT_IS_OPTIONAL(), 1)
        return 1

    def _set(self, attr, value):
        if getattr(self, attr) != value:
            setattr(self, attr, value)
            self.Modified()

    @smproperty.stringvector(name="Preset", default_values="chen-zhu-2016")
    @smdomain.xml(f'<StringListDomain name="list">{_PRESETS}</StringListDomain>')
    def SetPreset(self, value):
        self._set("_preset", str(value))

    @smproperty.stringvector(name="ScannerFile", default_values="")
    @smdomain.filelist()
    @smhint.filechooser(extensions="toml", file_description="sldv scanner files")
    def SetScannerFile(self, value):
        self._set("_scanner_file", str(value or ""))

    @smproperty.doublevector(name="Separation", default_values=0.0)
    def SetSeparation(self, value):
        """Mirror separation (mm) with a preset; 0 keeps the preset's."""
        self._set("_separation", float(value))

    @smproperty.stringvector(name="Method", default_values="ml")
    @smdomain.xml(f'<StringListDomain name="list">{_METHODS}</StringListDomain>')
    def SetMethod(self, value):
        self._set("_method", str(value))

    @smproperty.doublevector(name="HeadSize", default_values=0.0)
    def SetHeadSize(self, value):
        """Length of the head glyph's axes (mm); 0: a tenth of the mean target range."""
        self._set("_head_size", float(value))

    def scanner(self) -> sldv_core.Scanner:
        if self._scanner_file:
            if self._separation > 0:
                raise InputError("Separation goes with Preset; a scanner file carries its own separation")
            return sldv_core.Scanner.load(self._scanner_file)
        return sldv_core.Scanner.from_preset(
            self._preset, separation_mm=self._separation if self._separation > 0 else None
        )

    def targets(self, in_info) -> sldv_core.TargetSet:
        data = vtkDataObject.GetData(in_info[0], 0)
        if isinstance(data, vtkTable):
            return table_to_targets(data)
        if not isinstance(data, vtkDataSet):
            raise InputError(
                f"Input must be a targets table or a data set with a point selection; got {type(data).__name__}"
            )
        selection = vtkSelection.GetData(in_info[2], 0) if in_info[2].GetNumberOfInformationObjects() else None
        table = vtkTable.GetData(in_info[1], 0) if in_info[1].GetNumberOfInformationObjects() else None
        if selection is None or table is None:
            raise InputError(
                "with a data set as Input, SLDVPose needs a point selection (Selection) and a "
                "table of the scanner inputs that hit each selected point (Inputs: vx, vy)"
            )
        ids = selected_point_ids(selection, data)
        names, inputs = table_inputs(table)
        if len(ids) != len(inputs):
            raise InputError(
                f"{len(ids)} points are selected but the table of inputs has {len(inputs)} rows: "
                "select one point per row, in the table's order"
            )
        pts = np.array([data.GetPoint(int(i)) for i in ids]).reshape(-1, 3)
        names = names or [f"point {int(i)}" for i in ids]
        return sldv_core.TargetSet(names=list(names), points=pts, inputs=inputs)

    def execute(self, in_info, out_info):
        out = vtkPolyData.GetData(out_info)
        first = vtkDataObject.GetData(in_info[0], 0)
        if update_piece(out_info) > 0 and (first is None or _n_items(first) == 0):
            return  # an empty piece under MPI: the pose is computed where the targets are
        targets = self.targets(in_info)
        result = sldv_core.estimate_pose(
            self.scanner(),
            targets.points,
            targets.inputs,
            names=targets.names,
            method=self._method,
            initial_ranges=targets.initial_ranges,
        )
        size = self._head_size if self._head_size > 0 else 0.1 * float(np.mean(result.ranges_mm))
        from vtkmodules.vtkFiltersCore import vtkAppendPolyData

        append = vtkAppendPolyData()
        append.AddInputData(sldv_vtk.head_polydata(result, size_mm=size))
        append.AddInputData(sldv_vtk.lines_of_sight_polydata(result.T, targets.points))
        append.Update()
        out.ShallowCopy(append.GetOutput())
        add_field_arrays(out.GetFieldData(), pose_field_arrays(result))


def _n_items(data) -> int:
    if isinstance(data, vtkTable):
        return data.GetNumberOfRows()
    return data.GetNumberOfPoints() if isinstance(data, vtkDataSet) else 0


# ---------------------------------------------------------------------------------------- lines of sight
@smproxy.filter(name="SLDVLinesOfSight", label="SLDVLinesOfSight")
@smhint.xml(_MENU)
@smproperty.input(name="Structure", port_index=2)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
@smhint.xml("<Optional/>")
@smproperty.input(name="Points", port_index=1)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
@smproperty.input(name="Heads", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class SLDVLinesOfSight(SLDVAlgorithm):
    """Line segments from a head (SLDVPose's output) to points, with visibility and incidence angle.

    Cell arrays as ``sldv_vtk.lines_of_sight_polydata`` (``state``, ``visible``,
    ``incidence_deg``, ``length_mm``) plus ``within_limits`` and the inputs
    ``vx``/``vy`` that aim at each point. Visibility is checked against the
    optional ``Structure`` mesh; normals come from the points' ``normals`` array
    or the mesh.
    """

    name = "SLDVLinesOfSight"

    def __init__(self):
        SLDVAlgorithm.__init__(self, nInputPorts=3, nOutputPorts=1, outputType="vtkPolyData")
        self._max_incidence = 75.0

    def FillInputPortInformation(self, port, info):
        info.Set(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkPolyData" if port != 1 else "vtkDataSet")
        if port == 2:
            info.Set(vtkAlgorithm.INPUT_IS_OPTIONAL(), 1)
        return 1

    @smproperty.doublevector(name="MaxIncidence", default_values=75.0)
    @smdomain.doublerange(min=0.0, max=90.0)
    def SetMaxIncidence(self, value):
        if value != self._max_incidence:
            self._max_incidence = float(value)
            self.Modified()

    def execute(self, in_info, out_info):
        out = vtkPolyData.GetData(out_info)
        heads = vtkPolyData.GetData(in_info[0], 0)
        points = vtkDataSet.GetData(in_info[1], 0)
        if update_piece(out_info) > 0 and (heads.GetNumberOfPoints() == 0 or points.GetNumberOfPoints() == 0):
            return
        pose = pose_from_field_data(heads.GetFieldData())
        scanner = scanner_from_field_data(heads.GetFieldData())
        if scanner is None:
            raise InputError("the heads input carries no scanner (field array 'scanner'): use SLDVPose's output")
        pts = nps.vtk_to_numpy(points.GetPoints().GetData()).astype(float) if points.GetNumberOfPoints() else None
        if pts is None:
            raise InputError("the points input has no points")
        mesh = None
        if in_info[2].GetNumberOfInformationObjects():
            structure = vtkPolyData.GetData(in_info[2], 0)
            if structure is not None and structure.GetNumberOfCells():
                mesh = sldv_vtk.polydata_to_mesh(structure)
        normals = point_array(points, "normals")
        aimed = sldv_core.aim(scanner, pose, pts, normals=normals, mesh=mesh, max_incidence_deg=self._max_incidence)
        incidence = aimed.incidence_deg if (normals is not None or mesh is not None) else None
        out.ShallowCopy(
            sldv_vtk.lines_of_sight_polydata(pose.translation, pts, visible=aimed.visible, incidence_deg=incidence)
        )
        for name, values in (
            ("within_limits", aimed.within_limits.astype(np.uint8)),
            ("vx", aimed.inputs[:, 0]),
            ("vy", aimed.inputs[:, 1]),
        ):
            arr = nps.numpy_to_vtk(np.ascontiguousarray(values), deep=True)
            arr.SetName(name)
            out.GetCellData().AddArray(arr)


# ---------------------------------------------------------------------------------------- fusion
@smproxy.filter(name="SLDVFusion", label="SLDVFusion")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData"], composite_data_supported=False)
class SLDVFusion(SLDVAlgorithm):
    """3D vectors on the points from the readings of three or more placements (``sldv_core.fuse``).

    Input: points carrying, per placement ``<id>``, ``los_real_<id>``,
    ``los_imag_<id>`` (mm/s, NaN where not measured) and ``los_dir_<id>`` (unit
    vector toward the head), with the field arrays ``placement_id`` and
    ``ldv_sign``: ``sldv_vtk.readings``, as the campaign reader's Points have them.
    Output: the points with ``sldv_vtk.fusion_point_arrays`` (velocity,
    magnitude, condition, ``uncertainty_95`` when ``LDVSigma`` > 0...) and
    ``ods_displacement`` at ``Phase``.
    """

    name = "SLDVFusion"

    def __init__(self):
        SLDVAlgorithm.__init__(self, nInputPorts=1, nOutputPorts=1, outputType="vtkPolyData")
        self._max_condition = 100.0
        self._ldv_sigma = 0.0
        self._phase = 0.0

    def _set(self, attr, value):
        if getattr(self, attr) != value:
            setattr(self, attr, value)
            self.Modified()

    @smproperty.doublevector(name="MaxCondition", default_values=100.0)
    def SetMaxCondition(self, value):
        self._set("_max_condition", float(value))

    @smproperty.doublevector(name="LDVSigma", default_values=0.0)
    def SetLDVSigma(self, value):
        """LDV noise (mm/s, real and imaginary parts each); 0: no uncertainty arrays."""
        self._set("_ldv_sigma", float(value))

    @smproperty.doublevector(name="Phase", default_values=0.0)
    @smdomain.doublerange(min=0.0, max=360.0)
    def SetPhase(self, value):
        self._set("_phase", float(value))

    def execute(self, in_info, out_info):
        inp = vtkPolyData.GetData(in_info[0], 0)
        out = vtkPolyData.GetData(out_info)
        if update_piece(out_info) > 0 and inp.GetNumberOfPoints() == 0:
            out.ShallowCopy(inp)  # an empty piece under MPI: the same arrays as rank 0, with no rows
            add_point_arrays(out, empty_fusion_arrays())
            return
        e, v, signs = readings_from_points(inp)
        fusion = sldv_core.fuse(
            e,
            v,
            ldv_sigma_mm_s=self._ldv_sigma if self._ldv_sigma > 0 else None,
            max_condition=self._max_condition,
            sign=signs,
        )
        out.ShallowCopy(inp)
        arrays = sldv_vtk.fusion_point_arrays(fusion, normals=point_array(inp, "normals"))
        arrays["ods_displacement"] = sldv_vtk.ods_displacement(fusion, phase_deg=self._phase)
        for name in arrays:
            out.GetPointData().RemoveArray(name)
        add_point_arrays(out, arrays)
        out.GetPointData().SetActiveVectors("ods_displacement")
