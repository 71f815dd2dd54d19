"""Signed distances to a domain's boundary on a grid of edges, for the discs near the walls."""
import numba
import numpy as np

from geometry import loop_ends, segments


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
        a, b, lid = segments(loops)
        self.a, self.b, self.cell, self.loop_id = a, b, float(cell), lid
        self._samples = None
        e = b - a
        ln = np.linalg.norm(e, axis=1)
        self.normal = np.column_stack([-e[:, 1], e[:, 0]]) / ln[:, None]   # inward (left)
        first = loop_ends(loops)[:, 0]
        prev = np.concatenate([np.roll(np.arange(len(p)), 1) + first[k] for k, p in enumerate(loops)])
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

    def loop_of(self, x):
        """(n,) int: the loop (0 the outer boundary, 1... the holes) nearest each point (to ``cell / 8``)."""
        from scipy.spatial import cKDTree

        if self._samples is None:
            e = self.b - self.a
            k = np.maximum(np.ceil(np.linalg.norm(e, axis=1) / (self.cell / 8.0)).astype(np.int64), 1)
            seg = np.repeat(np.arange(len(k)), k)
            t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
            self._samples = (cKDTree(self.a[seg] + t[:, None] * e[seg]), self.loop_id[seg])
        tree, lid = self._samples
        return lid[tree.query(np.asarray(x, float).reshape(-1, 2))[1]]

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

def push_inside(x, r, grid):
    """Move protruding discs back inside (in place); return the signed distances and directions."""
    s, d = grid.signed_distance(x)
    out = s < r
    x[out] += (r[out] - s[out])[:, None] * d[out]
    s[out] = r[out]
    return s, d
