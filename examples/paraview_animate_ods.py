"""pvbatch: the fused ODS of a campaign animated over one cycle, to PNG frames, with ParaView's own filters.

The SLDVCampaignReader's points carry ``ods_displacement`` = Re(v exp(i phase))
for its ``Phase`` property; ParaView's Point Dataset Interpolator carries it onto
the structure's surface and Warp By Vector moves the surface by it. Stepping the
phase over 0..360 degrees plays the ODS with its true phase relations (a real
mode-shape animation, Animate Modes, would scale one real vector by cos).
Writes ods_frame_00.png ... ods_frame_11.png into the current folder and prints
their paths.

Without a campaign argument it first simulates one (the ``sldv demo`` campaign).

Run: PYTHONPATH=plugin/sldv_paraview/compat:. xvfb-run -a -s "-screen 0 1920x1080x24" \
         pvbatch examples/paraview_animate_ods.py [CAMPAIGN.sldv]
"""

import sys
from pathlib import Path

from paraview import simple as pv

HERE = Path(__file__).resolve().parent
pv.LoadPlugin(str(HERE.parent / "plugin" / "sldv_paraview" / "plugins" / "SLDVPlugin.py"), ns=globals())

N_FRAMES = 12
out = Path.cwd()
if len(sys.argv) > 1:
    campaign_path = Path(sys.argv[1]).resolve()
else:
    from sldv_core.demo import run_demo

    campaign_path = run_demo(out / "sldv-demo", picture=False)["campaign_path"]

reader = SLDVCampaignReader(FileName=str(campaign_path))  # noqa: F821  (made by LoadPlugin)
points, structure = pv.OutputPort(reader, 1), pv.OutputPort(reader, 0)
on_surface = pv.PointDatasetInterpolator(Input=points, Source=structure)
on_surface.Kernel = "VoronoiKernel"  # each surface point takes its nearest measurement point's vector
on_surface.NullPointsStrategy = "Closest Point"
warp = pv.WarpByVector(Input=on_surface)
warp.Vectors = ["POINTS", "ods_displacement"]
reader.UpdatePipeline()
vmax = points.GetDataInformation().GetPointDataInformation().GetArrayInformation("magnitude").GetComponentRange(0)[1]
bounds = structure.GetDataInformation().GetBounds()
size = max(bounds[2 * i + 1] - bounds[2 * i] for i in range(3))
warp.ScaleFactor = 0.08 * size / (vmax or 1.0)  # the largest excursion 8 % of the structure

view = pv.CreateView("RenderView")
view.ViewSize = [1000, 700]
view.OrientationAxesVisibility = 0
view.Background = [1.0, 1.0, 1.0]
if hasattr(view, "UseColorPaletteForBackground"):
    view.UseColorPaletteForBackground = 0
rest = pv.Show(structure, view)
rest.Representation = "Wireframe"
rest.DiffuseColor = rest.AmbientColor = [0.6, 0.6, 0.6]
moving = pv.Show(warp, view)
pv.ColorBy(moving, ("POINTS", "ods_displacement", "Magnitude"))
lut = pv.GetColorTransferFunction("ods_displacement")
lut.ApplyPreset("Cool to Warm", True)
lut.RescaleTransferFunction(0.0, vmax)
center = [(bounds[2 * i] + bounds[2 * i + 1]) / 2 for i in range(3)]
view.CameraFocalPoint = center
view.CameraPosition = [center[0] + 1.0 * size, center[1] - 1.4 * size, center[2] + 0.9 * size]
view.CameraViewUp = [0.0, 0.0, 1.0]

for k in range(N_FRAMES):
    reader.Phase = 360.0 * k / N_FRAMES
    path = out / f"ods_frame_{k:02d}.png"
    pv.SaveScreenshot(str(path), view, ImageResolution=[1000, 700])
    print(path)
