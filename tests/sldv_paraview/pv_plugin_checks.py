"""Run inside pvbatch/pvpython: the SLDV plugin's proxies on real data; prints one SLDV-JSON line.

Usage: pvbatch pv_plugin_checks.py PLUGIN CHECK ARGS...
  pose TARGETS.csv                    SLDVPose on ParaView's CSV reader output
  selection MESH.vtp INPUTS.csv IDS   SLDVPose on a SelectIDs selection of mesh points (ids comma-separated)
  campaign CAMPAIGN.sldv              SLDVCampaignReader outputs, then SLDVFusion on its points
  lines CAMPAIGN.sldv TARGETS.csv     SLDVLinesOfSight from a pose to the campaign's points
  uff FILE.uff                        SLDVUFFReader output
  bad-table TABLE.csv                 SLDVPose on a table without the input columns
  bad-selection MESH.vtp INPUTS.csv IDS
  bad-campaign FILE                   SLDVCampaignReader on a corrupt file
"""

import json
import sys

from paraview import servermanager as sm
from paraview.simple import CSVReader, GetActiveViewOrCreate, LoadPlugin, OutputPort, SelectIDs, Show, XMLPolyDataReader
from vtkmodules.util.numpy_support import vtk_to_numpy

plugin, check, *args = sys.argv[1:]
LoadPlugin(plugin, ns=globals())


def field(data, name):
    arr = data.GetFieldData().GetAbstractArray(name)
    if arr is None:
        return None
    if hasattr(arr, "GetNumberOfComponents") and arr.IsNumeric():
        return vtk_to_numpy(arr).tolist()
    return [arr.GetValue(i) for i in range(arr.GetNumberOfValues())]


def point_arrays(data):
    pd = data.GetPointData()
    return {
        pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)).tolist()
        for i in range(pd.GetNumberOfArrays())
        if pd.GetArray(i) is not None
    }


def pose_out(proxy):
    proxy.UpdatePipeline()
    d = sm.Fetch(proxy)
    return {
        "n_points": d.GetNumberOfPoints(),
        "n_cells": d.GetNumberOfCells(),
        **{k: field(d, k) for k in ("R", "T", "Covariance", "target_name", "residual_mm", "outlier", "sldv_error")},
    }


def selection_pose(mesh_file, inputs_file, ids):
    mesh = XMLPolyDataReader(FileName=[mesh_file])
    Show(mesh, GetActiveViewOrCreate("RenderView"))
    ids = [int(i) for i in ids.split(",")] if ids else []
    # one point at a time, each added to the selection: how a user picks targets in order (Interactive
    # Select Points On, Ctrl to add). One SelectIDs call with all the ids would give them in id order.
    for k, i in enumerate(ids):
        SelectIDs(IDs=[0, i], FieldType="POINT", Source=mesh, Modifier="ADD" if k else None)
    sel = sm._getPyProxy(mesh.SMProxy.GetSelectionInput(0))
    table = CSVReader(FileName=[inputs_file])
    return pose_out(SLDVPose(Input=mesh, Inputs=table, Selection=sel, Preset="chen-zhu-2016", Separation=34.5))


out = {}
if check in ("pose", "bad-table"):
    out = pose_out(SLDVPose(Input=CSVReader(FileName=[args[0]]), Preset="chen-zhu-2016", Separation=34.5))
elif check in ("selection", "bad-selection"):
    out = selection_pose(*args)
elif check in ("campaign", "bad-campaign"):
    reader = SLDVCampaignReader(FileName=args[0])
    reader.UpdatePipeline()
    out["time_steps"] = (
        list(reader.TimestepValues) if hasattr(reader.TimestepValues, "__len__") else [reader.TimestepValues]
    )
    for port, name in enumerate(("structure", "points", "heads", "lines_of_sight")):
        d = sm.Fetch(reader, idx=port)
        info = {"n_points": d.GetNumberOfPoints(), "class": d.GetClassName(), "sldv_error": field(d, "sldv_error")}
        if name == "points":
            info["arrays"] = point_arrays(d)
            info["placement_id"] = field(d, "placement_id")
        if name == "heads":
            info["n_blocks"] = d.GetNumberOfBlocks()
            info["T"] = [field(d.GetBlock(k), "T") for k in range(d.GetNumberOfBlocks())]
        out[name] = info
    if check == "campaign":
        fusion = SLDVFusion(Input=OutputPort(reader, 1))
        fusion.UpdatePipeline()
        out["fusion"] = point_arrays(sm.Fetch(fusion))
elif check == "lines":
    reader = SLDVCampaignReader(FileName=args[0])
    pose = SLDVPose(Input=CSVReader(FileName=[args[1]]), Preset="chen-zhu-2016")
    los = SLDVLinesOfSight(Heads=pose, Points=OutputPort(reader, 1), Structure=OutputPort(reader, 0))
    los.UpdatePipeline()
    d = sm.Fetch(los)
    cd = d.GetCellData()
    out = {
        "n_lines": d.GetNumberOfLines(),
        "sldv_error": field(d, "sldv_error"),
        "cells": {cd.GetArrayName(i): vtk_to_numpy(cd.GetArray(i)).tolist() for i in range(cd.GetNumberOfArrays())},
    }
elif check == "uff":
    reader = SLDVUFFReader(FileName=args[0])
    reader.UpdatePipeline()
    d = sm.Fetch(reader)
    out = {
        "n_points": d.GetNumberOfPoints(),
        "n_cells": d.GetNumberOfCells(),
        "arrays": point_arrays(d),
        "sldv_error": field(d, "sldv_error"),
        "frequency_hz": field(d, "frequency_hz"),
    }
print("SLDV-JSON " + json.dumps(out))
