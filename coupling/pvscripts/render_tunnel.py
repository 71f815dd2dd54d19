"""xvfb-run -a pvpython render_tunnel.py OUT_DIR PNG : the final averaged syy with the interface nodes."""
import os
import sys

from paraview.simple import (ColorBy, GetActiveViewOrCreate, GetColorTransferFunction, GetScalarBar,
                             Glyph, OpenDataFile, ResetCamera, SaveScreenshot, Show)

out, png = sys.argv[1], sys.argv[2]
view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [900, 760]
view.Background = [1.0, 1.0, 1.0]
try:
    view.UseColorPaletteForBackground = 0
except AttributeError:
    pass
particles = OpenDataFile(os.path.join(out, "particles.pvd"))
times = particles.TimestepValues
view.ViewTime = times[-1] if times else 0.0
discs = Glyph(Input=particles, GlyphType="Sphere")
discs.ScaleArray = ["POINTS", "radius"]
discs.ScaleFactor = 2.0
discs.GlyphMode = "All Points"
shown = Show(discs, view)
ColorBy(shown, ("POINTS", "averaged_stress", "YY"))
lut = GetColorTransferFunction("averaged_stress")
lut.ApplyPreset("Cool to Warm", True)
bar = GetScalarBar(lut, view)
bar.Title = "averaged syy [Pa]"
bar.ComponentTitle = ""
bar.TitleColor = [0.0, 0.0, 0.0]
bar.LabelColor = [0.0, 0.0, 0.0]
shown.SetScalarBarVisibility(view, True)
iface = OpenDataFile(os.path.join(out, "interface.vtp"))
line = Show(iface, view)
line.DiffuseColor = [0.0, 0.0, 0.0]
line.AmbientColor = [0.0, 0.0, 0.0]
line.LineWidth = 3.0
line.PointSize = 9.0
line.RenderPointsAsSpheres = 1
ColorBy(line, None)
ResetCamera(view)
view.CameraPosition = [view.CameraFocalPoint[0], view.CameraFocalPoint[1], 40.0]
view.CameraViewUp = [0.0, 1.0, 0.0]
ResetCamera(view)
SaveScreenshot(png, view, ImageResolution=[900, 760])
sys.stdout.flush()
os._exit(0)
