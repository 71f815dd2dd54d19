"""Wall rows: in thin zones the start of a packing is rows parallel to the walls.

A polycrystalline lattice cut by two walls a few tens of radii apart fits
neither: the tangency fit drags the discs nearest each wall onto it, the rows
that form have no whole number of rows across the zone, and what is left
over ends as gaps across the zone and overlaps along it. A ring 15 mean radii
thick came out with 0.44 of its bond orientation tensor across the ring
instead of 0.5 (bonds along it closed, across it open) and RVE stresses 12 %
high along the ring and 12 % low across it. Rows that follow each wall at the
lattice's own spacing start the fit where it has to end.

Each row is the wall's loop offset inward by ``(1/2 + k sqrt(3)/2) h``
(``h`` the lattice spacing), sampled every ``h`` along its own length (odd
rows shifted by ``h/2``). A row's points nearer another wall than the row's
depth are dropped, so rows from opposite walls meet in the middle of a thin
zone and at convex corners the rows of the two walls do not cross. Rows
beyond :data:`WALL_ROWS` are kept only where the zone is thin: where the
point :data:`THIN_ROWS` rows deep along the wall's normal lies nearer another
wall that faces this one (:data:`FACING`; in a wedge sharper than 60 degrees,
too). Elsewhere the polycrystalline lattice stays.
"""
import numpy as np
from scipy.spatial import cKDTree

from geometry import inside_kernel

from .boundary import BoundaryGrid

#: rows along every wall: none (four rows everywhere lowered the CVs of the paper's shapes but raised the
#: field error of a tall geostatic zone 62 radii wide from 2.7 % to 3.7 %, mean of seven seeds) ...
WALL_ROWS = 0
#: ... but where the zone is thinner than twice this many rows' depth, rows until they meet
THIN_ROWS = 10
#: a wall faces another if their inward normals make more than 120 degrees (cos < -0.5): a strip, a ring,
#: a wedge sharper than 60 degrees; the two walls of a blunter corner do not (rows there spoiled the
#: hand-over at the corner nodes of an octagonal zone: nodal rms 0.028 -> 0.062)
FACING = -0.5
#: points of different rows (or of a row and the lattice) closer than this fraction of h: the later goes
MIN_SPACING = 0.85


def offset_path(loop, d, fine):
    """Points of an oriented loop (domain on the left) offset inward by ``d`` [m], in order, ``fine`` apart.

    At reflex vertices (where the offset edges part) an arc of radius ``d``
    about the vertex joins them; at convex vertices the offset edges cross
    and the caller drops what lies nearer the other wall.

    Returns
    -------
    points, normals : (k, 2) ndarray
        The offset points [m] and the unit direction each was offset along
        (its wall point is ``points - d normals``).
    """
    p = np.asarray(loop, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    ln = np.linalg.norm(e, axis=1)
    nrm = np.column_stack([-e[:, 1], e[:, 0]]) / ln[:, None]
    prev = np.roll(nrm, 1, axis=0)
    turn = prev[:, 0] * nrm[:, 1] - prev[:, 1] * nrm[:, 0]
    out, dirs = [], []
    for k in range(len(p)):
        if turn[k] < -1e-12:                       # reflex vertex: the offset edges part
            a0 = np.arctan2(prev[k, 1], prev[k, 0])
            da = (np.arctan2(nrm[k, 1], nrm[k, 0]) - a0 + np.pi) % (2.0 * np.pi) - np.pi
            m = max(int(np.ceil(abs(da) * d / fine)), 1)
            ang = a0 + da * np.arange(m) / m            # from the previous edge's offset end
            u = np.column_stack([np.cos(ang), np.sin(ang)])
            out.append(p[k] + d * u)
            dirs.append(u)
        m = max(int(np.ceil(ln[k] / fine)), 1)
        out.append(p[k] + (np.arange(m) / m)[:, None] * e[k] + d * nrm[k])
        dirs.append(np.repeat(nrm[k:k + 1], m, axis=0))
    return np.vstack(out), np.vstack(dirs)


def pick_along(path, ok, h, shift):
    """Indices of points ``h`` apart along the kept stretches of a closed path.

    Each stretch of consecutive ``ok`` points starts with a point ``shift``
    [m] in (or at its start when ``shift`` is 0); a stretch shorter than that
    gets none. If every point is kept the path is one closed stretch.
    """
    seg = np.linalg.norm(np.roll(path, -1, axis=0) - path, axis=1)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return idx
    if len(idx) == len(path):
        arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        total = arc[-1] + seg[-1]
        count = max(int(np.floor(total / h + 1e-9)), 1)
        spacing = total / count                       # a closed row: an even spacing all round
        want = shift % spacing + spacing * np.arange(count)
        return np.unique(np.clip(np.searchsorted(arc, want), 0, len(path) - 1))
    starts = idx[np.concatenate([[True], np.diff(idx) > 1])]
    stretch = np.cumsum(np.isin(idx, starts)) - 1
    arc = np.cumsum(seg[idx]) - seg[idx]
    arc = arc - arc[np.searchsorted(idx, starts)][stretch]          # arc from the stretch's start
    level = np.floor((arc - shift) / h + 1e-9)
    first = np.concatenate([[True], (np.diff(level) > 0) | (np.diff(stretch) > 0)])
    return idx[first & (level >= 0)]


def wall_rows(loops, h, rows=WALL_ROWS, thin_rows=THIN_ROWS, fine=None):
    """Row points along every wall of a domain, row after row.

    Parameters
    ----------
    loops : list of (m, 2) ndarray
        Oriented loops (:func:`geometry.prepare_loops`).
    h : float
        Lattice spacing [m].
    rows : int
        Rows per wall.
    thin_rows : int
        Rows per wall where the zone is thin: where the point ``thin_rows``
        rows deep along a wall's normal lies nearer another wall facing this
        one, the rows go on (up to ``thin_rows``) until they meet those of
        the other wall.

    Returns
    -------
    list of (k, 2) ndarray
        One array per row and loop: row 0 of every loop, then row 1, ...
    """
    fine = h / 16.0 if fine is None else fine
    reach = row_depth(max(rows, thin_rows), h) + 0.5 * h
    grid = BoundaryGrid(loops, reach + h)
    out = []
    for k in range(max(rows, thin_rows)):
        d = row_depth(k + 1, h)
        for p in loops:
            path, normal = offset_path(p, d, fine)
            path = np.ascontiguousarray(path)
            s, _ = grid.signed_distance(path)
            ok = (s >= d - 1e-3 * h) & inside_kernel(path, grid.a, grid.b)
            if k >= rows:                          # deeper rows only where the zone is thin
                probe = np.ascontiguousarray(path + (reach - d) * normal)
                s_probe, away = grid.signed_distance(probe)
                # ... across from a wall that faces this one (not the other wall of a corner)
                ok &= (s_probe < reach * (1.0 - 1e-3)) & (np.sum(away * normal, axis=1) < FACING)
            out.append(path[pick_along(path, ok, h, 0.5 * h * (k % 2))])
    return out


def row_depth(k, h):
    """Distance [m] of the k-th row's centres from the wall (k = 1 the first row)."""
    return 0.5 * h + (k - 1) * 0.5 * np.sqrt(3.0) * h


def thin_out(blocks, dmin):
    """Concatenate point blocks, dropping points closer than ``dmin`` [m] to an earlier one.

    Earlier blocks win; within a block (all but the last, which is taken as
    it is against the earlier ones) the earlier point wins.
    """
    keep = np.zeros((0, 2))
    for i, b in enumerate(blocks):
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        if len(keep) and len(b):
            b = b[cKDTree(keep).query(b)[0] >= dmin]
        if i < len(blocks) - 1 and len(b) > 1:
            pairs = cKDTree(b).query_pairs(dmin, output_type="ndarray")
            drop = np.zeros(len(b), bool)
            for a, c in pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]:
                if not drop[a]:
                    drop[c] = True
            b = b[~drop]
        keep = np.vstack([keep, b])
    return keep


def with_wall_rows(lattice, loops, grid, h, rng, rows=WALL_ROWS, thin_rows=THIN_ROWS):
    """Replace a start lattice's points near the walls by wall rows; returns the points in row order.

    Parameters
    ----------
    lattice : (k, 2) ndarray
        Points of a start lattice of spacing ``h`` [m] inside the domain.
    loops : list of (m, 2) ndarray
        Oriented loops.
    grid : BoundaryGrid
        The domain's grid (for the inside test).
    h : float
        Lattice spacing [m].
    rng : numpy.random.Generator
        Jitters the row points by up to ``h/20``.
    rows, thin_rows : int
        As for :func:`wall_rows`.

    Returns
    -------
    (q, 2) ndarray
        The rows, then the lattice points farther than ``MIN_SPACING h``
        from every row point (and, with ``rows``, deeper than the rows), in
        bands of ``4 h`` (memory locality). The lattice itself where no
        row is laid.
    """
    row_pts = thin_out(wall_rows(loops, h, rows, thin_rows), MIN_SPACING * h)
    if len(row_pts) == 0:
        return lattice
    if rows > 0:
        deep = BoundaryGrid(loops, row_depth(rows, h) + h)
        s, _ = deep.signed_distance(lattice)
        inner = lattice[~(s < row_depth(rows, h) + 0.5 * h)]
    else:
        inner = lattice
    row_pts = row_pts + rng.uniform(-0.05 * h, 0.05 * h, row_pts.shape)
    if len(row_pts) and len(inner):
        inner = inner[cKDTree(row_pts).query(inner)[0] >= MIN_SPACING * h]
    p = np.vstack([row_pts, inner])
    p = p[inside_kernel(np.ascontiguousarray(p), grid.a, grid.b)]
    lo = grid.a.min(0)
    order = np.lexsort((p[:, 0], np.floor((p[:, 1] - lo[1]) / (4.0 * h))))   # rows: memory locality
    return np.ascontiguousarray(p[order])
