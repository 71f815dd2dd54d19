"""Dense polydisperse disc packings of polygonal domains.

:func:`pack` fills a domain ``[outer, hole1, ...]`` (straight-edged loops;
arcs given as fine polylines) with discs of a requested mean radius and
coefficient of variation, reproducibly from a seed. Three steps:

1. **Start.** Radii are drawn from a truncated log-normal distribution
   (stratified, so the sample hits the requested CV) and placed on a
   polycrystalline hexagonal lattice (random Voronoi grains, each with its
   own orientation): even spacing without a global bond direction. The
   smallest radii are swapped onto the places of the corner chains.
2. **Growth with relaxation** of overlaps and protrusions (Jacobi
   projections).
3. **Tangency fit** (:mod:`dem.packing_fit`): all centres and radii at once
   by damped Gauss-Newton on the regular (power) triangulation's edges, the
   boundary and the corner chains, then gap filling, an overlap trim and a
   snap of near-boundary discs. All triangles hold three (nearly) touching
   discs, so the coordination approaches the triangulation's mean valence
   of 6 and the porosity that of the interstices (about 0.09).

Every numba kernel has a pure-numpy reference (``*_reference``) used by the
tests. No global state; the same seed gives bit-identical output.
"""

import numba
import numpy as np
from scipy.spatial import ConvexHull
from scipy.special import ndtr, ndtri

from . import packing_fit, packing_repair
from .geometry import boundary_samples, polygon_area
from .neighbours import pairs_within_gap
from .resources import available_memory

__all__ = [
    "pack",
    "check_parameters",
    "prepare_loops",
    "radius_sample",
    "estimate_count",
    "segments",
    "inside_kernel",
    "inside_reference",
    "crossing_kernel",
    "crossing_reference",
    "BoundaryGrid",
    "boundary_kernel",
    "boundary_reference",
    "separate_kernel",
    "separate_reference",
    "regular_triangles",
    "zone_inradius",
]

POROSITY_GUESS = 0.09        # sets the disc count from the domain area
CV_MAX = 0.6
MIN_DISCS = 20
BOND_TOLERANCE = 0.2         # gap that counts as a contact, fraction of the smallest radius (the paper's)
BYTES_PER_DISC = 3000        # peak working memory of pack() per disc (measured, with margin)


# ---------------------------------------------------------------- input
def prepare_loops(loops):
    """Validate a domain and orient it: outer counter-clockwise, holes clockwise.

    Parameters
    ----------
    loops : list of (m, 2) array_like
        ``[outer, hole1, ...]``, vertices [m]; each loop closes from its last
        vertex back to the first (a repeated closing vertex and repeated
        consecutive vertices are dropped). Either orientation.

    Returns
    -------
    list of (m, 2) float ndarray
        The loops, outer counter-clockwise and holes clockwise, so that the
        domain lies to the left of every edge.

    Raises
    ------
    ValueError
        Naming ``loops`` (or ``loops[k]``) for: a wrong shape or non-finite
        vertices, an open or degenerate loop (fewer than 3 distinct vertices
        or no enclosed area), a self-intersecting loop, two loops that
        cross, a hole outside the outer loop, nested holes.
    """
    if isinstance(loops, np.ndarray) and loops.ndim == 2:
        loops = [loops]
    try:
        seq = list(loops)
    except TypeError:
        raise ValueError(f"loops: expected a list [outer, hole, ...] of (m, 2) arrays, "
                         f"got {type(loops).__name__}") from None
    if not seq:
        raise ValueError("loops: expected [outer, hole, ...], got an empty list")
    out = [_prepare_loop(p, k) for k, p in enumerate(seq)]
    a, b, lid = segments(out)
    k, l = crossing_kernel(a, b, lid, _loop_ends(out))
    if k >= 0:
        p, q = lid[k], lid[l]
        if p == q:
            raise ValueError(f"loops[{p}]: self-intersecting polygon (its edges {k - _first(out, p)} "
                             f"and {l - _first(out, q)} cross)")
        raise ValueError(f"loops[{p}] and loops[{q}] intersect; holes must lie strictly inside "
                         f"the outer loop and apart from each other")
    out = [_orient(p, k) for k, p in enumerate(out)]
    for h in range(1, len(out)):
        if not inside_kernel(out[h][:1], *segments(out[:1])[:2])[0]:
            raise ValueError(f"loops[{h}]: the hole lies outside the outer loop loops[0]")
        for g in range(1, len(out)):
            if g != h and inside_kernel(out[h][:1], *segments([out[g]])[:2])[0]:
                raise ValueError(f"loops[{h}]: the hole lies inside the hole loops[{g}]")
    return out


def _prepare_loop(poly, k):
    name = f"loops[{k}]"
    try:
        p = np.asarray(poly, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (m, 2) array of vertices in metres") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name}: expected an (m, 2) array of vertices, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: vertices must be finite")
    if len(p):
        p = p[np.any(p != np.roll(p, 1, axis=0), axis=1)] if len(p) > 1 else p
    if len(p) < 3:
        raise ValueError(f"{name}: open or degenerate polygon: fewer than 3 distinct vertices")
    return np.ascontiguousarray(p)


def _orient(p, k):
    area = polygon_area(p)
    span = float(np.max(np.ptp(p, axis=0)))
    if abs(area) <= 1e-9 * span**2:
        raise ValueError(f"loops[{k}]: open or degenerate polygon: it encloses no area")
    return np.ascontiguousarray(p[::-1]) if (area > 0) != (k == 0) else p


def _first(loops, k):
    return sum(len(p) for p in loops[:k])


def _loop_ends(loops):
    """(L, 2) int64: index of the first and last segment of each loop."""
    n = np.cumsum([0] + [len(p) for p in loops])
    return np.column_stack([n[:-1], n[1:] - 1]).astype(np.int64)


def segments(loops):
    """All edges of all loops.

    Returns
    -------
    a, b : (M, 2) float ndarrays
        Edge ends [m], loop after loop, edge k from vertex k to k + 1.
    loop_id : (M,) int64
        The loop each edge belongs to.
    """
    a = np.ascontiguousarray(np.concatenate(loops))
    b = np.ascontiguousarray(np.concatenate([np.roll(p, -1, axis=0) for p in loops]))
    lid = np.concatenate([np.full(len(p), k, np.int64) for k, p in enumerate(loops)])
    return a, b, lid


def estimate_count(area, mean_radius, cv, porosity=POROSITY_GUESS):
    """Number of discs of mean radius and CV that fill ``area`` [m^2] at ``porosity``."""
    return (1.0 - porosity) * area / (np.pi * mean_radius**2 * (1.0 + cv**2))


def check_parameters(loops, mean_radius, cv, max_discs=None):
    """Validate :func:`pack`'s scalar arguments against the domain; the disc count estimate.

    ``loops`` as :func:`prepare_loops` returns them. Raises ValueError naming
    ``mean_radius`` or ``cv`` (too large for the domain, out of range, more
    discs than ``max_discs`` or the available memory hold).
    """
    try:
        rm = float(mean_radius)
    except (TypeError, ValueError):
        raise ValueError(f"mean_radius: expected a positive length in metres, got {mean_radius!r}") from None
    if not (np.isfinite(rm) and rm > 0):
        raise ValueError(f"mean_radius: expected a positive finite length in metres, got {mean_radius!r}")
    try:
        c = float(cv)
    except (TypeError, ValueError):
        raise ValueError(f"cv: expected a number in [0, {CV_MAX}], got {cv!r}") from None
    if not (np.isfinite(c) and 0.0 <= c <= CV_MAX):
        raise ValueError(f"cv: the coefficient of variation must lie in [0, {CV_MAX}], got {cv!r}")
    area = abs(polygon_area(loops[0])) - sum(abs(polygon_area(h)) for h in loops[1:])
    n = estimate_count(area, rm, c)
    inradius = zone_inradius(loops)
    if n < MIN_DISCS or inradius < 2.0 * rm:
        raise ValueError(f"mean_radius: {rm:g} m is larger than the domain can hold (room for about "
                         f"{n:.0f} discs, the widest inscribed circle has radius {inradius:.3g} m; "
                         f"need at least {MIN_DISCS} discs and an inscribed radius of 2 mean radii)")
    limit = max_discs if max_discs is not None else available_memory() / BYTES_PER_DISC
    if n > limit:
        raise ValueError(f"mean_radius: {rm:g} m asks for about {n:.3g} discs, more than the "
                         f"{limit:.3g} that {'max_discs allows' if max_discs is not None else 'the free memory holds'}")
    return n


def zone_inradius(loops, samples=64):
    """Radius of the widest circle inside the domain, on a grid of samples [m] (a lower bound)."""
    a, b, _ = segments(loops)
    lo, hi = a.min(axis=0), a.max(axis=0)
    g = np.stack(np.meshgrid(*(np.linspace(l, h, samples) for l, h in zip(lo, hi))), -1).reshape(-1, 2)
    g = np.ascontiguousarray(g[inside_kernel(g, a, b)])
    if len(g) == 0:
        return 0.0
    return float(np.max(_distance_all(g, a, b)))


def _distance_all(p, a, b):
    best = np.full(len(p), np.inf)
    for s in range(0, len(a), 256):
        e = (b - a)[s:s + 256]
        t = np.einsum("pkd,kd->pk", p[:, None, :] - a[None, s:s + 256], e) / np.maximum(
            np.einsum("kd,kd->k", e, e), 1e-300)
        q = a[None, s:s + 256] + np.clip(t, 0, 1)[..., None] * e[None]
        best = np.minimum(best, np.sqrt(np.min(np.sum((p[:, None] - q) ** 2, -1), axis=1)))
    return best


# ------------------------------------------------------------ radii
def _bounds(cv):
    """Truncation bounds of the radius distribution, relative to the mean.

    ``exp(-4.5 cv)`` and ``exp(3.1 cv)``: 0.32 and 2.2 at the paper's CV of
    0.254 (its Table 1).
    """
    return np.exp(-4.5 * cv), np.exp(3.1 * cv)


def _truncated_cv(sigma, lo, hi):
    """CV of a log-normal exp(sigma z) truncated to [lo, hi] x its mean (fixed-point in the mean)."""
    z = np.linspace(-9.0, 9.0, 4001)
    w = np.exp(-0.5 * z * z)
    v = np.exp(sigma * z)
    m = np.sum(w * v) / np.sum(w)
    for _ in range(50):
        keep = (v >= lo * m) & (v <= hi * m)
        m_new = np.sum((w * v)[keep]) / np.sum(w[keep])
        if abs(m_new - m) < 1e-14 * m:
            break
        m = m_new
    keep = (v >= lo * m) & (v <= hi * m)
    mean = np.sum((w * v)[keep]) / np.sum(w[keep])
    var = np.sum((w * (v - mean) ** 2)[keep]) / np.sum(w[keep])
    return np.sqrt(var) / mean, mean


def radius_sample(n, cv, rng):
    """Stratified sample of ``n`` radii of mean 1 and coefficient of variation ``cv``.

    A log-normal distribution truncated to ``[exp(-4.5 cv), exp(3.1 cv)]``
    times its mean (min 0.32, max 2.2 at cv = 0.254, as in the paper's
    Table 1); its shape parameter is solved so that the truncated CV is
    ``cv``. One sample per probability stratum, in random order.

    Parameters
    ----------
    n : int
        Number of radii.
    cv : float
        Coefficient of variation, in [0, 0.6].
    rng : numpy.random.Generator

    Returns
    -------
    (n,) ndarray
        Radii [-], mean exactly 1.
    """
    if cv == 0.0:
        return np.ones(n)
    lo, hi = _bounds(cv)
    s_lo, s_hi = 0.0, 3.0
    for _ in range(60):
        s = 0.5 * (s_lo + s_hi)
        if _truncated_cv(s, lo, hi)[0] < cv:
            s_lo = s
        else:
            s_hi = s
    _, m = _truncated_cv(s, lo, hi)
    p_lo, p_hi = ndtr(np.log(lo * m) / s), ndtr(np.log(hi * m) / s)
    u = p_lo + (p_hi - p_lo) * (np.arange(n) + rng.random(n)) / n
    r = np.exp(s * ndtri(u))
    r = rng.permutation(r)
    return r / r.mean()


# ------------------------------------------------- point in domain
@numba.njit(cache=True)
def inside_kernel(p, a, b):
    """Whether points lie inside the domain bounded by edges (a, b): even-odd rule.

    Parameters
    ----------
    p : (n, 2) float64
        Points [m].
    a, b : (M, 2) float64
        Edge ends [m] (:func:`segments`).

    Returns
    -------
    (n,) bool
    """
    n = p.shape[0]
    out = np.zeros(n, np.bool_)
    for i in range(n):
        px = p[i, 0]
        py = p[i, 1]
        c = False
        for k in range(a.shape[0]):
            ay = a[k, 1]
            by = b[k, 1]
            if (ay > py) != (by > py):
                xc = a[k, 0] + (py - ay) * (b[k, 0] - a[k, 0]) / (by - ay)
                if px < xc:
                    c = not c
        out[i] = c
    return out


def inside_reference(p, a, b):
    """Pure-numpy reference of :func:`inside_kernel`."""
    p = np.asarray(p, float)
    ay, by = a[None, :, 1], b[None, :, 1]
    py = p[:, 1:2]
    straddle = (ay > py) != (by > py)
    den = np.where(straddle, by - ay, 1.0)
    xc = a[None, :, 0] + (py - ay) * (b[None, :, 0] - a[None, :, 0]) / den
    return (np.count_nonzero(straddle & (p[:, 0:1] < xc), axis=1) % 2) == 1


# -------------------------------------------------- edge crossings
@numba.njit(cache=True)
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@numba.njit(cache=True)
def _segments_meet(a, b, k, l):
    """Whether closed segments k and l share a point (touching counts)."""
    d1 = _cross(a[k, 0], a[k, 1], b[k, 0], b[k, 1], a[l, 0], a[l, 1])
    d2 = _cross(a[k, 0], a[k, 1], b[k, 0], b[k, 1], b[l, 0], b[l, 1])
    d3 = _cross(a[l, 0], a[l, 1], b[l, 0], b[l, 1], a[k, 0], a[k, 1])
    d4 = _cross(a[l, 0], a[l, 1], b[l, 0], b[l, 1], b[k, 0], b[k, 1])
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 != 0 and d2 != 0 \
            and d3 != 0 and d4 != 0:
        return True
    # collinear / touching cases: an end lying on the other segment
    if d1 == 0 and _on(a, b, k, a[l, 0], a[l, 1]):
        return True
    if d2 == 0 and _on(a, b, k, b[l, 0], b[l, 1]):
        return True
    if d3 == 0 and _on(a, b, l, a[k, 0], a[k, 1]):
        return True
    if d4 == 0 and _on(a, b, l, b[k, 0], b[k, 1]):
        return True
    return False


@numba.njit(cache=True)
def _on(a, b, k, px, py):
    return (min(a[k, 0], b[k, 0]) <= px <= max(a[k, 0], b[k, 0])
            and min(a[k, 1], b[k, 1]) <= py <= max(a[k, 1], b[k, 1]))


@numba.njit(cache=True)
def _adjacent(k, l, lid, ends):
    if lid[k] != lid[l]:
        return False
    f, e = ends[lid[k], 0], ends[lid[k], 1]
    return l == k + 1 or k == l + 1 or (k == f and l == e) or (l == f and k == e)


@numba.njit(cache=True)
def crossing_kernel(a, b, lid, ends):
    """First pair of non-adjacent edges that meet (sweep over x), or (-1, -1).

    Parameters
    ----------
    a, b : (M, 2) float64
        Edge ends (:func:`segments`).
    lid : (M,) int64
        Loop of each edge.
    ends : (L, 2) int64
        First and last edge index of each loop.

    Returns
    -------
    k, l : int
        Edge indices with ``k < l``, or -1, -1 if no edges cross.
    """
    m = a.shape[0]
    xmin = np.minimum(a[:, 0], b[:, 0])
    xmax = np.maximum(a[:, 0], b[:, 0])
    order = np.argsort(xmin, kind="mergesort")
    bk, bl = -1, -1
    for s in range(m):
        k = order[s]
        for t in range(s + 1, m):
            l = order[t]
            if xmin[l] > xmax[k]:
                break
            if _adjacent(k, l, lid, ends):
                continue
            if _segments_meet(a, b, k, l):
                kk, ll = min(k, l), max(k, l)
                if bk < 0 or kk < bk or (kk == bk and ll < bl):
                    bk, bl = kk, ll
    return bk, bl


def crossing_reference(a, b, lid, ends):
    """Brute-force numpy reference of :func:`crossing_kernel` (proper crossings and touching)."""
    m = len(a)
    k, l = np.triu_indices(m, 1)

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    def on(s, p):
        lo, hi = np.minimum(a[s], b[s]), np.maximum(a[s], b[s])
        return np.all((lo <= p) & (p <= hi), axis=-1)

    d1, d2 = cross(a[k], b[k], a[l]), cross(a[k], b[k], b[l])
    d3, d4 = cross(a[l], b[l], a[k]), cross(a[l], b[l], b[k])
    proper = ((d1 > 0) != (d2 > 0)) & ((d3 > 0) != (d4 > 0)) & (d1 != 0) & (d2 != 0) & (d3 != 0) & (d4 != 0)
    touch = ((d1 == 0) & on(k, a[l])) | ((d2 == 0) & on(k, b[l])) | ((d3 == 0) & on(l, a[k])) \
        | ((d4 == 0) & on(l, b[k]))
    same = lid[k] == lid[l]
    f, e = ends[lid[k], 0], ends[lid[k], 1]
    adj = same & ((l == k + 1) | ((k == f) & (l == e)))
    hit = np.nonzero((proper | touch) & ~adj)[0]
    return (int(k[hit[0]]), int(l[hit[0]])) if len(hit) else (-1, -1)


# ------------------------------------------- distance to the boundary
class BoundaryGrid:
    """Edges of a domain binned on a grid, for signed distances near the boundary.

    Cell ``c`` lists every edge within ``cell (1 + sqrt(2)/2)`` of its centre,
    so for a point closer than ``cell`` to the boundary the nearest edge is
    among those of its cell.

    Parameters
    ----------
    loops : list of (m, 2) ndarray
        Oriented loops (:func:`prepare_loops`).
    cell : float
        Cell size [m]: the reach of exact distances.
    """

    def __init__(self, loops, cell):
        a, b, _ = segments(loops)
        self.a, self.b, self.cell = a, b, float(cell)
        e = b - a
        ln = np.linalg.norm(e, axis=1)
        self.normal = np.column_stack([-e[:, 1], e[:, 0]]) / ln[:, None]   # inward (left)
        prev = np.concatenate([np.roll(np.arange(len(p)), 1) + _first(loops, k)
                               for k, p in enumerate(loops)])
        va = self.normal + self.normal[prev]          # pseudo-normal at vertex a of edge k
        self.na = va / np.linalg.norm(va, axis=1)[:, None]
        nxt = np.argsort(prev)
        self.nb = self.na[nxt]                        # pseudo-normal at vertex b of edge k
        lo = np.minimum(a.min(0), b.min(0)) - 2 * cell
        hi = np.maximum(a.max(0), b.max(0)) + 2 * cell
        self.origin = lo
        self.nx, self.ny = (int(v) for v in np.ceil((hi - lo) / cell))
        cid, sid = _grid_pairs(a, b, lo[0], lo[1], self.cell, self.nx, self.ny)
        o = np.argsort(cid, kind="stable")
        self.idx = sid[o]
        self.start = np.concatenate([[0], np.cumsum(np.bincount(cid, minlength=self.nx * self.ny))])

    def signed_distance(self, x):
        """Signed distance to the boundary [m] (positive inside) and the inward unit direction.

        Points farther than ``cell`` from the boundary may get ``inf``.
        """
        return boundary_kernel(np.ascontiguousarray(x), self.a, self.b, self.normal, self.na, self.nb,
                               self.start, self.idx, self.origin[0], self.origin[1], self.cell,
                               self.nx, self.ny)


@numba.njit(cache=True)
def _seg_dist2(px, py, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    t = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    t = min(max(t, 0.0), 1.0)
    dx = px - ax - t * ex
    dy = py - ay - t * ey
    return dx * dx + dy * dy, t


@numba.njit(cache=True)
def _grid_pairs(a, b, x0, y0, cell, nx, ny):
    """(cell, edge) pairs with the edge within cell (1 + sqrt(2)/2) of the cell centre."""
    reach = cell * (1.0 + 0.7072)
    cap = 16 * a.shape[0] + 64
    cid = np.empty(cap, np.int64)
    sid = np.empty(cap, np.int64)
    m = 0
    for k in range(a.shape[0]):
        i0 = max(int((min(a[k, 0], b[k, 0]) - reach - x0) / cell), 0)
        i1 = min(int((max(a[k, 0], b[k, 0]) + reach - x0) / cell), nx - 1)
        j0 = max(int((min(a[k, 1], b[k, 1]) - reach - y0) / cell), 0)
        j1 = min(int((max(a[k, 1], b[k, 1]) + reach - y0) / cell), ny - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                d2, _ = _seg_dist2(x0 + (i + 0.5) * cell, y0 + (j + 0.5) * cell,
                                   a[k, 0], a[k, 1], b[k, 0], b[k, 1])
                if d2 <= reach * reach:
                    if m == cap:
                        cap *= 2
                        cid2 = np.empty(cap, np.int64)
                        sid2 = np.empty(cap, np.int64)
                        cid2[:m] = cid[:m]
                        sid2[:m] = sid[:m]
                        cid, sid = cid2, sid2
                    cid[m] = j * nx + i
                    sid[m] = k
                    m += 1
    return cid[:m], sid[:m]


@numba.njit(cache=True)
def _nearest(px, py, a, b, normal, na, nb, k):
    """Signed distance and inward direction of a point from edge k alone."""
    d2, t = _seg_dist2(px, py, a[k, 0], a[k, 1], b[k, 0], b[k, 1])
    qx = a[k, 0] + t * (b[k, 0] - a[k, 0])
    qy = a[k, 1] + t * (b[k, 1] - a[k, 1])
    if t <= 0.0:
        nx_, ny_ = na[k, 0], na[k, 1]
    elif t >= 1.0:
        nx_, ny_ = nb[k, 0], nb[k, 1]
    else:
        nx_, ny_ = normal[k, 0], normal[k, 1]
    ux = px - qx
    uy = py - qy
    dist = np.sqrt(d2)
    sign = 1.0 if ux * nx_ + uy * ny_ >= 0.0 else -1.0
    if dist > 0.0:
        return sign * dist, sign * ux / dist, sign * uy / dist
    return 0.0, nx_, ny_


@numba.njit(cache=True)
def boundary_kernel(x, a, b, normal, na, nb, start, idx, x0, y0, cell, nx, ny):
    """Signed distance of points to the boundary (positive inside) and the inward direction.

    Parameters
    ----------
    x : (n, 2) float64
        Points [m].
    a, b, normal, na, nb : (M, 2) float64
        Edge ends, inward edge normals, pseudo-normals at the ends
        (:class:`BoundaryGrid`).
    start, idx : int64 arrays
        CSR lists of edges per cell.
    x0, y0, cell : float
        Grid origin and cell size [m].
    nx, ny : int
        Grid shape.

    Returns
    -------
    s : (n,) float64
        Signed distance [m]; ``inf`` where the point's cell lists no edge.
    d : (n, 2) float64
        Unit direction into the domain, away from the nearest boundary point.
    """
    n = x.shape[0]
    s = np.full(n, np.inf)
    d = np.zeros((n, 2))
    for p in range(n):
        i = min(max(int((x[p, 0] - x0) / cell), 0), nx - 1)
        j = min(max(int((x[p, 1] - y0) / cell), 0), ny - 1)
        c = j * nx + i
        best = np.inf
        bk = -1
        for q in range(start[c], start[c + 1]):
            k = idx[q]
            d2, _ = _seg_dist2(x[p, 0], x[p, 1], a[k, 0], a[k, 1], b[k, 0], b[k, 1])
            if d2 < best:
                best = d2
                bk = k
        if bk >= 0:
            s[p], d[p, 0], d[p, 1] = _nearest(x[p, 0], x[p, 1], a, b, normal, na, nb, bk)
    return s, d


def boundary_reference(x, grid):
    """Pure-numpy reference of :func:`boundary_kernel`: nearest edge among all edges.

    Returns the signed distance [m] (positive inside) and the inward direction
    for every point (no ``inf``).
    """
    a, b = grid.a, grid.b
    e = b - a
    t = np.clip(np.einsum("pkd,kd->pk", x[:, None] - a[None], e) / np.einsum("kd,kd->k", e, e), 0, 1)
    q = a[None] + t[..., None] * e[None]
    u = x[:, None] - q
    d2 = np.sum(u * u, -1)
    k = np.argmin(d2, axis=1)
    rows = np.arange(len(x))
    tk = t[rows, k]
    nrm = np.where((tk <= 0)[:, None], grid.na[k], np.where((tk >= 1)[:, None], grid.nb[k], grid.normal[k]))
    uk = u[rows, k]
    dist = np.sqrt(d2[rows, k])
    sign = np.where(np.sum(uk * nrm, -1) >= 0, 1.0, -1.0)
    safe = np.where(dist > 0, dist, 1.0)
    direction = np.where((dist > 0)[:, None], sign[:, None] * uk / safe[:, None], nrm)
    return sign * dist, direction


# ----------------------------------------------------- relaxation
@numba.njit(cache=True)
def separate_kernel(x, r, pi, pj, omega):
    """One Jacobi sweep removing overlaps of the pairs (pi, pj); x is updated in place.

    Each overlap ``r_i + r_j - |x_j - x_i| > 0`` is split between the two
    discs in inverse proportion to their areas; each disc moves by ``omega``
    times the mean of its corrections.

    Returns
    -------
    float
        The largest displacement of the sweep [m].
    """
    n = x.shape[0]
    dx = np.zeros((n, 2))
    cnt = np.zeros(n)
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        ux = x[j, 0] - x[i, 0]
        uy = x[j, 1] - x[i, 1]
        dist = np.sqrt(ux * ux + uy * uy)
        ov = r[i] + r[j] - dist
        if ov <= 0.0 or dist == 0.0:
            continue
        ux /= dist
        uy /= dist
        wi = r[j] * r[j] / (r[i] * r[i] + r[j] * r[j])
        dx[i, 0] -= ov * wi * ux
        dx[i, 1] -= ov * wi * uy
        dx[j, 0] += ov * (1.0 - wi) * ux
        dx[j, 1] += ov * (1.0 - wi) * uy
        cnt[i] += 1.0
        cnt[j] += 1.0
    big = 0.0
    for p in range(n):
        if cnt[p] > 0.0:
            mx = omega * dx[p, 0] / cnt[p]
            my = omega * dx[p, 1] / cnt[p]
            x[p, 0] += mx
            x[p, 1] += my
            big = max(big, np.sqrt(mx * mx + my * my))
    return big


def separate_reference(x, r, pi, pj, omega):
    """Pure-numpy reference of :func:`separate_kernel` (returns the new x and the largest move)."""
    u = x[pj] - x[pi]
    dist = np.linalg.norm(u, axis=1)
    ov = r[pi] + r[pj] - dist
    act = (ov > 0) & (dist > 0)
    i, j, u, ov = pi[act], pj[act], u[act] / dist[act, None], ov[act]
    wi = r[j] ** 2 / (r[i] ** 2 + r[j] ** 2)
    dx = np.zeros_like(x)
    cnt = np.zeros(len(x))
    np.add.at(dx, i, -(ov * wi)[:, None] * u)
    np.add.at(dx, j, (ov * (1 - wi))[:, None] * u)
    np.add.at(cnt, i, 1.0)
    np.add.at(cnt, j, 1.0)
    move = omega * dx / np.maximum(cnt, 1.0)[:, None]
    return x + move, float(np.max(np.linalg.norm(move, axis=1), initial=0.0))


def regular_triangles(x, r):
    """Regular (power) triangulation of discs: lower hull of ``(x, y, |x|^2 - r^2)``.

    Parameters
    ----------
    x : (n, 2) float
        Centres [m].
    r : (n,) float
        Radii [m].

    Returns
    -------
    (t, 3) int64
        Vertex indices of the triangles (discs hidden by their neighbours'
        power cells appear in none).
    """
    c = x.mean(axis=0)
    scale = float(np.max(np.ptp(x, axis=0)))
    y = (x - c) / scale
    lifted = np.column_stack([y, np.sum(y * y, axis=1) - (r / scale) ** 2])
    hull = ConvexHull(lifted)
    lower = hull.equations[:, 2] < -1e-12
    return hull.simplices[lower].astype(np.int64)


def _power_centres(x, r, tri):
    """Power centres of triangles [m] (equal power with respect to the three discs)."""
    p1, p2, p3 = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    w = r[tri] ** 2
    u, v = p2 - p1, p3 - p1
    bu = 0.5 * (np.sum(u * u, 1) - w[:, 1] + w[:, 0])
    bv = 0.5 * (np.sum(v * v, 1) - w[:, 2] + w[:, 0])
    det = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    det = np.where(det == 0, 1e-300, det)
    cx = (bu * v[:, 1] - bv * u[:, 1]) / det
    cy = (u[:, 0] * bv - v[:, 0] * bu) / det
    return p1 + np.column_stack([cx, cy])


def _mesh(x, r, grid, near, peel=0.25, passes=1):
    """Edges of the domain's regular triangulation and its rim discs.

    Triangles with a vertex near the boundary are kept only if their power
    centre lies inside the domain; then rim triangles whose rim edge gaps by
    more than ``peel (r_i + r_j)`` are peeled off (``passes`` times), so that
    the disc behind such an edge joins the rim and is pulled to the boundary.
    """
    tri = regular_triangles(x, r)
    check = np.nonzero(near[tri].any(axis=1))[0]
    if len(check):
        pc = np.ascontiguousarray(_power_centres(x, r, tri[check]))
        keep = np.ones(len(tri), bool)
        keep[check] = inside_kernel(pc, grid.a, grid.b)
        tri = tri[keep]
    n = len(x)
    for k in range(passes + 1):
        e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        e.sort(axis=1)
        key, inv, count = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True, return_counts=True)
        ei, ej = key // n, key % n
        if k == passes:
            break
        gap = np.linalg.norm(x[ej] - x[ei], axis=1) - r[ei] - r[ej]
        bad = (count == 1) & (gap > peel * (r[ei] + r[ej]))
        drop = bad[inv].reshape(3, -1).any(axis=0) & near[tri].all(axis=1)
        if not np.any(drop):
            break
        tri = tri[~drop]
    rim = np.unique(np.concatenate([ei[count == 1], ej[count == 1]]))
    return ei, ej, rim


# ----------------------------------------------------- the steps
def _grain_lattice(loops, grid, n, rng, grain=6.0):
    """About ``n`` points of a polycrystalline hexagonal lattice inside the domain, in row order.

    Voronoi grains about ``grain`` spacings across, each a hexagonal lattice
    patch with its own random orientation and offset: even spacing (the
    drawn radii survive the tangency fit, so the CV is the requested one)
    without a global lattice direction (a single lattice leaves six peaks
    in the bond directions). Mesh-based packings have this structure too.
    """
    from scipy.spatial import cKDTree

    area = abs(polygon_area(loops[0])) - sum(abs(polygon_area(h)) for h in loops[1:])
    h = np.sqrt(2.0 * area / (np.sqrt(3.0) * n))
    lo, hi = grid.a.min(0), grid.a.max(0)
    g = grain * h
    k = max(int(np.prod(hi - lo) / g**2), 1)
    seeds = rng.uniform(lo, hi, size=(k, 2))
    m = int(np.ceil(1.5 * grain)) + 2
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    base = np.column_stack([(i + 0.5 * (j % 2)).ravel() * h, j.ravel() * 0.5 * np.sqrt(3) * h])
    base = base[np.linalg.norm(base, axis=1) <= 1.5 * g + h]
    th = rng.uniform(0, np.pi / 3, k)
    shift = rng.uniform(-0.5, 0.5, (k, 2)) * h
    c, s_ = np.cos(th), np.sin(th)
    pts = np.einsum("kab,pb->kpa", np.stack([np.stack([c, -s_], 1), np.stack([s_, c], 1)], 1), base)
    pts = pts + (seeds + shift)[:, None, :]
    owner = np.repeat(np.arange(k), len(base))
    pts = pts.reshape(-1, 2)
    seed_tree = cKDTree(seeds)
    _, nearest = seed_tree.query(pts)
    p = pts[nearest == owner]
    p = np.vstack([p, _grain_overhang(p, seeds, seed_tree, th, shift, h, 1.5 * g + h, lo, hi, grid)])
    p = p + rng.uniform(-0.1 * h, 0.1 * h, p.shape)
    p = p[np.all((p >= lo) & (p <= hi), axis=1)]
    p = p[inside_kernel(np.ascontiguousarray(p), grid.a, grid.b)]
    s, _ = grid.signed_distance(p)
    p = p[s > 0.3 * h]
    order = np.lexsort((p[:, 0], np.floor((p[:, 1] - lo[1]) / (4.0 * h))))   # rows: memory locality
    return np.ascontiguousarray(p[order])


def _grain_overhang(p, seeds, seed_tree, th, shift, h, reach, lo, hi, grid):
    """Lattice points of the grains whose Voronoi cell reaches farther than ``reach`` from the seed.

    Random seeds leave some cells larger than the patch generated for each grain (more often at the
    boundary, and somewhere in any large domain); without these points such a cell keeps a hole that
    the growth cannot close and the fit tears the discs around it off tangency.
    """
    from scipy.spatial import cKDTree

    nx, ny = (max(int(np.ceil((hi[d] - lo[d]) / h)), 1) for d in (0, 1))
    gx, gy = np.meshgrid(lo[0] + (np.arange(nx) + 0.5) * h, lo[1] + (np.arange(ny) + 0.5) * h)
    probe = np.column_stack([gx.ravel(), gy.ravel()])
    probe = probe[inside_kernel(np.ascontiguousarray(probe), grid.a, grid.b)]
    if len(p) == 0 or len(probe) == 0:
        return np.zeros((0, 2))
    gap, _ = cKDTree(p).query(probe)
    hole = probe[gap > 1.2 * h]
    if len(hole) == 0:
        return np.zeros((0, 2))
    _, own = seed_tree.query(hole)
    out = []
    for kk in np.unique(own):
        far = np.max(np.linalg.norm(hole[own == kk] - seeds[kk], axis=1)) + 2.0 * h
        m = int(np.ceil(far / h)) + 2
        i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
        base = np.column_stack([(i + 0.5 * (j % 2)).ravel() * h, j.ravel() * 0.5 * np.sqrt(3) * h])
        rad = np.linalg.norm(base, axis=1)
        base = base[(rad > reach) & (rad <= far)]                  # beyond what the patch already holds
        c, s_ = np.cos(th[kk]), np.sin(th[kk])
        q = base @ np.array([[c, s_], [-s_, c]]) + seeds[kk] + shift[kk]
        _, nearest = seed_tree.query(q)
        out.append(q[nearest == kk])
    return np.vstack(out)


def _push_inside(x, r, grid):
    """Move protruding discs back inside (in place); return the signed distances and directions."""
    s, d = grid.signed_distance(x)
    out = s < r
    x[out] += (r[out] - s[out])[:, None] * d[out]
    s[out] = r[out]
    return s, d


def _grow(x, rho, grid, r0, frac, sweeps, start=0.6):
    """Grow radii ``rho r0`` from ``start`` to ``frac`` of their size while relaxing overlaps (x in place)."""
    skin = 0.5 * r0
    pi = pj = None
    budget = 0.0
    grow = sweeps * 3 // 4
    for k in range(sweeps):
        g = start + (frac - start) * min(k / grow, 1.0)
        r = g * rho * r0
        if pi is None or budget > 0.5 * skin:
            pi, pj, _ = pairs_within_gap(x, r, skin)
            budget = 0.0
        budget += 2.0 * separate_kernel(x, r, pi, pj, 1.2) + 2.0 * (frac - start) / grow * rho.max() * r0
        _push_inside(x, r, grid)
    return g * rho * r0


def _trim_overlaps(x, r, limit, rounds=4):
    """Shrink discs so that no overlap exceeds ``limit`` times the smaller radius (r in place)."""
    for _ in range(rounds):
        pi, pj, gap = pairs_within_gap(x, r, 0.0)
        small = np.minimum(r[pi], r[pj])
        bad = -gap > limit * small
        if not np.any(bad):
            break
        # shrink both discs of each bad pair by half the excess (relative to their radius)
        excess = (-gap[bad] - limit * small[bad]) * 1.05
        cut = np.zeros(len(r))
        i, j = pi[bad], pj[bad]
        np.maximum.at(cut, i, excess * r[i] / (r[i] + r[j]) / (1.0 - limit * small[bad] / (r[i] + r[j])))
        np.maximum.at(cut, j, excess * r[j] / (r[i] + r[j]) / (1.0 - limit * small[bad] / (r[i] + r[j])))
        r -= cut
    return r


def _small_at_corners(x, rho, corners, lo, hi, r_mean):
    """Swap drawn radii so that the discs nearest each corner chain's ideal places get its radii.

    A permutation of ``rho`` (relative radii): the distribution is kept, and
    the fit is spared a large rearrangement at the corners.
    """
    rho = rho.copy()
    taken = np.zeros(len(rho), bool)
    for corner in corners:
        centres, radii = packing_fit.chain_centres(corner, lo, r_mean, hi)
        for c, want in zip(centres, radii / r_mean):
            d = np.linalg.norm(x - c, axis=1)
            d[taken] = np.inf
            p = int(np.argmin(d))
            free = np.flatnonzero(~taken)
            q = free[np.argmin(np.abs(rho[free] - want))]
            rho[p], rho[q] = rho[q], rho[p]
            taken[p] = True
    return rho


def pack(loops, mean_radius, cv, seed=0, *, max_discs=None, grow_sweeps=40, fit_rounds=3,
         fit_steps=2, cv_boost=1.1):
    """Fill a polygonal domain with a dense polydisperse disc packing.

    Parameters
    ----------
    loops : list of (m, 2) array_like
        ``[outer, hole1, ...]``, vertices [m], either orientation, the last
        vertex not repeated (arcs as fine polylines).
    mean_radius : float
        Requested mean radius [m].
    cv : float
        Requested coefficient of variation of the radii, in [0, 0.6].
    seed : int
        Random seed; the same seed gives bit-identical output.
    max_discs : int, optional
        Refuse domains needing more discs (default: what the free memory holds).
    grow_sweeps : int
        Relaxation sweeps of the growth.
    fit_rounds, fit_steps : int
        Re-triangulations of the tangency fit and Gauss-Newton steps per
        triangulation (:func:`dem.packing_fit.fit`).
    cv_boost : float
        The drawn radii have ``cv_boost * cv``: the fit narrows the
        distribution a little.

    Returns
    -------
    x : (n, 2) ndarray
        Centres [m].
    r : (n,) ndarray
        Radii [m].

    Raises
    ------
    ValueError
        Before any work, naming the argument: invalid ``loops``
        (:func:`prepare_loops`), a non-positive ``mean_radius`` or one too
        large for the domain, ``cv`` outside [0, 0.6], or more discs than
        ``max_discs`` or the free memory allow (``mean_radius``).
    """
    loops = prepare_loops(loops)
    n = check_parameters(loops, mean_radius, cv, max_discs)
    r0, cv = float(mean_radius), float(cv)
    rng = np.random.default_rng(seed)
    lo, hi = (b * r0 for b in _bounds(cv))
    grid = BoundaryGrid(loops, 3.0 * hi)
    x = _grain_lattice(loops, grid, n, rng)
    rho = radius_sample(len(x), min(cv * cv_boost, CV_MAX), rng)
    corners = packing_fit.sharp_corners(loops)
    rho = _small_at_corners(x, rho, corners, lo, hi, r0)
    r = _grow(x, rho, grid, r0, 0.93, grow_sweeps)
    spacing = 0.25 * lo
    pts, loop_id, _, _ = boundary_samples(loops, spacing)
    x, r = packing_fit.fit(x, r, rho * r0, grid, lambda x_, r_, s_: _mesh(x_, r_, grid, np.isfinite(s_)),
                           (pts, loop_id, spacing), lo, hi, r0, corners,
                           outer=fit_rounds, steps=fit_steps)
    for _ in range(3):                          # a long stretch may need more than one disc
        n_before = len(r)
        x, r = packing_fit.fill_boundary_gaps(x, r, grid, (pts, loop_id, spacing), lo, hi, 0.8 * hi)
        if len(r) == n_before:
            break
    r = _trim_overlaps(x, r, 0.09)
    _snap_to_boundary(x, r, grid, 0.09)
    x, r = packing_repair.fill_holes(x, r, grid, lo, hi, BOND_TOLERANCE * lo)
    packing_repair.reseat(x, r, grid, lo, hi, BOND_TOLERANCE * lo)
    s, _ = grid.signed_distance(x)
    r = np.where(s < r, np.maximum(s, 0.5 * lo), r)      # what still pokes out is made tangent
    return x, r


def _snap_to_boundary(x, r, grid, limit, reach=0.3):
    """Move discs that nearly touch the boundary onto it (x in place), unless that overlaps a neighbour.

    The fit leaves rim discs within a fraction of the bond tolerance of the
    boundary, and the overlap trim may shrink some off it; a move of at most
    ``reach`` radii along the inward normal closes that gap so the boundary
    is covered.
    """
    s, d = grid.signed_distance(x)
    gap = s - r
    move = np.flatnonzero((gap > 0) & (gap <= reach * r))
    if len(move) == 0:
        return
    old = x[move].copy()
    x[move] -= gap[move, None] * d[move]
    undo = _spoiled(x, r, grid, move, limit)
    x[move[undo]] = old[undo]
    # where the move overlapped a neighbour: shrink by the gap and move by twice the gap instead,
    # so the disc touches the boundary and its inner side stays where it was
    retry = move[undo]
    if len(retry):
        old_r = r[retry].copy()
        x[retry] -= 2.0 * gap[retry, None] * d[retry]
        r[retry] -= gap[retry]
        back = _spoiled(x, r, grid, retry, limit) | (r[retry] < 0.9 * old_r)
        x[retry[back]] = old[undo][back]
        r[retry[back]] = old_r[back]


def _spoiled(x, r, grid, ids, limit):
    """Which of the discs ``ids`` overlap a neighbour by more than ``limit`` or poke through a wall."""
    pi, pj, g = pairs_within_gap(x, r, 0.0)
    bad = -g > limit * np.minimum(r[pi], r[pj])
    out = np.isin(ids, np.concatenate([pi[bad], pj[bad]]))
    s, _ = grid.signed_distance(x[ids])
    return out | (s - r[ids] < -1e-3 * r[ids])          # pushed through another wall (corners)
