"""pvbatch: a campaign through the SLDV ParaView plugin: poses, fusion, one image per frequency line, a state file.

Loads the plugin, reads the campaign (SLDVCampaignReader), re-estimates each
placement's pose from its registration targets with SLDVPose (the targets go
through ParaView's CSV reader, as a user's file would), fuses the three
placements with SLDVFusion and renders the structure, the heads, the lines of
sight and the fused ODS as arrows, one PNG per frequency line (ParaView's time is
the line's frequency). Writes sldv_line<k>_<f>Hz.png and sldv_campaign.pvsm into
the current folder and prints their paths.

Without a campaign argument it first simulates one (the ``sldv demo`` campaign).

Run (Debian's ParaView 5.11 needs the getargspec fix on PYTHONPATH; rendering
needs an X display there):
  PYTHONPATH=plugin/sldv_paraview/compat:. xvfb-run -a -s "-screen 0 1920x1080x24" \
      pvbatch examples/paraview_campaign_images.py [CAMPAIGN.sldv]
Under MPI (same images): mpirun -np 2 pvbatch examples/paraview_campaign_images.py
"""

import sys
from pathlib import Path

from paraview import simple as pv

HERE = Path(__file__).resolve().parent
pv.LoadPlugin(str(HERE.parent / "plugin" / "sldv_paraview" / "plugins" / "SLDVPlugin.py"), ns=globals())
from sldv_core import Campaign  # noqa: E402  (the plugin made sldv_core importable from this checkout)

out = Path.cwd()
if len(sys.argv) > 1:
    campaign_path = Path(sys.argv[1]).resolve()
else:
    from sldv_core.demo import run_demo

    campaign_path = run_demo(out / "sldv-demo", picture=False)["campaign_path"]

campaign = Campaign.load(campaign_path)
reader = SLDVCampaignReader(FileName=str(campaign_path))  # noqa: F821  (made by LoadPlugin)
view = pv.CreateView("RenderView")
view.ViewSize = [1200, 800]
view.OrientationAxesVisibility = 0
view.Background = [1.0, 1.0, 1.0]
if hasattr(view, "UseColorPaletteForBackground"):
    view.UseColorPaletteForBackground = 0

structure = pv.Show(pv.OutputPort(reader, 0), view)
structure.DiffuseColor = [0.75, 0.75, 0.78]
los = pv.Show(pv.OutputPort(reader, 3), view)
los.DiffuseColor = los.AmbientColor = [0.3, 0.5, 0.9]
los.Opacity = 0.25

# the poses again, from each placement's targets, with the placement's own scanner
for pid, placement in campaign.placements.items():
    if placement.targets is None:
        continue
    (out / f"targets_{pid}.csv").write_text(placement.targets.to_csv())
    placement.scanner.save(out / f"scanner_{pid}.toml")
    table = pv.CSVReader(FileName=[str(out / f"targets_{pid}.csv")])
    pose = SLDVPose(Input=table, ScannerFile=str(out / f"scanner_{pid}.toml"), Method="ml")  # noqa: F821
    head = pv.Show(pose, view)
    head.DiffuseColor = head.AmbientColor = [0.1, 0.1, 0.1]
    head.LineWidth = 2.0
    T = pv.servermanager.Fetch(pose).GetFieldData().GetArray("T")
    if T is not None:  # rank 0 computes the pose (the campaign lives there)
        d = [T.GetValue(k) - placement.pose.translation[k] for k in range(3)]
        print(f"{pid}: SLDVPose T differs from the stored pose by {max(map(abs, d)):.3g} mm")

fusion = SLDVFusion(Input=pv.OutputPort(reader, 1))  # noqa: F821
arrows = pv.Glyph(Input=fusion, GlyphType="Arrow")
arrows.OrientationArray = ["POINTS", "ods_displacement"]
arrows.ScaleArray = ["POINTS", "ods_displacement"]
arrows.GlyphMode = "All Points"
fusion.UpdatePipeline(reader.TimestepValues[0] if hasattr(reader.TimestepValues, "__len__") else reader.TimestepValues)
vmax = max(abs(v) for v in fusion.PointData["magnitude"].GetRange()) or 1.0
arrows.ScaleFactor = 40.0 / vmax  # the largest arrow 40 mm long
glyphs = pv.Show(arrows, view)
pv.ColorBy(glyphs, ("POINTS", "magnitude"))
lut = pv.GetColorTransferFunction("magnitude")
lut.ApplyPreset("Jet", True)
lut.RescaleTransferFunction(0.0, vmax)

# frame the structure (the heads are metres away: their lines of sight lead to them)
bounds = pv.OutputPort(reader, 0).GetDataInformation().GetBounds()
center = [(bounds[2 * i] + bounds[2 * i + 1]) / 2 for i in range(3)]
size = max(bounds[2 * i + 1] - bounds[2 * i] for i in range(3))
view.CameraFocalPoint = center
view.CameraPosition = [center[0] + 1.2 * size, center[1] - 1.6 * size, center[2] + 1.4 * size]
view.CameraViewUp = [0.0, 0.0, 1.0]
view.CameraParallelProjection = 0
times = reader.TimestepValues
times = list(times) if hasattr(times, "__len__") else [times]
for k, t in enumerate(times):
    view.ViewTime = t
    path = out / f"sldv_line{k}_{t:g}Hz.png"
    pv.SaveScreenshot(str(path), view, ImageResolution=[1200, 800])
    print(path)
state = out / "sldv_campaign.pvsm"
pv.SaveState(str(state))
print(state)
