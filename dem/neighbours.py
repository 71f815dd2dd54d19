"""Cell-list neighbour search: all disc pairs closer than a gap.

Used to create bonds (gap <= tolerance, :func:`bond`) and, with a skin, to
keep the candidate list of frictional contacts (a Verlet list rebuilt when a
particle has moved more than half the skin).
"""
import numba
import numpy as np

from .assembly import BONDED


@numba.njit(parallel=True, cache=True)
def _cell_pairs(x, r, gap_max, cell, nx, ny, x0, y0):
    """Pairs (i < j) with gap |xj - xi| - ri - rj <= gap_max, sorted by (i, j)."""
    n = x.shape[0]
    ncell = nx * ny
    cid = np.empty(n, np.int64)
    for p in range(n):
        cx = min(max(int((x[p, 0] - x0) / cell), 0), nx - 1)
        cy = min(max(int((x[p, 1] - y0) / cell), 0), ny - 1)
        cid[p] = cy * nx + cx
    # counting sort of particles by cell (stable: ascending particle index)
    start = _bucket_starts(cid, ncell)
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for p in range(n):
        order[fill[cid[p]]] = p
        fill[cid[p]] += 1
    # particle data in cell order: the inner loop reads contiguous memory
    xs = np.empty((n, 2))
    rs = np.empty(n)
    for q in range(n):
        xs[q, 0] = x[order[q], 0]
        xs[q, 1] = x[order[q], 1]
        rs[q] = r[order[q]]
    # two passes over the rows of cells, each row on one thread: count, then
    # write at the row's offset (the output order does not depend on threads)
    count = np.zeros(ny + 1, np.int64)
    dummy_i = np.empty(0, np.int64)
    dummy_g = np.empty(0, np.float64)
    for cy in numba.prange(ny):
        count[cy + 1] = _scan_row(cy, nx, ny, start, xs, rs, order, gap_max, 0, dummy_i, dummy_i, dummy_g,
                                  False)
    for cy in range(ny):
        count[cy + 1] += count[cy]
    m = count[ny]
    pi = np.empty(m, np.int64)
    pj = np.empty(m, np.int64)
    gap = np.empty(m, np.float64)
    for cy in numba.prange(ny):
        _scan_row(cy, nx, ny, start, xs, rs, order, gap_max, count[cy], pi, pj, gap, True)
    return _sorted_pairs(pi, pj, gap, n)


@numba.njit(cache=True)
def _scan_row(cy, nx, ny, start, xs, rs, order, gap_max, at, pi, pj, gap, write):
    """Pairs found from the cells of row ``cy`` (half stencil); written from ``at`` if ``write``."""
    cy = np.int64(cy)             # a prange index may arrive unsigned
    m = 0
    for cx in range(nx):
        c = cy * nx + cx
        for qa in range(start[c], start[c + 1]):
            xa = xs[qa, 0]
            ya = xs[qa, 1]
            ra = rs[qa]
            # half stencil: the rest of this cell, then the E, NW, N, NE cells
            for k in range(5):
                if k == 0:
                    ex, ey, q0 = cx, cy, qa + 1
                else:
                    ex = cx + (1, -1, 0, 1)[k - 1]
                    ey = cy + (0, 1, 1, 1)[k - 1]
                    if ex < 0 or ex >= nx or ey >= ny:
                        continue
                    q0 = start[ey * nx + ex]
                e = ey * nx + ex
                for qb in range(q0, start[e + 1]):
                    dx = xs[qb, 0] - xa
                    dy = xs[qb, 1] - ya
                    reach = ra + rs[qb] + gap_max
                    d2 = dx * dx + dy * dy
                    if reach > 0.0 and d2 > reach * reach:
                        continue
                    g = np.sqrt(d2) - ra - rs[qb]
                    if g <= gap_max:
                        if write:
                            i = order[qa]
                            j = order[qb]
                            pi[at + m] = min(i, j)
                            pj[at + m] = max(i, j)
                            gap[at + m] = g
                        m += 1
    return m


@numba.njit(cache=True)
def _bucket_starts(key, nbins):
    """Offsets of a counting sort: entries with key b go to [start[b], start[b + 1])."""
    start = np.zeros(nbins + 1, np.int64)
    for k in range(key.shape[0]):
        start[key[k] + 1] += 1
    for b in range(nbins):
        start[b + 1] += start[b]
    return start


@numba.njit(cache=True)
def _sorted_pairs(pi, pj, gap, n):
    """The pairs sorted by (i, j): counting sort on i, insertion sort of each (short) run of j."""
    m = pi.shape[0]
    start = _bucket_starts(pi, n)
    fill = start[:-1].copy()
    si = np.empty(m, np.int64)
    sj = np.empty(m, np.int64)
    sg = np.empty(m, np.float64)
    for k in range(m):
        q = fill[pi[k]]
        fill[pi[k]] += 1
        si[q] = pi[k]
        sj[q] = pj[k]
        sg[q] = gap[k]
    for i in range(n):
        for q in range(start[i] + 1, start[i + 1]):
            j, g = sj[q], sg[q]
            p = q - 1
            while p >= start[i] and sj[p] > j:
                sj[p + 1] = sj[p]
                sg[p + 1] = sg[p]
                p -= 1
            sj[p + 1] = j
            sg[p + 1] = g
    return si, sj, sg


def pairs_within_gap(x, r, gap_max):
    """All pairs of discs whose gap is at most ``gap_max``.

    Parameters
    ----------
    x : (n, 2) float
        Centres [m].
    r : (n,) float
        Radii [m].
    gap_max : float
        Largest gap |x_j - x_i| - r_i - r_j accepted [m] (negative gaps,
        i.e. overlaps, always qualify).

    Returns
    -------
    pi, pj : (p,) int64
        Pair ends with ``pi < pj``, sorted by (pi, pj).
    gap : (p,) float
        The gaps [m].
    """
    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    if len(r) < 2:
        e = np.zeros(0, np.int64)
        return e, e.copy(), np.zeros(0)
    lo = x.min(axis=0)
    hi = x.max(axis=0)
    w, h = hi - lo
    # cells no smaller than the largest pair reach, and no more cells than
    # about 4 per particle (a scattered assembly must not allocate a huge grid)
    cell = max(2.0 * r.max() + max(gap_max, 0.0), np.sqrt(w * h / (4.0 * len(r) + 16.0)))
    nx = int(min(max(w / cell, 1), 4 * len(r) + 16))
    ny = int(min(max(h / cell, 1), 4 * len(r) + 16))
    cell = max(cell, w / nx, h / ny)
    return _cell_pairs(x, r, float(gap_max), float(cell), nx, ny, float(lo[0]), float(lo[1]))


def pairs_within_gap_reference(x, r, gap_max):
    """Brute-force O(n^2) numpy reference of :func:`pairs_within_gap` (tests only)."""
    d = np.linalg.norm(x[None, :, :] - x[:, None, :], axis=2) - r[:, None] - r[None, :]
    i, j = np.nonzero(np.triu(d <= gap_max, k=1))
    return i.astype(np.int64), j.astype(np.int64), d[i, j]


# ------------------------------------------------------------------ bonds
def bond(assembly, tolerance):
    """Bond every pair whose gap is within ``tolerance``; store the gaps.

    The stored initial gap g0 makes each bond force-free as generated, so the
    packing carries no stress until it is deformed.

    Parameters
    ----------
    assembly : Assembly
        Its pairs are replaced by the new bonds.
    tolerance : float
        Largest gap bonded [m] (the paper: 0.2 r_min). Overlapping pairs
        (negative gaps) are always bonded.

    Returns
    -------
    int
        Number of bonds created.
    """
    tol = float(tolerance)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tolerance: expected a finite gap >= 0 in metres, got {tolerance!r}")
    pi, pj, gap = pairs_within_gap(assembly.x, assembly.r, tol)
    assembly.pi = pi
    assembly.pj = pj
    assembly.g0 = gap
    assembly.ut = np.zeros(len(pi))
    assembly.state = np.full(len(pi), BONDED, dtype=np.int8)
    return len(pi)


def coordination_number(assembly, bonded_only=True):
    """Mean number of bonds (or bonds and touching contacts) per particle."""
    mask = assembly.state == BONDED if bonded_only else np.ones(assembly.n_pairs, bool)
    return 2.0 * np.count_nonzero(mask) / assembly.n
