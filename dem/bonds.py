"""Bond creation: a packing becomes a stress-free bonded assembly."""
import numpy as np

from .assembly import BONDED
from .neighbours import pairs_within_gap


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
