"""Quality figures of a disc packing in a polygonal domain (porosity, coordination, ...).

All results are plain Python numbers, ready for JSON.
"""
import numpy as np
from scipy.spatial import cKDTree

from geometry import boundary_distance, domain_area, points_in_domain

from ..geometry import boundary_samples, circle_domain_area
from ..neighbours import pairs_within_gap

__all__ = ["packing_statistics", "fabric_anisotropy", "direction_peak_ratio", "boundary_coverage"]


def fabric_anisotropy(normals):
    """Anisotropy of the fabric tensor F = mean(n (x) n): (l1 - l2) / (l1 + l2).

    Parameters
    ----------
    normals : (b, 2) array
        Unit contact normals.

    Returns
    -------
    float
        0 for an isotropic fabric, 1 when all normals are parallel.
    """
    if len(normals) == 0:
        return 1.0
    f = np.einsum("bi,bj->ij", normals, normals) / len(normals)
    lam = np.linalg.eigvalsh(f)
    return float((lam[1] - lam[0]) / (lam[1] + lam[0]))


def boundary_coverage(x, r, loops, tolerance):
    """Largest stretch of boundary without a disc within ``tolerance`` of it [m].

    The boundary is sampled every 0.1 r_min; a sample is covered when the
    surface of some disc lies within ``tolerance`` of it. The stretches
    between consecutive covered samples along each loop (cyclically) are
    measured.

    Returns
    -------
    float
        Largest uncovered stretch [m] (a loop's perimeter if no disc is near it).
    """
    gap = boundary_distance(x, loops) - r
    near = np.nonzero(gap <= tolerance)[0]
    pts, lid, arc, perim = boundary_samples(loops, 0.1 * max(float(np.min(r)), 1e-12))
    if len(near) == 0:
        return float(np.max(perim))
    hits = cKDTree(pts).query_ball_point(x[near], r[near] + tolerance)
    covered = np.unique(np.concatenate([np.asarray(h, dtype=np.int64) for h in hits]))
    worst = 0.0
    for loop in range(len(perim)):
        s = np.sort(arc[covered[lid[covered] == loop]])
        if len(s) == 0:
            worst = max(worst, float(perim[loop]))
            continue
        gaps = np.diff(np.concatenate([s, [s[0] + perim[loop]]]))
        worst = max(worst, float(gaps.max()))
    return float(worst)


def direction_peak_ratio(normals, bins=36):
    """Fullest bin over the mean bin of the bond directions' histogram on [0, pi).

    The fabric tensor is blind to six-fold order (a hexagonal lattice has an
    isotropic second-order fabric); this figure is not: 1 for perfectly
    even directions, about 1.1-1.2 from sampling noise with ~10^4 bonds, 6
    for a perfect hexagonal lattice.
    """
    ang = np.mod(np.arctan2(normals[:, 1], normals[:, 0]), np.pi)
    counts, _ = np.histogram(ang, bins=bins, range=(0.0, np.pi))
    return float(counts.max() / counts.mean()) if counts.sum() else 0.0


def packing_statistics(x, r, loops, tolerance_fraction=0.2):
    """Quality figures of a packing.

    Parameters
    ----------
    x : (n, 2) array
        Centres [m].
    r : (n,) array
        Radii [m].
    loops : list of (m, 2) arrays
        The domain ``[outer, hole1, ...]`` [m].
    tolerance_fraction : float
        Bond tolerance as a fraction of the smallest radius: pairs with gap
        ``<= tolerance_fraction r_min`` are bonds.

    Returns
    -------
    dict
        ``n_particles``; ``porosity`` = 1 - sum |disc ∩ domain| / |domain|;
        ``coordination_number`` = 2 bonds / n; ``radius`` {mean, std, cv,
        min, max} [m]; ``max_overlap_ratio``, ``mean_overlap_ratio`` (overlap
        over the smaller radius; the mean over overlapping pairs);
        ``max_protrusion_ratio`` (reach beyond the boundary over the radius);
        ``centres_outside`` (count); ``rattler_fraction`` (discs with fewer
        than 2 bonds); ``fabric_anisotropy``; ``direction_peak_ratio``
        (:func:`direction_peak_ratio`); ``boundary_covered`` (every
        stretch of boundary of length 2 r_max has a disc within the
        tolerance) and ``largest_uncovered_stretch`` [m];
        ``tolerance`` [m].
    """
    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    n = len(r)
    tol = tolerance_fraction * float(r.min())
    pi, pj, gap = pairs_within_gap(x, r, tol)
    small = np.minimum(r[pi], r[pj])
    ov = np.maximum(-gap, 0.0) / small
    u = x[pj] - x[pi]
    normals = u / np.linalg.norm(u, axis=1)[:, None]
    bonds = np.bincount(pi, minlength=n) + np.bincount(pj, minlength=n)
    inside = points_in_domain(x, loops)
    signed = np.where(inside, 1.0, -1.0) * boundary_distance(x, loops)
    protrusion = np.maximum(r - signed, 0.0) / r
    stretch = boundary_coverage(x, r, loops, tol)
    filled = float(np.sum(circle_domain_area(x, r, loops)))
    return {
        "n_particles": int(n),
        "porosity": float(1.0 - filled / domain_area(loops)),
        "coordination_number": float(2.0 * len(pi) / n),
        "radius": {"mean": float(r.mean()), "std": float(r.std()), "cv": float(r.std() / r.mean()),
                   "min": float(r.min()), "max": float(r.max())},
        "max_overlap_ratio": float(ov.max(initial=0.0)),
        "mean_overlap_ratio": float(ov[ov > 0].mean()) if np.any(ov > 0) else 0.0,
        "max_protrusion_ratio": float(protrusion.max()),
        "centres_outside": int(np.count_nonzero(~inside)),
        "rattler_fraction": float(np.count_nonzero(bonds < 2) / n),
        "fabric_anisotropy": fabric_anisotropy(normals),
        "direction_peak_ratio": direction_peak_ratio(normals),
        "boundary_covered": bool(stretch <= 2.0 * float(r.max())),
        "largest_uncovered_stretch": stretch,
        "tolerance": float(tol),
    }
