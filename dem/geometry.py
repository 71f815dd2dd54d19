"""Exact areas of discs and lenses, and of discs cut by polygons (the RVE averages).

A domain is given as ``loops = [outer, hole1, hole2, ...]``: a list of
(m, 2) arrays of vertices [m], each a closed loop whose last vertex is not
repeated. Loops may have either orientation. Areas are in m^2 (per metre of
thickness: m^3/m).

The area of a circle intersected with a polygon is the sum, over the
polygon's edges (a, b), of the signed area of the circle intersected with
the triangle (centre, a, b). Each of those splits at the points where the
edge crosses the circle into pieces outside the circle (a circular sector,
R^2 angle / 2) and one piece inside (a triangle, cross(a, b) / 2).
"""
import numba
import numpy as np

from geometry import as_loop, as_loops

__all__ = [
    "lens_area",
    "circle_polygon_area",
    "circle_polygon_area_kernel",
    "circle_polygon_area_reference",
    "circle_domain_area",
    "boundary_samples",
]


# ----------------------------------------------------------------- lenses
def lens_area(d, r1, r2):
    """Area of the intersection of two circles.

    Parameters
    ----------
    d : array_like
        Distance between the centres [m], non-negative.
    r1, r2 : array_like
        Radii [m], non-negative. ``d``, ``r1``, ``r2`` broadcast together.

    Returns
    -------
    ndarray
        Lens area [m^2]: 0 for disjoint or touching circles
        (``d >= r1 + r2``), ``pi min(r1, r2)^2`` when one lies inside the
        other (``d <= |r1 - r2|``), otherwise the sum of the two circular
        segments.
    """
    d, r1, r2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (d, r1, r2)))
    small = np.minimum(r1, r2)
    inside = d <= np.abs(r1 - r2)
    apart = d >= r1 + r2
    part = ~(inside | apart)
    out = np.where(inside, np.pi * small**2, 0.0)
    if np.any(part):
        dd, a, b = d[part], r1[part], r2[part]
        c1 = np.clip((dd**2 + a**2 - b**2) / (2.0 * dd * a), -1.0, 1.0)
        c2 = np.clip((dd**2 + b**2 - a**2) / (2.0 * dd * b), -1.0, 1.0)
        kite = (-dd + a + b) * (dd + a - b) * (dd - a + b) * (dd + a + b)
        out[part] = (a**2 * np.arccos(c1) + b**2 * np.arccos(c2)
                     - 0.5 * np.sqrt(np.maximum(kite, 0.0)))
    return out if out.ndim else float(out)


# ------------------------------------------------- circle ∩ polygon: numba
@numba.njit(cache=True)
def _edge_area(ax, ay, bx, by, rad):
    """Signed area of disc(0, rad) ∩ triangle(0, a, b) [m^2]; scalar helper."""
    ex = bx - ax
    ey = by - ay
    qa = ex * ex + ey * ey
    qb = ax * ex + ay * ey
    qc = ax * ax + ay * ay - rad * rad
    disc = qb * qb - qa * qc
    s1 = 0.0
    s2 = 0.0
    if qa > 0.0 and disc > 0.0:
        root = np.sqrt(disc)
        s1 = min(max((-qb - root) / qa, 0.0), 1.0)
        s2 = min(max((-qb + root) / qa, 0.0), 1.0)
    p1x = ax + s1 * ex
    p1y = ay + s1 * ey
    p2x = ax + s2 * ex
    p2y = ay + s2 * ey
    sector1 = np.arctan2(ax * p1y - ay * p1x, ax * p1x + ay * p1y)
    sector2 = np.arctan2(p2x * by - p2y * bx, p2x * bx + p2y * by)
    triangle = p1x * p2y - p1y * p2x
    return 0.5 * (rad * rad * (sector1 + sector2) + triangle)


@numba.njit(cache=True, parallel=True)
def circle_polygon_area_kernel(centres, radius, poly):
    """Area of k circles ∩ one polygon (numba kernel).

    Parameters
    ----------
    centres : (k, 2) float64 array
        Circle centres [m].
    radius : (k,) float64 array
        Radii [m].
    poly : (m, 2) float64 array
        Polygon vertices [m], closed loop, any orientation.

    Returns
    -------
    (k,) float64 array
        Intersection areas [m^2], non-negative. Each circle is summed over
        the edges in order by one thread (identical for any thread count).
    """
    k = centres.shape[0]
    m = poly.shape[0]
    out = np.empty(k)
    for i in numba.prange(k):
        cx = centres[i, 0]
        cy = centres[i, 1]
        total = 0.0
        for e in range(m):
            f = e + 1 if e + 1 < m else 0
            total += _edge_area(poly[e, 0] - cx, poly[e, 1] - cy,
                                poly[f, 0] - cx, poly[f, 1] - cy, radius[i])
        out[i] = abs(total)
    return out


# ------------------------------------------------- circle ∩ polygon: numpy
def _edge_area_reference(a, b, rad):
    """Vectorised :func:`_edge_area`: a, b (..., 2) relative to the centre."""
    e = b - a
    qa = np.sum(e * e, axis=-1)
    qb = np.sum(a * e, axis=-1)
    qc = np.sum(a * a, axis=-1) - rad**2
    disc = qb * qb - qa * qc
    cut = (qa > 0.0) & (disc > 0.0)
    root = np.sqrt(np.where(cut, disc, 0.0))
    den = np.where(cut, qa, 1.0)
    s1 = np.where(cut, np.clip((-qb - root) / den, 0.0, 1.0), 0.0)[..., None]
    s2 = np.where(cut, np.clip((-qb + root) / den, 0.0, 1.0), 0.0)[..., None]
    p1 = a + s1 * e
    p2 = a + s2 * e

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    def dot(u, v):
        return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]

    sectors = np.arctan2(cross(a, p1), dot(a, p1)) + np.arctan2(cross(p2, b), dot(p2, b))
    return 0.5 * (rad**2 * sectors + cross(p1, p2))


def circle_polygon_area_reference(centres, radius, poly):
    """Pure-numpy reference of :func:`circle_polygon_area_kernel`.

    Vectorised over circles and edges (memory k m); same arguments and
    result as the kernel.
    """
    c = np.asarray(centres, dtype=float)[:, None, :]
    p = np.asarray(poly, dtype=float)
    a = p[None, :, :] - c
    b = np.roll(p, -1, axis=0)[None, :, :] - c
    rad = np.asarray(radius, dtype=float)[:, None]
    return np.abs(np.sum(_edge_area_reference(a, b, rad), axis=1))


def _circles(centres, radius):
    c = np.require(np.asarray(centres, dtype=float).reshape(-1, 2), requirements=["C", "W"])
    rad = np.asarray(radius, dtype=float)
    if rad.ndim > 1 or (rad.ndim == 1 and len(rad) != len(c)):
        raise ValueError(f"radius: expected a scalar or {len(c)} radii, got shape {rad.shape}")
    rad = np.broadcast_to(rad, (len(c),)).copy()
    if np.any(rad < 0):
        raise ValueError("radius: must be non-negative")
    return c, rad


def circle_polygon_area(centres, radius, poly):
    """Exact area of circles ∩ a simple polygon.

    Parameters
    ----------
    centres : (k, 2) array_like
        Circle centres [m] (a single (2,) centre is accepted).
    radius : float or (k,) array_like
        Radius [m], one for all or one per circle.
    poly : (m, 2) array_like
        Simple polygon [m], closed loop without the repeated first vertex,
        any orientation.

    Returns
    -------
    (k,) ndarray
        Areas [m^2], non-negative; below ``1e-12 pi R^2`` (the round-off of
        the sum over edges, e.g. for a circle clear of the polygon) exactly 0.
    """
    c, rad = _circles(centres, radius)
    return _drop_roundoff(circle_polygon_area_kernel(c, rad, as_loop(poly)), rad)


def _drop_roundoff(area, rad):
    """Zero areas below 1e-12 pi R^2: the round-off of the sum over edges."""
    return np.where(area > 1e-12 * np.pi * rad**2, area, 0.0)


def circle_domain_area(centres, radius, loops):
    """Exact area of circles ∩ a domain with holes.

    Parameters
    ----------
    centres, radius
        As for :func:`circle_polygon_area`.
    loops : list of (m, 2) array_like
        ``[outer, hole1, hole2, ...]``; the holes lie inside the outer loop
        and do not overlap (any orientation).

    Returns
    -------
    (k,) ndarray
        ``area(circle ∩ outer) - sum(area(circle ∩ hole))`` [m^2]; below
        ``1e-12 pi R^2`` exactly 0.
    """
    loops = as_loops(loops)
    c, rad = _circles(centres, radius)
    area = circle_polygon_area_kernel(c, rad, loops[0])
    for hole in loops[1:]:
        area = area - circle_polygon_area_kernel(c, rad, hole)
    return _drop_roundoff(area, rad)


def boundary_samples(loops, spacing):
    """Points along each loop every ``spacing`` [m] or less.

    Returns
    -------
    points : (q, 2) ndarray
        Samples [m], loop after loop, in the loop's order, starting at its first vertex.
    loop_id : (q,) int ndarray
    arc : (q,) ndarray
        Arc length of each sample from its loop's first vertex [m].
    perimeter : (L,) ndarray
        Perimeter of each loop [m].
    """
    loops = [np.asarray(p, dtype=float) for p in loops]
    pts, lid, arc, perim = [], [], [], []
    for k, p in enumerate(loops):
        q = np.roll(p, -1, axis=0)
        seg = np.linalg.norm(q - p, axis=1)
        s0 = np.concatenate([[0.0], np.cumsum(seg)])
        m = np.maximum(np.ceil(seg / spacing).astype(np.int64), 1)
        e = np.repeat(np.arange(len(p)), m)
        t = (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)) / np.repeat(m, m)
        pts.append(p[e] + t[:, None] * (q[e] - p[e]))
        arc.append(s0[e] + t * seg[e])
        lid.append(np.full(len(e), k))
        perim.append(s0[-1])
    return np.concatenate(pts), np.concatenate(lid), np.concatenate(arc), np.array(perim)
