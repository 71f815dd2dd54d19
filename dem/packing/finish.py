"""The finish of a packing: overlaps trimmed, discs that nearly touch a wall snapped onto it."""
import numpy as np

from ..neighbours import pairs_within_gap


def trim_overlaps(x, r, limit, rounds=4):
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

def snap_to_boundary(x, r, grid, limit, reach=0.3):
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
    undo = _undo_spoiled(x, r, grid, move, old, None, limit)
    # where the move overlapped a neighbour: shrink by the gap and move by twice the gap instead,
    # so the disc touches the boundary and its inner side stays where it was
    retry = move[undo]
    if len(retry):
        old_r = r[retry].copy()
        x[retry] -= 2.0 * gap[retry, None] * d[retry]
        r[retry] -= gap[retry]
        small = r[retry] < 0.9 * old_r
        x[retry[small]], r[retry[small]] = old[undo][small], old_r[small]
        keep = ~small
        _undo_spoiled(x, r, grid, retry[keep], old[undo][keep], old_r[keep], limit)


def _undo_spoiled(x, r, grid, ids, old_x, old_r, limit, rounds=16):
    """Put back the moved discs ``ids`` that spoil (:func:`_spoiled`), until none of those left does.

    Putting one back can spoil a neighbour that was checked against its new place, so the check is
    repeated on the discs still moved. Returns the mask of ``ids`` put back.
    """
    back = np.zeros(len(ids), bool)
    for _ in range(rounds):
        bad = ~back & _spoiled(x, r, grid, ids, limit)
        if not bad.any():
            return back
        x[ids[bad]] = old_x[bad]
        if old_r is not None:
            r[ids[bad]] = old_r[bad]
        back |= bad
    x[ids[~back]] = old_x[~back]                  # not settled: put every one back
    if old_r is not None:
        r[ids[~back]] = old_r[~back]
    return np.ones(len(ids), bool)


def _spoiled(x, r, grid, ids, limit):
    """Which of the discs ``ids`` overlap a neighbour by more than ``limit`` or poke through a wall."""
    pi, pj, g = pairs_within_gap(x, r, 0.0)
    bad = -g > limit * np.minimum(r[pi], r[pj])
    out = np.isin(ids, np.concatenate([pi[bad], pj[bad]]))
    s, _ = grid.signed_distance(x[ids])
    return out | (s - r[ids] < -1e-3 * r[ids])          # pushed through another wall (corners)


def seat_inside(x, r, grid, smallest, limit):
    """Make what still pokes out of the boundary tangent to it (x, r in place); returns the discs to keep.

    A disc poking out shrinks to touch the wall, down to ``smallest`` [m]; one that would have to be
    smaller is pushed inside until it touches, unless that overlaps a neighbour by more than ``limit``
    times the smaller radius or pokes through another wall; only then is it dropped.
    """
    s, d = grid.signed_distance(x)
    out = s < r
    r[out] = np.maximum(s[out], smallest)
    push = np.flatnonzero(s < r)
    keep = np.ones(len(r), bool)
    if len(push):
        old = x[push].copy()
        x[push] += (r[push] - s[push])[:, None] * d[push]
        back = _undo_spoiled(x, r, grid, push, old, None, limit)
        keep[push[back]] = False
    return keep
