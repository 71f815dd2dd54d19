"""A fill-reducing order of a particle network for its sparse factorisation: geometric nested dissection.

The network of a 2D packing is planar-like; cut it in two at the median of
its longer extent, put the particles of one side that are bonded across the
cut (the separator) last, and do the same in each half, down to
:data:`LEAF` particles. Factorised in that order (post-order: left half,
right half, separator) the fill of a 2D network grows as N log N, where
column orderings of the unsymmetric kind (COLAMD) fill much faster. Every
level is done for all its parts at once with array operations, and the order
depends only on the positions and the pairs (deterministic).
"""
import numpy as np

#: the largest part left unsplit
LEAF = 48
#: the deepest split (3**DEPTH keys fit int64; 2**DEPTH LEAF particles is far beyond any machine)
DEPTH = 38


def nested_dissection(x, pi, pj, leaf=LEAF):
    """The particles in nested-dissection order, (n,) int64 (a permutation of ``range(n)``).

    Parameters
    ----------
    x : (n, 2) float
        Positions [m].
    pi, pj : (p,) int
        The pairs that couple particles (bonds, contacts carrying force).
    leaf : int
        Parts of at most this many particles are not split.
    """
    x = np.asarray(x, float)
    n = len(x)
    pi, pj = np.asarray(pi, np.int64), np.asarray(pj, np.int64)
    part = np.zeros(n, np.int64)                 # the part each particle is in (-1: placed in a separator)
    key = np.zeros(n, np.int64)                  # base-3 digits of the path: 0 left, 1 right, 2 separator
    for depth in range(DEPTH):
        live = np.flatnonzero(part >= 0)
        if len(live) == 0:
            break
        labels, size = np.unique(part[live], return_counts=True)
        big = labels[size > leaf]
        if len(big) == 0:
            break
        weight = 3 ** (DEPTH - 1 - depth)
        side = _halves(x, part, live, big)       # 0 / 1 for particles of split parts, -1 otherwise
        split = side >= 0
        sep = _separator(pi, pj, part, side)
        key[split] += np.where(sep[split], 2, side[split]) * weight
        part[sep] = -1
        keep = split & ~sep
        part[keep] = 2 * part[keep] + side[keep]
        done = (part >= 0) & ~split              # parts already small: leave them
        part[done] = -2 - part[done]             # out of the remaining levels (negative, not -1)
    return np.lexsort((np.arange(n), key))


def _halves(x, part, live, big):
    """Side (0 / 1) of each particle of the parts ``big`` about the median of the part's longer extent."""
    n = len(part)
    side = np.full(n, -1, np.int64)
    members = live[np.isin(part[live], big)]
    if len(members) == 0:
        return side
    order = members[np.argsort(part[members], kind="stable")]
    labels, first, count = np.unique(part[order], return_index=True, return_counts=True)
    lo = np.minimum.reduceat(x[order], first, axis=0)
    hi = np.maximum.reduceat(x[order], first, axis=0)
    axis = np.argmax(hi - lo, axis=1)
    coord = x[order, axis[np.repeat(np.arange(len(labels)), count)]]
    by = np.lexsort((order, coord, np.repeat(np.arange(len(labels)), count)))
    ranked = order[by]
    rank = np.arange(len(ranked)) - np.repeat(first, count)
    side[ranked] = (rank >= np.repeat(count // 2, count)).astype(np.int64)
    return side


def _separator(pi, pj, part, side):
    """Particles of the left halves coupled to the right half of their own part, (n,) bool."""
    same = (part[pi] == part[pj]) & (side[pi] >= 0) & (side[pi] != side[pj]) & (side[pj] >= 0)
    sep = np.zeros(len(part), bool)
    sep[np.where(side[pi[same]] == 0, pi[same], pj[same])] = True
    return sep


def dof_order(particle_order, free):
    """The free DOFs (mask (3n,)) in the particles' order, each particle's DOFs together, (m,) int64 indices
    into the free DOFs."""
    n = len(particle_order)
    rank = np.empty(n, np.int64)
    rank[particle_order] = np.arange(n)
    owner = np.repeat(np.arange(n), 3)[free]
    component = np.tile(np.arange(3), n)[free]
    return np.lexsort((component, rank[owner]))


__all__ = ["LEAF", "dof_order", "nested_dissection"]
