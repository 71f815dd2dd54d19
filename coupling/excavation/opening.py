"""The opening of an excavation: its outline, its wall and the points where convergence is measured.

The outline is the scene's ``[excavation] outline``: ``"tunnel"`` (the
``[farfield.tunnel]`` opening, :func:`fem.tunnel_outline`, when its core is
part of the DEM zone) or a polygon. It must lie inside the DEM zone with room
for a ring of particles around it. The zone is packed whole (the outline does
not cut the packing): the core is the particles whose centres lie in the
opening, so the wall is the surface of the discs just outside the outline,
about a mean radius beyond it (:func:`wall_geometry` measures it: the wall's
effective radius).

Convergence is measured at four wall points: where the vertical and the
horizontal line through the outline's centroid cross it (crown, invert, left,
right), along the wall's inward normal there.
"""
from dataclasses import dataclass

import numpy as np

from fem import tunnel_outline
from geometry import boundary_distance, points_in_domain, polygon_area, prepare_loops

from ..scene.schema import SceneError

#: the clearance the opening needs from the zone's boundary, in mean radii (a ring of discs about it)
CLEARANCE = 4.0
#: the probes' names, in report order
PROBES = ("crown", "invert", "left", "right")


def opening_of(scene):
    """The scene's opening as a counter-clockwise polygon [m], or None and why there is none.

    Returns
    -------
    polygon : (m, 2) ndarray or None
    why : str
        Empty when there is an opening; otherwise what the scene lacks.

    Raises
    ------
    SceneError
        Naming ``excavation.outline``: a polygon that is not simple.
    """
    outline = scene["excavation"]["outline"]
    if not isinstance(outline, str):
        try:
            return prepare_loops([outline])[0], ""
        except ValueError as e:
            raise SceneError(f"excavation.outline: {str(e).replace('loops[0]: ', '')}") from None
    table = scene["farfield"]["tunnel"]
    if table is None:
        return None, ("excavation.outline: \"tunnel\" needs a [farfield.tunnel]; the scene has none "
                      "(give the opening as a polygon [[x, y], ...])")
    if table.get("core", "continuum") != "dem":
        return None, ("excavation.outline: \"tunnel\" is excavated in the DEM zone, but the tunnel's core is a "
                      "continuum surface here (set farfield.tunnel.core = \"dem\")")
    r0 = scene["particles"]["mean_radius"]
    try:
        return tunnel_outline(table, spacing=min(float(table.get("radius", 3.0)) / 64.0, 0.5 * r0)), ""
    except (TypeError, ValueError) as e:
        raise SceneError(f"farfield.tunnel: {e}") from None


def check_opening(opening, loops, mean_radius):
    """Refuse an opening that is not inside the zone with a ring of particles about it.

    Raises
    ------
    SceneError
        Naming ``excavation.outline``.
    """
    pts = _densified(opening, mean_radius)
    inside = points_in_domain(pts, loops)
    if not np.all(inside):
        p = pts[np.flatnonzero(~inside)[0]]
        raise SceneError(f"excavation.outline: the opening leaves the DEM zone (at ({p[0]:.6g}, {p[1]:.6g}) m); "
                         "it must lie inside it")
    gap = boundary_distance(pts, loops)
    need = CLEARANCE * mean_radius
    if gap.min() < need:
        p = pts[int(np.argmin(gap))]
        raise SceneError(f"excavation.outline: the opening comes within {gap.min():.4g} m of the DEM zone's "
                         f"boundary (at ({p[0]:.6g}, {p[1]:.6g}) m); at least {need:.4g} m "
                         f"({CLEARANCE:g} mean radii) of particles must ring it")


def _densified(poly, spacing):
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        out.append(a + np.linspace(0.0, 1.0, k, endpoint=False)[:, None] * (b - a))
    return np.vstack(out)


@dataclass(frozen=True)
class Probe:
    """A wall point where convergence is measured: its place [m] and the wall's inward unit normal."""

    name: str
    point: np.ndarray
    inward: np.ndarray


def centroid(poly):
    """Area centroid of a polygon [m]."""
    p, q = poly, np.roll(poly, -1, axis=0)
    c = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    return np.array([np.sum((p[:, 0] + q[:, 0]) * c), np.sum((p[:, 1] + q[:, 1]) * c)]) / (3.0 * np.sum(c))


def probes(opening):
    """The four :class:`Probe` of an opening (see the module docstring)."""
    c = centroid(opening)
    out = []
    for name, axis, side in (("crown", 0, +1), ("invert", 0, -1), ("left", 1, -1), ("right", 1, +1)):
        point, tangent = _crossing(opening, c, axis, side)
        normal = np.array([tangent[1], -tangent[0]])        # counter-clockwise loop: this points outward
        out.append(Probe(name, point, -normal))
    return out


def _crossing(poly, c, axis, side):
    """The outline's crossing with the line through c (vertical for axis 0), on ``side``, and the edge's tangent."""
    a, b = poly, np.roll(poly, -1, axis=0)
    k = axis                       # the coordinate that must equal c's on the line
    da, db = a[:, k] - c[k], b[:, k] - c[k]
    hit = (da * db <= 0) & (da != db)
    t = np.where(hit, da / np.where(hit, da - db, 1.0), 0.0)
    pts = a + t[:, None] * (b - a)
    along = 1 - k
    score = np.where(hit, side * (pts[:, along] - c[along]), -np.inf)
    e = int(np.argmax(score))
    d = b[e] - a[e]
    return pts[e], d / np.linalg.norm(d)


def inside(x, opening):
    """(n,) bool: centres inside the opening."""
    return points_in_domain(np.asarray(x, float), [opening])


def wall_geometry(x, r, wall, opening):
    """The wall as the particles make it: their gap to the outline and the opening's effective radius.

    Returns
    -------
    dict
        ``n_discs``; ``mean_gap``, ``max_gap`` [m]: distance from the
        outline to the wall discs' surfaces (0: tangent);
        ``effective_radius`` [m]: the radius of the circle of the opening's
        area grown by the mean gap (for a circle, the wall's radius);
        ``outline_radius`` [m]: that of the outline itself.
    """
    d = boundary_distance(np.asarray(x, float)[wall], [opening]) - np.asarray(r, float)[wall]
    r_eq = float(np.sqrt(abs(polygon_area(opening)) / np.pi))
    return {"n_discs": int(len(wall)), "mean_gap": float(np.mean(d)), "max_gap": float(np.max(d)),
            "effective_radius": r_eq + float(np.mean(d)), "outline_radius": r_eq}


def area(opening):
    """The opening's area [m²]."""
    return float(abs(polygon_area(opening)))
