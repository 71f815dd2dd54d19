"""Polygons and polygonal domains: areas, validation, point location, edge crossings, distances.

A domain is ``[outer, hole1, ...]``, each loop an (m, 2) array of vertices
[m] that closes from its last vertex back to the first (the first is not
repeated). Areas in m^2, lengths in m.
"""
import numba
import numpy as np


# ------------------------------------------------------------------ areas
def as_loop(poly, name="poly"):
    """``poly`` as a contiguous, writable (m, 2) float array; its shape checked."""
    p = np.require(np.asarray(poly, dtype=float), requirements=["C", "W"])
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"{name}: expected an (m, 2) array with m >= 3 vertices, got shape {p.shape}")
    return p


def polygon_area(poly):
    """Signed area of a closed polygon (shoelace formula) [m^2].

    Parameters
    ----------
    poly : (m, 2) array_like
        Vertices [m], the first not repeated at the end.

    Returns
    -------
    float
        Positive for a counter-clockwise loop, negative for a clockwise one.
    """
    p = as_loop(poly)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def as_loops(loops):
    """``loops`` as a list of checked (m, 2) float arrays (one array alone is one loop)."""
    if isinstance(loops, np.ndarray) and loops.ndim == 2:
        loops = [loops]
    if len(loops) == 0:
        raise ValueError("loops: expected [outer, hole, ...], got an empty list")
    return [as_loop(p, f"loops[{k}]") for k, p in enumerate(loops)]


def domain_area(loops):
    """Area of a domain ``[outer, holes...]`` [m^2] (orientation ignored)."""
    loops = as_loops(loops)
    return abs(polygon_area(loops[0])) - sum(abs(polygon_area(h)) for h in loops[1:])


# ------------------------------------------------------------------ edges
def segments(loops):
    """All edges of all loops.

    Returns
    -------
    a, b : (M, 2) float ndarrays
        Edge ends [m], loop after loop, edge k from vertex k to k + 1.
    loop_id : (M,) int64
        The loop each edge belongs to.
    """
    a = np.ascontiguousarray(np.concatenate(loops), dtype=float)
    b = np.ascontiguousarray(np.concatenate([np.roll(p, -1, axis=0) for p in loops]), dtype=float)
    lid = np.concatenate([np.full(len(p), k, np.int64) for k, p in enumerate(loops)])
    return a, b, lid


def loop_ends(loops):
    """(L, 2) int64: the index of the first and of the last edge of each loop in :func:`segments`."""
    n = np.cumsum([0] + [len(p) for p in loops])
    return np.column_stack([n[:-1], n[1:] - 1]).astype(np.int64)


# ------------------------------------------------------- point in domain
@numba.njit(cache=True)
def inside_kernel(p, a, b):
    """Whether points lie inside the domain bounded by edges (a, b): even-odd rule, ray to +x.

    Parameters
    ----------
    p : (n, 2) float64
        Points [m].
    a, b : (M, 2) float64
        Edge ends [m] (:func:`segments`).

    Returns
    -------
    (n,) bool
        A point inside a hole is outside; one exactly on an edge may fall on either side.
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


def points_in_domain(points, loops):
    """Whether points (n, 2) [m] lie inside a domain ``[outer, holes...]`` (even-odd rule); (n,) bool."""
    a, b, _ = segments(as_loops(loops))
    return inside_kernel(np.ascontiguousarray(np.asarray(points, float).reshape(-1, 2)), a, b)


def boundary_distance(points, loops):
    """Unsigned distance from points (n, 2) to the nearest edge of any loop [m], (n,)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    px, py = pts[:, 0], pts[:, 1]
    best = np.full(len(pts), np.inf)
    for a, b in zip(*segments(as_loops(loops))[:2]):
        ex, ey = b - a
        ee = ex * ex + ey * ey
        dx, dy = px - a[0], py - a[1]
        t = np.clip((dx * ex + dy * ey) / ee, 0.0, 1.0) if ee > 0 else 0.0
        dx -= t * ex
        dy -= t * ey
        np.minimum(best, dx * dx + dy * dy, out=best)
    return np.sqrt(best)


# ------------------------------------------------------- edge crossings
@numba.njit(cache=True)
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@numba.njit(cache=True)
def _on(a, b, k, px, py):
    return (min(a[k, 0], b[k, 0]) <= px <= max(a[k, 0], b[k, 0])
            and min(a[k, 1], b[k, 1]) <= py <= max(a[k, 1], b[k, 1]))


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
        First and last edge index of each loop (:func:`loop_ends`).

    Returns
    -------
    k, l : int
        Edge indices with ``k < l`` (the smallest such pair), or -1, -1.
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


def first_crossing(loops):
    """The first two non-adjacent edges of ``loops`` that meet, as (k, l), or None."""
    a, b, lid = segments(loops)
    k, l = crossing_kernel(a, b, lid, loop_ends(loops))
    return None if k < 0 else (int(k), int(l))


def is_simple(poly):
    """True if no two non-adjacent edges of the polygon meet (and it encloses an area)."""
    p = as_loop(poly)
    return first_crossing([p]) is None and polygon_area(p) != 0.0


# ------------------------------------------------------- domains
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
    hit = first_crossing(out)
    if hit is not None:
        k, l = hit
        lid = segments(out)[2]
        p, q = int(lid[k]), int(lid[l])
        first = loop_ends(out)[:, 0]
        if p == q:
            raise ValueError(f"loops[{p}]: self-intersecting polygon (its edges {k - first[p]} "
                             f"and {l - first[q]} cross)")
        raise ValueError(f"loops[{p}] and loops[{q}] intersect; holes must lie strictly inside "
                         f"the outer loop and apart from each other")
    out = [_orient(p, k) for k, p in enumerate(out)]
    for h in range(1, len(out)):
        if not points_in_domain(out[h][:1], out[:1])[0]:
            raise ValueError(f"loops[{h}]: the hole lies outside the outer loop loops[0]")
        for g in range(1, len(out)):
            if g != h and points_in_domain(out[h][:1], [out[g]])[0]:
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
