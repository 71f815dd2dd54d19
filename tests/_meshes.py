"""gmsh models written by the tests, as a user of insitu would bring them."""
import gmsh


def _start():
    gmsh.initialize(interruptible=False)   # keep Python's Ctrl-C handler (gmsh would set SIG_DFL)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("test")


def _generate(path, order=1):
    """Mesh the model (first or second order) and write it to ``path``."""
    gmsh.model.mesh.generate(2)
    if order == 2:
        gmsh.model.mesh.setOrder(2)
    gmsh.write(str(path))


def _graded(curves, h_min, h_max, d_min, d_max):
    f = gmsh.model.mesh.field
    d = f.add("Distance")
    f.setNumbers(d, "CurvesList", curves)
    f.setNumber(d, "Sampling", 200)
    th = f.add("Threshold")
    f.setNumber(th, "InField", d)
    f.setNumber(th, "SizeMin", h_min)
    f.setNumber(th, "SizeMax", h_max)
    f.setNumber(th, "DistMin", d_min)
    f.setNumber(th, "DistMax", d_max)
    f.setAsBackgroundMesh(th)
    for k in ("Mesh.MeshSizeExtendFromBoundary", "Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature"):
        gmsh.option.setNumber(k, 0)


def quarter_plate_with_hole(path, a=1.0, size=20.0, h_min=0.1, h_max=2.5):
    """[0, size]^2 minus the disc of radius ``a`` at the origin; lines x0, y0, right, top, hole."""
    _start()
    try:
        occ = gmsh.model.occ
        plate = occ.addRectangle(0, 0, 0, size, size)
        disc = occ.addDisk(0, 0, 0, a, a)
        out, _ = occ.cut([(2, plate)], [(2, disc)])
        occ.synchronize()
        surf = out[0][1]
        groups = {"x0": [], "y0": [], "right": [], "top": [], "hole": []}
        for dim, c in gmsh.model.getBoundary(out, oriented=False):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, c)
            tol = 1e-6 * size
            if x1 < tol:
                groups["x0"].append(c)
            elif y1 < tol:
                groups["y0"].append(c)
            elif x0 > size - tol:
                groups["right"].append(c)
            elif y0 > size - tol:
                groups["top"].append(c)
            else:
                groups["hole"].append(c)
        for name, cs in groups.items():
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, cs), name)
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [surf]), "rock")
        _graded(groups["hole"], h_min, h_max, 0.5 * a, 0.5 * size)
        _generate(path)
    finally:
        gmsh.finalize()
    return path


def sloping_model_with_opening(path, order=2, h_min=0.25, h_max=3.0):
    """A user's own model: ground sloping from y = 0 (x = -20) to y = 4 (x = 20), bottom y = -30;
    a circular opening (no elements) of radius 2 at (0, -12); the DEM zone a 10 m square around it.

    Surfaces ``ground`` and ``dem``; lines ``left``, ``right``, ``bottom``, ``surface``, ``opening``.
    """
    _start()
    try:
        occ = gmsh.model.occ
        pts = [occ.addPoint(*p, 0) for p in [(-20, -30), (20, -30), (20, 4), (-20, 0)]]
        lines = [occ.addLine(pts[k], pts[(k + 1) % 4]) for k in range(4)]
        block = occ.addPlaneSurface([occ.addCurveLoop(lines)])
        zone = occ.addRectangle(-5, -17, 0, 10, 10)
        opening = occ.addDisk(0, -12, 0, 2, 2)
        occ.cut([(2, zone)], [(2, opening)], removeTool=False, removeObject=True)
        occ.cut([(2, block)], [(2, opening)], removeTool=True, removeObject=True)
        occ.removeAllDuplicates()
        occ.synchronize()
        ground, dem = None, None
        for _, s in gmsh.model.getEntities(2):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(2, s)
            if x1 - x0 < 11:
                dem = s
            else:
                ground = s
        # the block minus zone: fragment makes them conforming
        occ.fragment([(2, ground)], [(2, dem)])
        occ.synchronize()
        surfaces = gmsh.model.getEntities(2)
        by_size = sorted(surfaces, key=lambda e: gmsh.model.occ.getMass(*e))
        dem, ground = by_size[0][1], by_size[-1][1]
        groups = {"left": [], "right": [], "bottom": [], "surface": [], "opening": []}
        for _, c in gmsh.model.getEntities(1):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, c)
            if x1 < -20 + 1e-6:
                groups["left"].append(c)
            elif x0 > 20 - 1e-6:
                groups["right"].append(c)
            elif y1 < -30 + 1e-6:
                groups["bottom"].append(c)
            elif y0 > -1e-6 and x1 - x0 > 30:
                groups["surface"].append(c)
            elif abs(0.5 * (x0 + x1)) < 1e-6 and abs(0.5 * (y0 + y1) + 12) < 1e-6 and x1 - x0 < 4.1:
                groups["opening"].append(c)
        for name, cs in groups.items():
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, cs), name)
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [ground]), "ground")
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [dem]), "dem")
        zone_curves = [c for _, c in gmsh.model.getBoundary([(2, dem)], oriented=False)]
        _graded(zone_curves, h_min, h_max, 1.0, 15.0)
        _generate(path, order)
    finally:
        gmsh.finalize()
    return path


def disc_zone(path, order=2, radius=1.0, h_zone=0.5, size=8.0, h_rock=1.5):
    """A rock block [-size/2, size/2]^2 holding the DEM disc of ``radius`` at the origin, its circle
    meshed with edges about ``h_zone`` long (coarse: a 1 m circle in 13 edges at 0.5), first or second
    order. Surfaces ``rock`` and ``dem``; lines ``left``, ``right``, ``bottom``, ``top``."""
    _start()
    try:
        occ = gmsh.model.occ
        block = occ.addRectangle(-0.5 * size, -0.5 * size, 0, size, size)
        disc = occ.addDisk(0, 0, 0, radius, radius)
        out, _ = occ.fragment([(2, block)], [(2, disc)])
        occ.synchronize()
        areas = {s: occ.getMass(2, s) for _, s in out}
        dem = min(areas, key=areas.get)
        rock = [s for s in areas if s != dem]
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [dem]), "dem")
        gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, rock), "rock")
        tol = 1e-6 * size
        sides = {"left": [], "right": [], "bottom": [], "top": []}
        for _, c in gmsh.model.getEntities(1):
            x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, c)
            for name, hit in (("left", x1 < -0.5 * size + tol), ("right", x0 > 0.5 * size - tol),
                              ("bottom", y1 < -0.5 * size + tol), ("top", y0 > 0.5 * size - tol)):
                if hit:
                    sides[name].append(c)
        for name, cs in sides.items():
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, cs), name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h_rock)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * h_zone)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        for dim, tag in gmsh.model.getBoundary([(2, dem)], combined=False, recursive=True):
            if dim == 0:
                gmsh.model.mesh.setSize([(0, tag)], h_zone)
        circle = [c for d, c in gmsh.model.getBoundary([(2, dem)], combined=False)]
        n = max(int(round(2 * 3.141592653589793 * radius / h_zone)), 3)
        for c in circle:
            gmsh.model.mesh.setTransfiniteCurve(abs(c), n + 1)
        _generate(path, order)
    finally:
        gmsh.finalize()
    return path
