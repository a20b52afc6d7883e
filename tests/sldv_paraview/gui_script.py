"""Run by the ParaView GUI (paraview --script=...): the plugin, loaded from PV_PLUGIN_PATH, on a campaign.

Reads SLDV_CAMPAIGN, writes SLDV_SCREENSHOT and a JSON summary to SLDV_RESULT, then quits the GUI.
"""

import json
import os

from paraview.simple import ColorBy, GetActiveViewOrCreate, Glyph, OutputPort, Render, SaveScreenshot, Show

result = {
    "proxies": [
        n
        for n in ("SLDVCampaignReader", "SLDVFusion", "SLDVPose", "SLDVLinesOfSight", "SLDVUFFReader")
        if n in globals() or hasattr(__import__("paraview.simple", fromlist=["x"]), n)
    ]
}
try:
    import paraview.simple as simple

    reader = simple.SLDVCampaignReader(FileName=os.environ["SLDV_CAMPAIGN"])
    view = GetActiveViewOrCreate("RenderView")
    view.ViewSize = [1000, 700]
    view.OrientationAxesVisibility = 0
    Show(OutputPort(reader, 0), view)
    fusion = simple.SLDVFusion(Input=OutputPort(reader, 1))
    arrows = Glyph(Input=fusion, GlyphType="Arrow")
    arrows.OrientationArray = ["POINTS", "ods_displacement"]
    arrows.ScaleArray = ["POINTS", "ods_displacement"]
    arrows.ScaleFactor = 0.2
    arrows.GlyphMode = "All Points"
    shown = Show(arrows, view)
    ColorBy(shown, ("POINTS", "magnitude"))
    shown.RescaleTransferFunctionToDataRange(True)
    view.CameraPosition = [600.0, -800.0, 600.0]
    view.CameraFocalPoint = [150.0, 100.0, 0.0]
    view.CameraViewUp = [0.0, 0.0, 1.0]
    view.ResetCamera()
    Render(view)
    SaveScreenshot(os.environ["SLDV_SCREENSHOT"], view, ImageResolution=[1000, 700])
    result["n_points"] = fusion.GetDataInformation().GetNumberOfPoints()
except Exception as exc:  # reported to the test through the result file
    result["error"] = f"{type(exc).__name__}: {exc}"
with open(os.environ["SLDV_RESULT"], "w") as f:
    json.dump(result, f)
os._exit(0)  # the GUI would otherwise wait for its user
