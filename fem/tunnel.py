"""A built-in, parametrised 2D tunnel scene meshed with the gmsh Python API.

:func:`tunnel_mesh` writes a first-order triangle mesh (gmsh .msh 4.1, ASCII)
of a rectangular rock block under a horizontal ground surface holding a
circular or horseshoe tunnel, surrounded by a DEM zone (a ring about the
tunnel outline, or a given polygon). The tunnel interior is meshed too: the
scene is the virgin, pre-excavation state; the core is its own surface
``tunnel`` or, with ``core="dem"``, part of the DEM zone. The surfaces are conforming
(OpenCASCADE boolean fragments) and carry the physical groups of
:data:`PHYSICAL_GROUPS`. Units are SI: metres, x horizontal, y up.
"""
import contextlib
import math
from pathlib import Path

import gmsh
import numpy as np

from geometry import is_simple, points_in_domain

#: physical group name -> (dimension, tag) written to the .msh file
PHYSICAL_GROUPS = {
    "rock": (2, 1), "dem": (2, 2), "tunnel": (2, 3),
    "left": (1, 11), "right": (1, 12), "bottom": (1, 13), "top": (1, 14),
    "interface": (1, 15), "tunnel_boundary": (1, 16),
}

_SHAPES = ("circle", "horseshoe")
_CORES = ("continuum", "dem")

_MODEL = "insitu_tunnel"

#: the shortest length a tunnel scene may have [m]; gmsh's geometry tolerance is ~1e-8 of the block
MIN_LENGTH = 1e-4
#: the largest coordinate or length [m], beyond the Earth's radius: a unit slip
MAX_LENGTH = 1e7


def tunnel_mesh(path, *, width=60.0, height=60.0, depth=30.0, shape="circle", radius=3.0,
                wall_height=None, ring=2.0, dem_polygon=None, h_fine=None, h_coarse=None,
                surface_y=0.0, core="continuum"):
    """Write a 2D gmsh .msh (format 4.1, first order triangles) of a rock block with a tunnel and a DEM zone.

    The block is x in [-width/2, width/2], y in [surface_y - height, surface_y].
    The tunnel axis (centre of the circle, or of the horseshoe's arched roof)
    is at (0, surface_y - depth). Surfaces ``rock`` (block minus DEM zone),
    ``dem`` (DEM zone minus tunnel) and ``tunnel`` are meshed conformingly.

    Parameters
    ----------
    path : str or path-like
        Output file; must end in ``.msh``; its folder must exist.
    width, height : float
        Block width and height [m].
    depth : float
        Depth of the tunnel axis below the ground surface [m].
    shape : {"circle", "horseshoe"}
        Tunnel outline: a circle of ``radius``; or a semicircular arched roof of
        ``radius`` above the axis, vertical side walls of ``wall_height`` below
        the springline and a flat invert of width 2 ``radius``.
    radius : float
        Tunnel (roof) radius [m].
    wall_height : float, optional
        Horseshoe side wall height [m]; default ``radius``. Ignored for a circle.
    ring : float
        Thickness of the default DEM zone about the tunnel outline [m] (an
        annulus for a circle; for a horseshoe the outline offset outward by
        ``ring``: every point of the zone's outline is ``ring`` from the
        tunnel, so the bottom corners are quarter circles of that radius). Also the distance from the DEM
        zone's curves within which the mesh size stays ``h_fine``.
    dem_polygon : sequence of [x, y], optional
        DEM zone outline [m] (either orientation, simple polygon) replacing the
        ring. It must contain the tunnel strictly and lie strictly inside the block.
    h_fine : float, optional
        Mesh size in and near the DEM zone [m]; default min(ring/4, radius/8).
    h_coarse : float, optional
        Mesh size far from the DEM zone [m]; default max(width, height)/15
        (raised to ``h_fine`` if smaller).
    surface_y : float
        Height of the ground surface, the block's top edge [m].
    core : {"continuum", "dem"}
        ``continuum``: the tunnel core is its own surface ``tunnel`` and the DEM
        zone is the ring (or polygon) around it, with interfaces to ``rock``
        and ``tunnel``. ``dem``: the core belongs to the DEM zone (to be
        excavated there later); there is no ``tunnel`` surface, the tunnel
        outline is kept as the line group ``tunnel_boundary`` inside the zone
        and the zone's only interface is to ``rock`` -- whose edges may then
        be as coarse as the hand-over needs without spoiling the tunnel's shape.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        A parameter out of range (the message names it): non-positive sizes,
        unknown shape, a tunnel or DEM zone not strictly inside the block, a
        ``dem_polygon`` not simple or not containing the tunnel strictly.

    Notes
    -----
    The same arguments give a byte-identical file. If gmsh is already
    initialised by the caller, the mesh is built in a separate model that is
    removed afterwards, the caller's current model and the options touched here
    are restored, and gmsh is not finalised.
    """
    path = _check_path(path)
    p = _validated(width=width, height=height, depth=depth, shape=shape, radius=radius,
                   wall_height=wall_height, ring=ring, dem_polygon=dem_polygon, h_fine=h_fine,
                   h_coarse=h_coarse, surface_y=surface_y, core=core)
    with _gmsh_session(_options(p)):
        try:
            surfaces = _build_geometry(p)
            curves = _classify_curves(surfaces, p)
            if p["core"] == "dem":
                surfaces["dem"] = sorted(surfaces["dem"] + surfaces.pop("tunnel"))
            _add_physical_groups(surfaces, curves)
            zone_curves = curves["interface"] + (curves["tunnel_boundary"] if p["core"] == "continuum" else [])
            _set_size_field(surfaces["dem"], zone_curves, p)
            gmsh.model.mesh.generate(2)
        except ValueError:
            raise
        except Exception as e:            # gmsh raises bare Exceptions; a geometry it cannot build is bad input
            raise ValueError(f"gmsh could not build this tunnel geometry ({e})") from None
        gmsh.write(str(path))
    return path


def tunnel_outline(table, spacing=None):
    """The tunnel opening of a :func:`tunnel_mesh` parameter set as a polygon (arcs as fine polylines).

    Parameters
    ----------
    table : dict
        :func:`tunnel_mesh`'s keyword arguments (the scene's ``[farfield.tunnel]``);
        those left out take its defaults. Only the tunnel's own (``shape``,
        ``radius``, ``wall_height``, ``depth``, ``surface_y``) shape the outline.
    spacing : float, optional
        Largest chord of an arc [m]; default ``radius / 64``.

    Returns
    -------
    (m, 2) ndarray
        Vertices [m], counter-clockwise, the last not repeating the first.
    """
    import inspect

    defaults = {k: v.default for k, v in inspect.signature(tunnel_mesh).parameters.items() if k != "path"}
    p = _validated(**{**defaults, **table})
    r, yc = p["radius"], p["yc"]
    h = r / 64.0 if spacing is None else float(spacing)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"spacing: expected a positive length in metres, got {spacing!r}")

    def arc(a0, a1, closed):
        k = max(2, int(math.ceil(abs(a1 - a0) * r / h)))
        t = np.linspace(a0, a1, k + (0 if closed else 1), endpoint=not closed)
        return np.column_stack([r * np.cos(t), yc + r * np.sin(t)])

    if p["shape"] == "circle":
        return arc(0.0, 2.0 * math.pi, closed=True)
    w = p["wall_height"]
    return np.vstack([arc(0.0, math.pi, closed=False), [[-r, yc - w], [r, yc - w]]])


# --------------------------------------------------------------------------- validation

def _check_path(path):
    """The output path as a Path, ``.msh`` in an existing folder."""
    path = Path(path)
    if path.suffix.lower() != ".msh":
        raise ValueError(f"path must end in .msh (gmsh picks the format from the suffix), got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"path: folder {str(path.parent)!r} does not exist")
    return path


def _finite(name, value):
    """``value`` as a finite float, or ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number [m], got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number [m], got {value!r}")
    if abs(v) > MAX_LENGTH:
        raise ValueError(f"{name} must lie within +-{MAX_LENGTH:g} m (a unit slip?), got {value!r}")
    return v


def _positive(name, value):
    """``value`` as a positive finite float, or ValueError naming ``name``."""
    v = _finite(name, value)
    if v < MIN_LENGTH:
        raise ValueError(f"{name} must be at least {MIN_LENGTH:g} m, got {value!r}")
    return v


def _validated(*, width, height, depth, shape, radius, wall_height, ring, dem_polygon, h_fine,
               h_coarse, surface_y, core):
    """The checked parameters as a dict of floats (and the polygon as an (n, 2) array or None)."""
    if shape not in _SHAPES:
        raise ValueError(f"shape must be one of {_SHAPES}, got {shape!r}")
    if core not in _CORES:
        raise ValueError(f"core must be one of {_CORES}, got {core!r}")
    p = {"shape": shape, "core": core, "width": _positive("width", width), "height": _positive("height", height),
         "depth": _finite("depth", depth), "radius": _positive("radius", radius),
         "ring": _positive("ring", ring), "surface_y": _finite("surface_y", surface_y)}
    p["wall_height"] = (_positive("wall_height", p["radius"] if wall_height is None else wall_height)
                        if shape == "horseshoe" else 0.0)
    p["yc"] = p["surface_y"] - p["depth"]
    p["h_fine"], p["h_coarse"] = _mesh_sizes(p, h_fine, h_coarse)
    if dem_polygon is None:
        p["polygon"] = None
        _check_ring_in_block(p)
    else:
        p["polygon"] = _checked_polygon(dem_polygon, p)
    _check_mesh_size(p)
    return p


#: triangles beyond which the built-in scene is refused before gmsh meshes it: the P2 model's
#: direct solve grows faster than its size (30 000 triangles, 120 000 unknowns: 8 s here), and a
#: far field around a DEM zone needs far fewer (the shipped tunnel has 734)
MAX_TRIANGLES = 50_000


def estimate_triangles(p):
    """Triangles gmsh will make for validated parameters ``p``: fine band plus coarse block.

    The fine size holds over the DEM zone's bounding box grown by ``ring``
    (clipped to the block), the coarse size elsewhere; an equilateral
    triangle of edge h covers sqrt(3)/4 h^2, and gmsh's meshes hold about 1.5
    times that count (measured 1.4-1.9 on the shipped and test scenes).
    """
    x0, x1, y0, y1 = _block_box(p)
    if p["polygon"] is not None:
        (zx0, zy0), (zx1, zy1) = p["polygon"].min(axis=0), p["polygon"].max(axis=0)
    else:
        below = p["radius"] if p["shape"] == "circle" else p["wall_height"]
        zx0, zx1 = -(p["radius"] + p["ring"]), p["radius"] + p["ring"]
        zy0, zy1 = p["yc"] - below - p["ring"], p["yc"] + p["radius"] + p["ring"]
    t = p["ring"]
    fine = (max(0.0, min(x1, zx1 + t) - max(x0, zx0 - t)) * max(0.0, min(y1, zy1 + t) - max(y0, zy0 - t)))
    block = (x1 - x0) * (y1 - y0)
    cell = math.sqrt(3.0) / 4.0
    return 1.5 * (fine / (cell * p["h_fine"] ** 2) + max(block - fine, 0.0) / (cell * p["h_coarse"] ** 2))


def _check_mesh_size(p):
    """ValueError naming h_fine / h_coarse if the mesh would exceed :data:`MAX_TRIANGLES`."""
    n = estimate_triangles(p)
    if n > MAX_TRIANGLES:
        raise ValueError(f"h_fine = {p['h_fine']:g} m and h_coarse = {p['h_coarse']:g} m in a block of "
                         f"{p['width']:g} m x {p['height']:g} m give about {n:.3g} triangles, more than the "
                         f"{MAX_TRIANGLES:,} a far-field model here may have: raise h_fine or h_coarse, or "
                         f"shrink the block")


def _mesh_sizes(p, h_fine, h_coarse):
    """(h_fine, h_coarse) [m], defaults filled in, h_fine <= h_coarse."""
    fine = min(p["ring"] / 4.0, p["radius"] / 8.0) if h_fine is None else _positive("h_fine", h_fine)
    if h_coarse is None:
        return fine, max(max(p["width"], p["height"]) / 15.0, fine)
    coarse = _positive("h_coarse", h_coarse)
    if fine > coarse:
        raise ValueError(f"h_fine ({fine:g} m) must not exceed h_coarse ({coarse:g} m)")
    return fine, coarse


def _block_box(p):
    """(xmin, xmax, ymin, ymax) of the block [m]."""
    w = p["width"] / 2.0
    return -w, w, p["surface_y"] - p["height"], p["surface_y"]


def _check_ring_in_block(p):
    """ValueError unless the tunnel plus its DEM ring lies strictly inside the block."""
    r, t, yc = p["radius"], p["ring"], p["yc"]
    x0, x1, y0, y1 = _block_box(p)
    top, bottom = yc + r + t, yc - (r if p["shape"] == "circle" else p["wall_height"]) - t
    where = (f"(radius={r:g} m, ring={t:g} m, depth={p['depth']:g} m, "
             f"width={p['width']:g} m, height={p['height']:g} m)")
    if top >= y1:
        raise ValueError(f"tunnel + DEM ring reaches y = {top:g} m, not below the ground surface "
                         f"surface_y = {y1:g} m: need depth > radius + ring {where}")
    if bottom <= y0:
        raise ValueError(f"tunnel + DEM ring reaches y = {bottom:g} m, not above the block bottom "
                         f"y = {y0:g} m: reduce depth, radius, wall_height or ring, or raise height {where}")
    if r + t >= x1:
        raise ValueError(f"tunnel + DEM ring reaches x = +-{r + t:g} m, not inside the block sides "
                         f"x = +-{x1:g} m: need radius + ring < width/2 {where}")


def _checked_polygon(dem_polygon, p):
    """``dem_polygon`` as an (n, 2) array, checked simple, inside the block, around the tunnel."""
    try:
        poly = np.array(dem_polygon, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("dem_polygon must be a sequence of [x, y] vertices [m]") from None
    if poly.ndim != 2 or poly.shape[1] != 2 or not np.all(np.isfinite(poly)):
        raise ValueError(f"dem_polygon must be a sequence of finite [x, y] vertices [m], "
                         f"got an array of shape {poly.shape}")
    if len(poly) > 3 and np.array_equal(poly[0], poly[-1]):
        poly = poly[:-1]   # a closed list: drop the repeated first vertex
    if len(poly) < 3:
        raise ValueError(f"dem_polygon needs at least 3 distinct vertices, got {len(poly)}")
    edges = np.roll(poly, -1, axis=0) - poly
    if np.any(np.hypot(edges[:, 0], edges[:, 1]) == 0.0):
        raise ValueError("dem_polygon has repeated consecutive vertices (a zero-length edge)")
    if not is_simple(poly):
        raise ValueError("dem_polygon must be a simple polygon (no self-intersections, non-zero area)")
    x0, x1, y0, y1 = _block_box(p)
    inside = (poly[:, 0] > x0) & (poly[:, 0] < x1) & (poly[:, 1] > y0) & (poly[:, 1] < y1)
    if not np.all(inside):
        bad = poly[~inside][0]
        raise ValueError(f"dem_polygon must lie strictly inside the block x in [{x0:g}, {x1:g}] m, "
                         f"y in [{y0:g}, {y1:g}] m; vertex ({bad[0]:g}, {bad[1]:g}) does not")
    _check_polygon_holds_tunnel(poly, p)
    return poly


def _tunnel_distance(pt, p):
    """Distance [m] from a point to the closed tunnel region (0 inside)."""
    x, y = pt[0], pt[1] - p["yc"]
    r = p["radius"]
    if p["shape"] == "circle":
        return max(0.0, math.hypot(x, y) - r)
    # horseshoe = upper half disc  U  rectangle [-r, r] x [-wall_height, 0] (both convex; union convex)
    half = max(0.0, math.hypot(x, y) - r) if y >= 0.0 else math.hypot(max(abs(x) - r, 0.0), y)
    dx = max(abs(x) - r, 0.0)
    dy = max(y, -p["wall_height"] - y, 0.0)
    return min(half, math.hypot(dx, dy))


def _segment_tunnel_distance(a, b, p):
    """Distance [m] from segment ab to the tunnel region (convex: golden-section search on ab)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    lo, hi = 0.0, 1.0
    for _ in range(80):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if _tunnel_distance(a + m1 * (b - a), p) <= _tunnel_distance(a + m2 * (b - a), p):
            hi = m2
        else:
            lo = m1
    ends = (_tunnel_distance(a, p), _tunnel_distance(b, p))
    return min(_tunnel_distance(a + 0.5 * (lo + hi) * (b - a), p), *ends)


def _check_polygon_holds_tunnel(poly, p):
    """ValueError unless the polygon contains the tunnel region strictly."""
    if not points_in_domain([[0.0, p["yc"]]], [poly])[0]:
        raise ValueError(f"dem_polygon must contain the tunnel strictly; the tunnel axis "
                         f"(0, {p['yc']:g}) m is outside it")
    n = len(poly)
    gap = min(_segment_tunnel_distance(poly[i], poly[(i + 1) % n], p) for i in range(n))
    if gap <= 1e-9 * p["radius"]:
        raise ValueError("dem_polygon must contain the tunnel strictly; an edge of dem_polygon "
                         "touches or crosses the tunnel outline")


# --------------------------------------------------------------------------- gmsh

def _options(p):
    """The gmsh options set for the run (and restored for a caller who had gmsh initialised)."""
    return {
        "General.Terminal": 0, "General.NumThreads": 1, "Mesh.MaxNumThreads2D": 1,
        "Mesh.Algorithm": 6, "Mesh.ElementOrder": 1, "Mesh.RecombineAll": 0,
        "Mesh.MeshSizeExtendFromBoundary": 0, "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0, "Mesh.MeshSizeFactor": 1.0,
        "Mesh.MeshSizeMin": 0.0, "Mesh.MeshSizeMax": p["h_coarse"],
        "Mesh.MshFileVersion": 4.1, "Mesh.Binary": 0, "Mesh.SaveAll": 0, "Mesh.SaveParametric": 0,
    }


@contextlib.contextmanager
def _gmsh_session(options):
    """A fresh gmsh model with ``options`` set; gmsh finalised only if initialised here."""
    owner = not gmsh.isInitialized()
    if owner:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    previous_model = None if owner else gmsh.model.getCurrent()
    saved, added = {}, False
    try:
        for name, value in options.items():
            saved[name] = gmsh.option.getNumber(name)
            gmsh.option.setNumber(name, value)
        gmsh.model.add(_MODEL)
        added = True
        yield
    finally:
        if owner:
            gmsh.finalize()
        else:
            _restore(previous_model, saved, added)


def _restore(previous_model, saved, added):
    """Drop this module's model (if ``added``), make ``previous_model`` current, reset ``saved`` options."""
    if added and gmsh.model.getCurrent() == _MODEL:   # nothing here switches models: it is ours
        gmsh.model.remove()
    with contextlib.suppress(Exception):
        gmsh.model.setCurrent(previous_model)
    for name, value in saved.items():
        gmsh.option.setNumber(name, value)


def _outline_surface(vertices, centres):
    """An OCC plane surface bounded by a closed outline.

    Parameters
    ----------
    vertices : (n, 2) float
        Outline corners [m], in order.
    centres : sequence of (2,) float or None
        ``centres[i]``: the edge from vertex i to i+1 is a circular arc about it
        (shorter than a half circle), or, for None, a straight line.
    """
    occ = gmsh.model.occ
    pts = [occ.addPoint(x, y, 0.0) for x, y in vertices]
    n = len(pts)
    curves, helpers = [], []
    for i in range(n):
        if centres[i] is None:
            curves.append(occ.addLine(pts[i], pts[(i + 1) % n]))
        else:
            c = occ.addPoint(centres[i][0], centres[i][1], 0.0)
            curves.append(occ.addCircleArc(pts[i], c, pts[(i + 1) % n]))
            helpers.append((0, c))
    if helpers:
        occ.remove(helpers)
    return occ.addPlaneSurface([occ.addCurveLoop(curves)])


def _horseshoe(r, wall, yc, offset=0.0):
    """Vertices and arc centres of a horseshoe (roof radius r about (0, yc), walls down to yc - wall),
    or of its outward offset by ``offset``: the same shape grown by that distance everywhere, so the
    invert's corners become quarter circles of radius ``offset``."""
    t = float(offset)
    axis = (0.0, yc)
    if t == 0.0:
        v = [(r, yc), (0.0, yc + r), (-r, yc), (-r, yc - wall), (r, yc - wall)]
        return v, (axis, axis, None, None, None)
    v = [(r + t, yc), (0.0, yc + r + t), (-r - t, yc), (-r - t, yc - wall), (-r, yc - wall - t),
         (r, yc - wall - t), (r + t, yc - wall)]
    return v, (axis, axis, None, (-r, yc - wall), None, (r, yc - wall), None)


def _tunnel_and_zone(p):
    """OCC surfaces (tunnel, DEM zone outer outline), both before fragmenting."""
    occ, r, t, yc = gmsh.model.occ, p["radius"], p["ring"], p["yc"]
    if p["shape"] == "circle":
        tunnel = occ.addDisk(0.0, yc, 0.0, r, r)
        zone = occ.addDisk(0.0, yc, 0.0, r + t, r + t) if p["polygon"] is None else None
    else:
        tunnel = _outline_surface(*_horseshoe(r, p["wall_height"], yc))
        zone = _outline_surface(*_horseshoe(r, p["wall_height"], yc, t)) if p["polygon"] is None else None
    if zone is None:
        zone = _outline_surface(p["polygon"], [None] * len(p["polygon"]))
    return tunnel, zone


def _build_geometry(p):
    """Block, DEM zone and tunnel, fragmented; returns {"rock", "dem", "tunnel": [surface tags]}."""
    occ = gmsh.model.occ
    x0, _, y0, _ = _block_box(p)
    block = occ.addRectangle(x0, y0, 0.0, p["width"], p["height"])
    tunnel, zone = _tunnel_and_zone(p)
    _, pieces = occ.fragment([(2, block)], [(2, zone), (2, tunnel)])
    occ.synchronize()
    in_block, in_zone, in_tunnel = ({tag for _, tag in m} for m in pieces)
    surfaces = {"tunnel": sorted(in_tunnel), "dem": sorted(in_zone - in_tunnel),
                "rock": sorted(in_block - in_zone)}
    for name, tags in surfaces.items():
        if len(tags) != 1:
            raise RuntimeError(f"gmsh fragment gave {len(tags)} {name} surfaces, expected 1")
    return surfaces


def _curves_of(surface_tags):
    """Set of curve tags bounding the surfaces."""
    return {abs(t) for _, t in gmsh.model.getBoundary([(2, s) for s in surface_tags],
                                                      combined=False, oriented=False)}


def _classify_curves(surfaces, p):
    """{"left", "right", "bottom", "top", "interface", "tunnel_boundary": [curve tags]}."""
    rock, dem, tunnel = (_curves_of(surfaces[k]) for k in ("rock", "dem", "tunnel"))
    curves = {"interface": sorted(rock & dem), "tunnel_boundary": sorted(dem & tunnel)}
    x0, x1, y0, y1 = _block_box(p)
    tol = 1e-9 * max(p["width"], p["height"])
    sides = {"left": (0, x0), "right": (0, x1), "bottom": (1, y0), "top": (1, y1)}
    for name, (axis, value) in sides.items():
        curves[name] = sorted(c for c in rock - dem
                              if all(abs(_point_xy(v)[axis] - value) <= tol for v in _ends(c)))
    for name, tags in curves.items():
        if not tags:
            raise RuntimeError(f"no {name} curve found in the fragmented geometry")
    return curves


def _ends(curve):
    """Point tags at the ends of a curve."""
    return [t for _, t in gmsh.model.getBoundary([(1, curve)], combined=False, oriented=False)]


def _point_xy(point):
    """(x, y) of a geometry point [m]."""
    return gmsh.model.getValue(0, point, [])[:2]


def _add_physical_groups(surfaces, curves):
    """Named physical groups of :data:`PHYSICAL_GROUPS` (those the scene has)."""
    for name, (dim, tag) in PHYSICAL_GROUPS.items():
        if dim == 2 and name not in surfaces:
            continue
        entities = surfaces[name] if dim == 2 else curves[name]
        gmsh.model.addPhysicalGroup(dim, entities, tag)
        gmsh.model.setPhysicalName(dim, tag, name)


def _set_size_field(dem_surfaces, zone_curves, p):
    """Background size: h_fine in the DEM zone and within ``ring`` of its curves, h_coarse far off."""
    field = gmsh.model.mesh.field
    longest = max(gmsh.model.occ.getMass(1, c) for c in zone_curves)
    dist = field.add("Distance")
    field.setNumbers(dist, "CurvesList", zone_curves)
    field.setNumber(dist, "Sampling", max(20, math.ceil(2.0 * longest / p["h_fine"]) + 1))
    d_min = p["ring"]
    d_max = max(max(p["width"], p["height"]) / 3.0, 2.0 * d_min)
    thr = field.add("Threshold")
    for name, value in (("InField", dist), ("SizeMin", p["h_fine"]), ("SizeMax", p["h_coarse"]),
                        ("DistMin", d_min), ("DistMax", d_max)):
        field.setNumber(thr, name, value)
    inside = field.add("Constant")
    field.setNumbers(inside, "SurfacesList", dem_surfaces)
    field.setNumber(inside, "VIn", p["h_fine"])
    field.setNumber(inside, "VOut", p["h_coarse"])
    field.setNumber(inside, "IncludeBoundary", 1)
    smallest = field.add("Min")
    field.setNumbers(smallest, "FieldsList", [thr, inside])
    field.setAsBackgroundMesh(smallest)
