"""xvfb-run -a pvpython render_excavation.py OUT_DIR PNG : the excavated tunnel and the far field around it.

OUT_DIR is an ``insitu excavate`` output. The far field (farfield.vtu) and the particles of the last
stage (particles.pvd) are coloured by the magnitude of the displacement the excavation caused [m], on
one scale; the opening is left white.
"""
import json
import os
import sys

from paraview.simple import (ColorBy, GetActiveViewOrCreate, GetColorTransferFunction, GetScalarBar, OpenDataFile,
                             ResetCamera, SaveScreenshot, Show, Threshold)

out, png = sys.argv[1], sys.argv[2]
report = json.load(open(os.path.join(out, "report.json")))
conv = report["stages"][-1]["convergence"]
top = max(abs(v) for v in conv.values())
view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [900, 760]
view.Background = [1.0, 1.0, 1.0]
try:
    view.UseColorPaletteForBackground = 0
except AttributeError:
    pass
far = OpenDataFile(os.path.join(out, "farfield.vtu"))
rock = Threshold(Input=far)
rock.Scalars = ["POINTS", "excavated"]
try:
    rock.LowerThreshold, rock.UpperThreshold = -0.5, 0.5
except AttributeError:
    rock.ThresholdRange = [-0.5, 0.5]
shown_far = Show(rock, view)
ColorBy(shown_far, ("POINTS", "excavation_displacement", "Magnitude"))
particles = OpenDataFile(os.path.join(out, "particles.pvd"))
times = particles.TimestepValues
view.ViewTime = times[-1] if times else 0.0
shown = Show(particles, view)
shown.SetRepresentationType("Point Gaussian")
shown.ShaderPreset = "Plain circle"
shown.ScaleByArray = 1
shown.ScaleArrayComponent = ""
shown.SetScaleArray = ["POINTS", "radius"]
shown.GaussianRadius = 1.0
shown.ScaleTransferFunction.RescaleTransferFunction(0.0, 1.0)
shown.ScaleTransferFunction.Points = [0.0, 0.0, 0.5, 0.0, 1.0, 1.0, 0.5, 0.0]
ColorBy(shown, ("POINTS", "displacement", "Magnitude"))
for name, title in (("excavation_displacement", "excavation displacement [m]"), ("displacement", None)):
    lut = GetColorTransferFunction(name)
    lut.ApplyPreset("Viridis (matplotlib)", True)
    lut.RescaleTransferFunction(0.0, 1.1 * top)
    try:
        lut.AutomaticRescaleRangeMode = "Never"
    except AttributeError:
        pass
    if title:
        bar = GetScalarBar(lut, view)
        bar.Title = title
        bar.ComponentTitle = ""
        bar.TitleColor = [0.0, 0.0, 0.0]
        bar.LabelColor = [0.0, 0.0, 0.0]
shown_far.SetScalarBarVisibility(view, True)
ResetCamera(view)
reach = 3.0 * (report["outline"]["area"] / 3.14159) ** 0.5
cx, cy = report["outline"]["centroid"]
view.CameraFocalPoint = [cx, cy, 0.0]
view.CameraPosition = [cx, cy, 10.0 * reach]
view.CameraViewUp = [0.0, 1.0, 0.0]
view.CameraParallelProjection = 1
view.CameraParallelScale = reach
SaveScreenshot(png, view, ImageResolution=[900, 760])
sys.stdout.flush()
os._exit(0)
