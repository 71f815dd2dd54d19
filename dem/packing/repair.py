"""Repair of what the tangency fit leaves loose: holes refilled, loose discs re-seated.

The tangency fit (:mod:`dem.packing.fit`) minimises the gaps of all
triangulation edges at once; where a local arrangement cannot close (a rim
stretch beside a wall, the seam between two lattice grains) it leaves a few
discs touching fewer than three neighbours. Such a disc takes no load once
bonded, and the stress arches around it: a soft patch several discs across.

:func:`reseat` finds every disc with fewer than three supports (neighbours
within the bond tolerance, and the boundary) and moves and resizes it to the
circle tangent to three of its nearest supports (Apollonius' problem, solved
by Newton's method for all candidates at once): the nearest such circle
with a radius in [lo, hi] that overlaps and protrudes nowhere. Discs with no
such circle stay as they are. :func:`fill_holes` first puts a disc, tangent
to its three supports, into every interstice (a regular triangle of the
discs, or the gap between two rim discs and the boundary) that holds one of
at least the smallest radius.
"""
from itertools import combinations

import numpy as np

from ..neighbours import pairs_within_gap
from .triangles import regular_triangles

#: supports considered per loose disc (the nearest ones), of which three are chosen
N_SUPPORTS = 6
NEWTON_STEPS = 12


def contact_counts(x, r, grid, tolerance):
    """Supports of each disc: neighbours with gap <= ``tolerance``, plus 1 if the boundary is that near."""
    pi, pj, _ = pairs_within_gap(x, r, tolerance)
    count = np.bincount(pi, minlength=len(r)) + np.bincount(pj, minlength=len(r))
    s, _ = grid.signed_distance(x)
    return count + (s - r <= tolerance)


def _candidates(x, r, grid, loose, reach):
    """Support sets (m, 3) per candidate (disc id, or -1 for the boundary) and the loose disc of each."""
    pi, pj, gap = pairs_within_gap(x, r, reach)
    s, _ = grid.signed_distance(x[loose])
    owner, sets = [], []
    for k, i in enumerate(loose):
        m_i, m_j = pi == i, pj == i
        nb = np.concatenate([pj[m_i], pi[m_j]])
        g = np.concatenate([gap[m_i], gap[m_j]])
        order = np.argsort(g, kind="stable")
        supports = list(nb[order][:N_SUPPORTS])
        if s[k] - r[i] <= reach:
            supports = [-1] + supports[:N_SUPPORTS - 1]
        for c in combinations(supports, 3):
            owner.append(i)
            sets.append(c)
    return np.array(owner, np.int64), np.array(sets, np.int64).reshape(-1, 3)


def tangent_circles(x, r, grid, sets, c, rho):
    """Circles tangent to each set of three supports, by Newton's method from ``(c, rho)``.

    Parameters
    ----------
    x, r : (n, 2), (n,) ndarray
        Discs [m].
    grid : dem.packing.boundary.BoundaryGrid
        The boundary (support ``-1``: tangent from inside, ``s(c) = rho``).
    sets : (m, 3) int
        Disc ids (externally tangent: ``|c - x_k| = rho + r_k``) or -1.
    c, rho : (m, 2), (m,) ndarray
        Start points and radii [m]; the solution nearest the start is found.

    Returns
    -------
    c, rho : ndarray
    converged : (m,) bool
        Residuals below 1e-6 of the start radius.
    """
    c, rho = np.array(c, float), np.array(rho, float)
    owner = np.arange(len(rho))
    wall = sets < 0
    k = np.where(wall, 0, sets)
    scale = rho.copy()
    res = np.full((len(owner), 3), np.inf)
    for _ in range(NEWTON_STEPS):
        d = c[:, None, :] - x[k]                                 # (m, 3, 2)
        dist = np.linalg.norm(d, axis=2)
        res = dist - rho[:, None] - r[k]
        grad = d / np.maximum(dist, 1e-300)[..., None]
        if np.any(wall):
            sw, dw = grid.signed_distance(c)
            sw = np.where(np.isfinite(sw), sw, 1e30)
            res = np.where(wall, (sw - rho)[:, None], res)
            grad = np.where(wall[..., None], dw[:, None, :], grad)
        jac = np.concatenate([grad, -np.ones((len(owner), 3, 1))], axis=2)
        ok = np.abs(np.linalg.det(jac)) > 1e-12
        step = np.zeros((len(owner), 3))
        step[ok] = np.linalg.solve(jac[ok], -res[ok][..., None])[..., 0]
        limit = 0.5 * scale
        big = np.abs(step).max(axis=1) > limit
        step[big] *= (limit[big] / np.abs(step[big]).max(axis=1))[:, None]
        c = c + step[:, :2]
        rho = rho + step[:, 2]
    converged = np.all(np.abs(res) <= 1e-6 * scale[:, None], axis=1) & np.isfinite(rho)
    return c, rho, converged


def _admissible(x, r, grid, owner, c, rho, lo, hi, tolerance, limit):
    """Radius in [lo, hi], no protrusion, no overlap beyond ``limit``; and the support count after."""
    ok = (rho >= lo) & (rho <= hi)
    s, _ = grid.signed_distance(c)
    ok &= s >= rho * (1.0 - 1e-9)
    support = (s - rho <= tolerance).astype(np.int64)
    from scipy.spatial import cKDTree
    tree = cKDTree(x)
    reach = rho + r.max() + tolerance
    for m in np.flatnonzero(ok):
        near = np.asarray(tree.query_ball_point(c[m], reach[m]), np.int64)
        near = near[near != owner[m]]
        gap = np.linalg.norm(x[near] - c[m], axis=1) - r[near] - rho[m]
        if np.any(-gap > limit * np.minimum(r[near], rho[m])):
            ok[m] = False
            continue
        support[m] += int(np.count_nonzero(gap <= tolerance))
    return ok, support


def reseat(x, r, grid, lo, hi, tolerance, limit=0.02, passes=3):
    """Move and resize the discs with fewer than three supports onto three (x, r in place).

    Parameters
    ----------
    x : (n, 2) ndarray
        Centres [m], changed in place.
    r : (n,) ndarray
        Radii [m], changed in place.
    grid : dem.packing.boundary.BoundaryGrid
        The domain's boundary.
    lo, hi : float
        Radius bounds of the packing [m].
    tolerance : float
        Gap counted as a support [m] (the bond tolerance).
    limit : float
        Largest overlap a re-seated disc may make, in units of the smaller radius.
    passes : int
        Rounds (a re-seated disc can support a neighbour in the next).

    Returns
    -------
    int
        Number of discs re-seated.
    """
    moved = 0
    for _ in range(passes):
        count = contact_counts(x, r, grid, tolerance)
        loose = np.flatnonzero(count < 3)
        if len(loose) == 0:
            break
        owner, sets = _candidates(x, r, grid, loose, reach=0.5 * (lo + hi))
        if len(owner) == 0:
            break
        c, rho, conv = tangent_circles(x, r, grid, sets, x[owner], r[owner])
        ok, support = _admissible(x, r, grid, owner, c, rho, lo, hi, tolerance, limit)
        ok &= conv & (support >= 3)
        done = np.zeros(len(r), bool)
        old_x, old_r = x.copy(), r.copy()
        shift = np.linalg.norm(c - x[owner], axis=1) + np.abs(rho - r[owner])
        for m in np.flatnonzero(ok)[np.argsort(shift[ok], kind="stable")]:
            i = owner[m]
            if not done[i]:
                x[i], r[i] = c[m], rho[m]
                done[i] = True
        # two loose neighbours re-seated in the same pass may now overlap: put those back
        while True:
            pi, pj, gap = pairs_within_gap(x, r, 0.0)
            bad = (-gap > limit * np.minimum(r[pi], r[pj])) & (done[pi] | done[pj])
            if not np.any(bad):
                break
            back = np.unique(np.concatenate([pi[bad][done[pi[bad]]], pj[bad][done[pj[bad]]]]))
            x[back], r[back] = old_x[back], old_r[back]
            done[back] = False
        moved += int(done.sum())
        if not np.any(done):
            break
    return moved


def _hole_candidates(x, r, grid, lo):
    """Support sets of interstices that may hold a disc of radius ``lo``: triangles and rim pairs."""

    tri = regular_triangles(x, r)
    ends = [(0, 1), (1, 2), (2, 0)]
    gaps = np.stack([np.linalg.norm(x[tri[:, a]] - x[tri[:, b]], axis=1) - r[tri[:, a]] - r[tri[:, b]]
                     for a, b in ends], axis=1)
    tri = tri[np.max(gaps, axis=1) > lo]
    w = r[tri]
    start = np.einsum("mk,mkd->md", w, x[tri]) / w.sum(axis=1)[:, None]
    pi, pj, gap = pairs_within_gap(x, r, 2.0 * (lo + r.max()))
    s, _ = grid.signed_distance(x)
    rim = s - r <= lo
    pair = rim[pi] & rim[pj] & (gap > lo)
    pi, pj = pi[pair], pj[pair]
    sets = np.vstack([tri, np.column_stack([np.full(len(pi), -1), pi, pj])]).astype(np.int64)
    start = np.vstack([start, 0.5 * (x[pi] + x[pj])])
    return sets, start


def fill_holes(x, r, grid, lo, hi, tolerance, limit=0.02):
    """Add a disc to every interstice that holds one of radius >= ``lo``, tangent to its three supports.

    Interstices are the regular triangles of the discs and the gaps between
    two rim discs and the boundary. A defect (a cage too large for the disc
    in it, a seam between lattice grains) shows as such a hole; an ordinary
    interstice of a dense packing holds a disc of about 0.15 radii only.

    Returns
    -------
    x, r : ndarray
        With the inserted discs appended (radius clipped to ``hi``).
    """
    sets, start = _hole_candidates(x, r, grid, lo)
    if len(sets) == 0:
        return x, r
    c, rho, conv = tangent_circles(x, r, grid, sets, start, np.full(len(sets), lo))
    rho = np.minimum(rho, hi)
    ok, _ = _admissible(x, r, grid, np.full(len(sets), -1), c, rho, lo, hi, tolerance, limit)
    ok &= conv
    new_c, new_r = [], []
    for m in np.flatnonzero(ok)[np.argsort(-rho[ok], kind="stable")]:       # largest holes first
        if new_c:
            d = np.linalg.norm(np.asarray(new_c) - c[m], axis=1) - np.asarray(new_r) - rho[m]
            if np.any(-d > limit * np.minimum(np.asarray(new_r), rho[m])):
                continue
        new_c.append(c[m])
        new_r.append(rho[m])
    if not new_c:
        return x, r
    return np.ascontiguousarray(np.vstack([x, new_c])), np.concatenate([r, new_r])

