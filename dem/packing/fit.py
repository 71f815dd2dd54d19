"""Tangency fit of a disc packing: positions and radii by damped Gauss-Newton.

The regular (power) triangulation of a dense disc arrangement is the
packing's future bond network (each edge a bond, like the edges of the
background mesh in mesh-based packings). The fit solves, in the least-squares
sense, for all centres and radii at once (3 unknowns a disc, about 3 edges a
disc, so the system is nearly square and tangency can be met almost exactly):

* every triangulation edge touches: ``|x_j - x_i| - r_i - r_j = 0``;
* every rim disc touches the boundary: ``s_i - r_i = 0`` (s the distance to
  the nearest edge of the domain);
* at every sharp convex corner (interior angle < 150 deg) a chain of discs on
  the bisector touches both walls, the first of the smallest radius, each
  next one (1 + sin(a/2))/(1 - sin(a/2)) larger, until the mean radius is
  reached, so the corner is covered and not bridged by one large disc;
* no other pair overlaps and no disc protrudes (one-sided residuals, active
  when violated);
* each radius is pulled weakly towards its drawn size (keeps the
  distribution), and radii at the bounds of the distribution are held there.

Each Gauss-Newton step is one damped sparse least-squares solve (LSQR with
``damp``: a Levenberg-Marquardt step). Discs that the fit pushes against the
smallest radius while they still overlap or protrude sit in holes too small
for the distribution and are removed; boundary stretches left uncovered
recruit their nearest disc to the rim.
"""
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..neighbours import pairs_within_gap
from .lsqr import lsqr

#: weights of the overlap/protrusion and of the boundary/corner residuals against the edges'
W_HARD = 3.0
W_WALL = 30.0
#: weight of the corner chains' residuals (each chain disc has ~6 neighbours pulling)
W_CHAIN = 60.0
#: weight of the pull of each radius towards its drawn size
W_RADIUS = 0.2
#: LSQR damping (dimensionless, unknowns scaled by the mean radius); 0.3 held back the fit's long-wavelength
#: modes (a ring 30 radii thick kept sectors of coordination 4.7 and a field error of 7-12 %; 0.1: 5.5, 3-4 %),
#: 0.1 left a 5 m square (seed 1) with a boundary stretch of 5 radii uncovered
DAMP = 0.15
#: corners sharper than this get a bisector chain [rad]
CORNER_ANGLE = np.radians(150.0)
#: uncovered boundary stretches left to the gap filling rather than to another round of the fit
FEW_GAPS = 2


def sharp_corners(loops, max_angle=CORNER_ANGLE, reach=64):
    """Convex vertices sharper than ``max_angle`` of oriented loops (domain on the left).

    Returns
    -------
    list of (vertex (2,), unit bisector (2,), interior angle [rad], wall
    before (a, b), wall after (a, b)): each wall is the run of up to
    ``reach`` edges on that side of the vertex (an arc given as a polyline
    stays an arc), as segment ends (k, 2).
    """
    out = []
    for p in loops:
        m = len(p)
        e1 = p - np.roll(p, 1, axis=0)
        e2 = np.roll(p, -1, axis=0) - p
        e1 = e1 / np.linalg.norm(e1, axis=1)[:, None]
        e2 = e2 / np.linalg.norm(e2, axis=1)[:, None]
        cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        angle = np.pi - np.arctan2(cross, np.sum(e1 * e2, axis=1))
        sharp = np.flatnonzero((cross > 0) & (angle < max_angle))
        sharp_set = set(sharp.tolist())
        for k in sharp:
            n1 = np.array([-e1[k, 1], e1[k, 0]])
            n2 = np.array([-e2[k, 1], e2[k, 0]])
            b = (n1 + n2) / np.linalg.norm(n1 + n2)
            walls = []
            for step in (-1, 1):       # edges ending at vertex k, then edges starting at k
                idx = []
                for j in range(min(reach, m - 1)):
                    e = (k - 1 - j) % m if step < 0 else (k + j) % m
                    idx.append(e)
                    far_end = e if step < 0 else (e + 1) % m
                    if far_end in sharp_set:
                        break          # the wall ends at the next sharp corner
                idx = np.array(idx)
                walls.append((p[idx], p[(idx + 1) % m]))
            out.append((p[k].copy(), b, float(angle[k]), walls[0], walls[1]))
    return out


def _nearest_on(points, a, b):
    """Distance from points to the nearest of segments (a, b), and the unit direction from it."""
    e = b - a
    t = np.einsum("pkd,kd->pk", points[:, None, :] - a[None], e) / np.einsum("kd,kd->k", e, e)
    q = a[None] + np.clip(t, 0.0, 1.0)[..., None] * e[None]
    d = points[:, None, :] - q
    dist = np.linalg.norm(d, axis=2)
    k = np.argmin(dist, axis=1)
    i = np.arange(len(points))
    return dist[i, k], d[i, k] / np.maximum(dist[i, k], 1e-300)[:, None]


class _Rows:
    """Sparse residual rows collected block by block (COO triplets)."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.res = [], [], [], []
        self.m = 0

    def add(self, cols, vals, res):
        """``cols``, ``vals``: (k, c) per residual row; ``res``: (k,)."""
        k, c = cols.shape
        self.rows.append(np.repeat(np.arange(self.m, self.m + k), c))
        self.cols.append(cols.ravel())
        self.vals.append(vals.ravel())
        self.res.append(res)
        self.m += k

    def matrix(self, n_unknowns):
        j = sp.csr_matrix((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
                          shape=(self.m, n_unknowns))
        return j, np.concatenate(self.res)


def _pair_rows(rows, x, r, i, j, n, w):
    d = x[j] - x[i]
    dist = np.linalg.norm(d, axis=1)
    u = d / dist[:, None]
    one = np.ones(len(i))
    cols = np.column_stack([2 * i, 2 * i + 1, 2 * j, 2 * j + 1, 2 * n + i, 2 * n + j])
    vals = w * np.column_stack([-u[:, 0], -u[:, 1], u[:, 0], u[:, 1], -one, -one])
    rows.add(cols, vals, w * (dist - r[i] - r[j]))


def _wall_rows(rows, x, r, ids, s, normal, n, w):
    """s_i - r_i with ds/dx = normal (the inward direction)."""
    cols = np.column_stack([2 * ids, 2 * ids + 1, 2 * n + ids])
    vals = w * np.column_stack([normal[:, 0], normal[:, 1], -np.ones(len(ids))])
    rows.add(cols, vals, w * (s - r[ids]))


def chain_radii(angle, lo, r_mean, hi):
    """Radii [m] of a corner's bisector chain: from ``lo``, each (1+sin)/(1-sin) larger.

    Up to ``r_mean``; in a wedge narrower than 60 deg on to the first
    radius of at least ``r_mean`` (``hi`` caps nothing here but keeps the
    signature of the bounds).
    """
    sa = np.sin(0.5 * angle)
    growth = (1.0 + sa) / (1.0 - sa)
    out = [lo]
    if angle < np.radians(60.0):      # narrow wedge: on to the first disc of at least the mean size
        while out[-1] < r_mean:
            out.append(out[-1] * growth)
    else:
        while out[-1] * growth <= r_mean:
            out.append(out[-1] * growth)
    return np.array(out)


def chain_centres(corner, lo, r_mean, hi):
    """Ideal centres (k, 2) [m] and radii (k,) of a corner's chain (discs touching both walls)."""
    v, b, angle = corner[:3]
    rho = chain_radii(angle, lo, r_mean, hi)
    return v + b * (rho / np.sin(0.5 * angle))[:, None], rho


def _corner_rows(rows, x, r, corners, lo, hi, r_mean, n):
    """Rows of the corner chains; returns the mask of the chain discs."""
    taken = np.zeros(len(r), bool)
    for corner in corners:
        _, _, _, before, after = corner
        for ideal, rho in zip(*chain_centres(corner, lo, r_mean, hi)):
            dist = np.linalg.norm(x - ideal, axis=1)
            dist[taken] = np.inf
            c = int(np.argmin(dist))
            taken[c] = True
            for wall in (before, after):          # touch both walls
                s, u = _nearest_on(x[c:c + 1], *wall)
                _wall_rows(rows, x, r, np.array([c]), s, u, n, W_CHAIN)
            rows.add(np.array([[2 * n + c]]), np.array([[W_CHAIN]]), np.array([W_CHAIN * (r[c] - rho)]))
        # near a corner a disc may poke through the wall that is not its nearest: both walls, one-sided
        v, angle = corner[0], corner[2]
        near = np.flatnonzero(np.linalg.norm(x - v, axis=1) < 4.0 * r.max() / np.sin(0.5 * angle))
        for wall in (before, after):
            s, u = _nearest_on(x[near], *wall)
            out = s - r[near] < 0.0
            _wall_rows(rows, x, r, near[out], s[out], u[out], n, W_HARD)
    return taken


def uncovered_runs(x, r, pts, loop_id, tolerance, limit, spacing):
    """Boundary stretches longer than ``limit`` with no disc within ``tolerance``.

    ``pts`` are boundary samples ``spacing`` apart, loop by loop in order.

    Returns
    -------
    runs : list of (k,) int arrays
        Sample indices of each run.
    owner : (q,) int array
        The disc whose surface is nearest to each sample.
    """
    k = min(8, len(r))
    dist, idx = cKDTree(x).query(pts, k=k)
    surf = dist - r[idx]
    best = np.argmin(surf, axis=1)
    gap = surf[np.arange(len(pts)), best]
    owner = idx[np.arange(len(pts)), best]
    runs = []
    for loop in np.unique(loop_id):
        sel = np.flatnonzero(loop_id == loop)
        unc = gap[sel] > tolerance
        if not unc.any():
            continue
        if unc.all():
            runs.append(sel)
            continue
        shift = int(np.argmin(unc))                     # start the cycle on a covered sample
        u = np.roll(unc, -shift)
        edges = np.diff(np.concatenate([[0], u.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if (b - a + 1) * spacing > limit:
                runs.append(sel[(np.arange(a, b) + shift) % len(sel)])
    return runs, owner


def uncovered_owners(x, r, pts, loop_id, tolerance, limit, spacing):
    """Discs nearest to the boundary stretches that :func:`uncovered_runs` finds."""
    runs, owner = uncovered_runs(x, r, pts, loop_id, tolerance, limit, spacing)
    if not runs:
        return np.zeros(0, np.int64)
    return np.unique(owner[np.concatenate(runs)])


def fill_boundary_gaps(x, r, grid, samples, lo, hi, limit, overlap=0.09):
    """Insert a disc touching the boundary in each stretch left uncovered.

    At the middle of each uncovered stretch longer than ``limit``, the
    largest disc in [lo, hi] that touches the boundary there and overlaps no
    neighbour by more than ``overlap`` times the smaller radius is added
    (none where even ``lo`` does not fit).

    Returns
    -------
    x, r : ndarray
        With the inserted discs appended.
    """
    pts, loop_id, spacing = samples
    runs, _ = uncovered_runs(x, r, pts, loop_id, 0.2 * lo, limit, spacing)
    if not runs:
        return x, r
    tree = cKDTree(x)
    rho = np.geomspace(hi, lo, 24)                       # candidate radii, largest first
    new_x, new_r = [], []
    for run in runs:
        best = None
        for f in (0.5, 0.35, 0.65, 0.2, 0.8, 0.1, 0.9):      # where along the stretch
            p = pts[run[int(f * (len(run) - 1))]]
            _, q = tree.query(p)
            u = x[q] - p
            _, inward = grid.signed_distance((p + 1e-3 * r[q] * u / np.linalg.norm(u))[None, :])
            c = p + rho[:, None] * inward[0]
            s, _ = grid.signed_distance(c)
            ok = s >= rho * (1 - 1e-6)
            near = np.asarray(tree.query_ball_point(p, 2 * hi + r.max()), dtype=np.int64)
            if len(near):
                d = np.linalg.norm(x[near][None, :, :] - c[:, None, :], axis=2) - rho[:, None] - r[near]
                ok &= ~np.any(-d > overlap * np.minimum(rho[:, None], r[near]), axis=1)
            if np.any(ok):
                k = int(np.argmax(ok))                           # the largest disc that fits there
                if best is None or rho[k] > best[1]:
                    best = (c[k], rho[k])
                if k == 0:
                    break
        if best is not None:
            new_x.append(best[0])
            new_r.append(best[1])
    if not new_x:
        return x, r
    return np.ascontiguousarray(np.vstack([x, new_x])), np.concatenate([r, new_r])


def fit(x, r, target, grid, mesh, boundary_samples, lo, hi, r_mean, corners,
        outer=3, steps=2, iterations=100, extra=3):
    """Fit centres and radii so that triangulation neighbours touch (see module docstring).

    Parameters
    ----------
    x : (n, 2) float
        Centres [m] of a dense arrangement inside the domain.
    r : (n,) float
        Radii [m].
    target : (n,) float
        Drawn radii [m] the radii are pulled towards.
    grid : object
        ``grid.signed_distance(x) -> (s, inward direction)`` of the domain.
    mesh : callable
        ``mesh(x, r, s) -> (ei, ej, rim)``: triangulation edges and rim discs.
    boundary_samples : (pts (q, 2), loop id (q,), spacing)
        Points along the boundary, for the coverage check.
    lo, hi : float
        Bounds of the radii [m].
    r_mean : float
        Requested mean radius [m].
    corners : list
        :func:`sharp_corners` of the domain.
    outer, steps, iterations : int
        Re-triangulations, Gauss-Newton steps per triangulation, LSQR
        iterations per step.
    extra : int
        Further re-triangulations allowed while discs are still removed or
        boundary stretches uncovered.

    Returns
    -------
    x, r : ndarray
        The fitted discs (fewer than given where discs were removed).
    """
    x = np.ascontiguousarray(x, dtype=float).copy()
    r = np.asarray(r, dtype=float).copy()
    target = np.asarray(target, dtype=float).copy()
    pts, loop_id, spacing = boundary_samples
    tol = 0.2 * lo
    # discs recruited for uncovered stretches: each touches the boundary at its stretch
    f_id, f_p, f_n = np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2))
    last_runs, idle = np.inf, 0
    for k in range(outer + extra):
        s, _ = grid.signed_distance(x)
        ei, ej, rim = mesh(x, r, s)
        rim = np.setdiff1d(rim[s[rim] - r[rim] <= 2.0 * r[rim]], f_id)
        for _ in range(steps):
            x, r, chain = _step(x, r, target, grid, ei, ej, rim, lo, hi, r_mean, corners, iterations,
                                (f_id, f_p, f_n))
        keep = _removable(x, r, grid, lo) | chain
        if not np.all(keep):
            new_index = np.cumsum(keep) - 1
            ok = keep[f_id]
            f_id, f_p, f_n = new_index[f_id[ok]], f_p[ok], f_n[ok]
            x, r, target = np.ascontiguousarray(x[keep]), r[keep], target[keep]
        runs, owner = uncovered_runs(x, r, pts, loop_id, tol, 1.2 * hi, spacing)
        idle = idle + 1 if len(runs) >= last_runs else 0
        stuck = idle >= 2                        # recruiting covered nothing more twice: leave it to the filling
        last_runs = len(runs)
        if k >= outer - 1 and np.all(keep) and (len(runs) <= FEW_GAPS or stuck):
            break                     # nothing removed, (almost) covered: the gap filling does the rest
        for run in runs:
            mid = run[len(run) // 2]
            o = owner[mid]
            if o in f_id:
                continue
            u = x[o] - pts[mid]
            probe = pts[mid] + 1e-3 * r[o] * u / np.linalg.norm(u)     # just inside: a clear normal
            _, inward = grid.signed_distance(probe[None, :])
            f_id = np.append(f_id, o)
            f_p = np.vstack([f_p, pts[mid]])
            f_n = np.vstack([f_n, inward])
    return x, r


def _step(x, r, target, grid, ei, ej, rim, lo, hi, r_mean, corners, iterations, recruited):
    n = len(r)
    s, direction = grid.signed_distance(x)
    rows = _Rows()
    _pair_rows(rows, x, r, ei, ej, n, 1.0)
    _wall_rows(rows, x, r, rim, s[rim], direction[rim], n, W_WALL)
    f_id, f_p, f_n = recruited                 # touch the boundary at their stretch's point
    if len(f_id):
        _wall_rows(rows, x, r, f_id, np.einsum("kd,kd->k", x[f_id] - f_p, f_n), f_n, n, W_WALL)
    rows.add((2 * n + np.arange(n))[:, None], np.full((n, 1), W_RADIUS), W_RADIUS * (r - target))
    pi, pj, _ = pairs_within_gap(x, r, 0.0)                       # overlapping pairs ...
    other = ~_sorted_member(pi * n + pj, np.sort(ei * n + ej, kind="stable"))   # ... that are not edges
    _pair_rows(rows, x, r, pi[other], pj[other], n, W_HARD)
    out = np.setdiff1d(np.flatnonzero(s - r < 0), np.union1d(rim, f_id))   # protruding discs
    _wall_rows(rows, x, r, out, s[out], direction[out], n, W_HARD)
    chain = _corner_rows(rows, x, r, corners, lo, hi, r_mean, n)
    jac, res = rows.matrix(3 * n)
    free = np.ones(3 * n)
    held = ((r >= hi * (1 - 1e-9)) | (r <= lo * (1 + 1e-9))) & ~chain     # radii held at their bounds
    free[2 * n:][held] = 0.0
    # unknowns and residuals in units of the mean radius: the Jacobian is dimensionless as it is
    step = lsqr(jac @ sp.diags(free), -res / r_mean, damp=DAMP, atol=1e-6, btol=1e-6,
                iter_lim=iterations)[0] * r_mean * free
    x = x + step[:2 * n].reshape(n, 2)
    r = np.clip(r + step[2 * n:], lo, hi)
    return x, r, chain


def _sorted_member(keys, sorted_keys):
    """``np.isin(keys, sorted_keys)`` for ascending ``sorted_keys``: a binary search (isin sorted both,
    13 % of a 500 000-disc packing)."""
    if len(sorted_keys) == 0:
        return np.zeros(len(keys), bool)
    pos = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[pos] == keys


def _removable(x, r, grid, lo):
    """Mask of discs to keep: drop those held at the smallest radius that still overlap or protrude."""
    floor = r <= lo * (1 + 1e-9)
    if not np.any(r > lo * (1 + 1e-9)):
        return np.ones(len(r), bool)     # equal discs (cv = 0): no floor to be pinned against
    pi, pj, gap = pairs_within_gap(x, r, 0.0)
    bad = np.zeros(len(r), bool)
    deep = -gap > 0.05 * np.minimum(r[pi], r[pj])
    bad[pi[deep & floor[pi]]] = True
    bad[pj[deep & floor[pj]]] = True
    s, _ = grid.signed_distance(x)
    bad |= floor & (r - s > 0.02 * r)
    return ~bad
