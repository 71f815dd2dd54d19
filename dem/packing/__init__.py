"""dem.packing: dense polydisperse disc packings of polygonal domains (the packing room).

:func:`pack` fills a domain ``[outer, hole1, ...]`` (straight-edged loops;
arcs given as fine polylines) with discs of a requested mean radius and
coefficient of variation, reproducibly from a seed. Three steps:

1. **Start.** Radii are drawn from a truncated log-normal distribution
   (stratified, so the sample hits the requested CV) and placed on a
   polycrystalline hexagonal lattice (random Voronoi grains, each with its
   own orientation): even spacing without a global bond direction; where
   the zone is thin, rows parallel to the walls instead (:mod:`.rows`). The
   smallest radii are swapped onto the places of the corner chains.
2. **Growth with relaxation** of overlaps and protrusions (Jacobi
   projections).
3. **Tangency fit** (:mod:`dem.packing.fit`): all centres and radii at once
   by damped Gauss-Newton on the regular (power) triangulation's edges, the
   boundary and the corner chains, then gap filling, an overlap trim and a
   snap of near-boundary discs. All triangles hold three (nearly) touching
   discs, so the coordination approaches the triangulation's mean valence
   of 6 and the porosity that of the interstices (about 0.09).

Modules: :mod:`.radii` (the distribution), :mod:`.start` (lattice and growth), :mod:`.rows`
(wall rows of thin zones),
:mod:`.triangles` (the regular triangulation), :mod:`.boundary` (distances to
the walls), :mod:`.fit` and :mod:`.lsqr` (the tangency fit), :mod:`.finish`,
:mod:`.repair` (holes and loose discs), :mod:`.quality` (the figures). Every
numba kernel has a pure-numpy reference (``*_reference``) used by the tests.
No global state; the same seed gives bit-identical output.
"""

import numpy as np

from geometry import domain_area, inside_kernel, prepare_loops, segments

from ..geometry import boundary_samples
from ..resources import available_memory
from .fit import fill_boundary_gaps, fit, sharp_corners
from .repair import fill_holes, reseat
from .boundary import BoundaryGrid
from .finish import seat_inside, snap_to_boundary, trim_overlaps
from .radii import bounds, radius_sample
from .rows import with_wall_rows
from .start import grain_lattice, grow, lattice_spacing, small_at_corners
from .triangles import mesh_edges, regular_triangles

__all__ = ["pack", "check_parameters", "estimate_count", "zone_inradius", "radius_sample", "BoundaryGrid",
           "regular_triangles", "BYTES_PER_DISC", "MIN_DISCS", "CV_MAX", "BOND_TOLERANCE"]


POROSITY_GUESS = 0.09        # sets the disc count from the domain area

CV_MAX = 0.6

MIN_DISCS = 20

BOND_TOLERANCE = 0.2         # gap that counts as a contact, fraction of the smallest radius (the paper's)

BYTES_PER_DISC = 3000        # peak working memory of pack() per disc (measured, with margin)


# ---------------------------------------------------------------- input

def estimate_count(area, mean_radius, cv, porosity=POROSITY_GUESS):
    """Number of discs of mean radius and CV that fill ``area`` [m^2] at ``porosity``."""
    return (1.0 - porosity) * area / (np.pi * mean_radius**2 * (1.0 + cv**2))

def check_parameters(loops, mean_radius, cv, max_discs=None):
    """Validate :func:`pack`'s scalar arguments against the domain; the disc count estimate.

    ``loops`` as :func:`prepare_loops` returns them. Raises ValueError naming
    ``mean_radius`` or ``cv`` (too large for the domain, out of range, more
    discs than ``max_discs`` or the available memory hold).
    """
    try:
        rm = float(mean_radius)
    except (TypeError, ValueError):
        raise ValueError(f"mean_radius: expected a positive length in metres, got {mean_radius!r}") from None
    if not (np.isfinite(rm) and rm > 0):
        raise ValueError(f"mean_radius: expected a positive finite length in metres, got {mean_radius!r}")
    try:
        c = float(cv)
    except (TypeError, ValueError):
        raise ValueError(f"cv: expected a number in [0, {CV_MAX}], got {cv!r}") from None
    if not (np.isfinite(c) and 0.0 <= c <= CV_MAX):
        raise ValueError(f"cv: the coefficient of variation must lie in [0, {CV_MAX}], got {cv!r}")
    area = domain_area(loops)
    n = estimate_count(area, rm, c)
    inradius = zone_inradius(loops)
    if n < MIN_DISCS or inradius < 2.0 * rm:
        raise ValueError(f"mean_radius: {rm:g} m is larger than the domain can hold (room for about "
                         f"{n:.0f} discs, the widest inscribed circle has radius {inradius:.3g} m; "
                         f"need at least {MIN_DISCS} discs and an inscribed radius of 2 mean radii)")
    limit = max_discs if max_discs is not None else available_memory() / BYTES_PER_DISC
    if n > limit:
        raise ValueError(f"mean_radius: {rm:g} m asks for about {n:.3g} discs, more than the "
                         f"{limit:.3g} that {'max_discs allows' if max_discs is not None else 'the free memory holds'}")
    return n

def zone_inradius(loops, samples=64):
    """Radius of the widest circle inside the domain, on a grid of samples [m] (a lower bound)."""
    a, b, _ = segments(loops)
    lo, hi = a.min(axis=0), a.max(axis=0)
    g = np.stack(np.meshgrid(*(np.linspace(l, h, samples) for l, h in zip(lo, hi))), -1).reshape(-1, 2)
    g = np.ascontiguousarray(g[inside_kernel(g, a, b)])
    if len(g) == 0:
        return 0.0
    return float(np.max(_distance_all(g, a, b)))

def _distance_all(p, a, b):
    best = np.full(len(p), np.inf)
    for s in range(0, len(a), 256):
        e = (b - a)[s:s + 256]
        t = np.einsum("pkd,kd->pk", p[:, None, :] - a[None, s:s + 256], e) / np.maximum(
            np.einsum("kd,kd->k", e, e), 1e-300)
        q = a[None, s:s + 256] + np.clip(t, 0, 1)[..., None] * e[None]
        best = np.minimum(best, np.sqrt(np.min(np.sum((p[:, None] - q) ** 2, -1), axis=1)))
    return best


# ------------------------------------------------------------ radii

def pack(loops, mean_radius, cv, seed=0, *, max_discs=None, grow_sweeps=40, fit_rounds=3,
         fit_steps=2, cv_boost=1.1):
    """Fill a polygonal domain with a dense polydisperse disc packing.

    Parameters
    ----------
    loops : list of (m, 2) array_like
        ``[outer, hole1, ...]``, vertices [m], either orientation, the last
        vertex not repeated (arcs as fine polylines).
    mean_radius : float
        Requested mean radius [m].
    cv : float
        Requested coefficient of variation of the radii, in [0, 0.6].
    seed : int
        Random seed; the same seed gives bit-identical output.
    max_discs : int, optional
        Refuse domains needing more discs (default: what the free memory holds).
    grow_sweeps : int
        Relaxation sweeps of the growth.
    fit_rounds, fit_steps : int
        Re-triangulations of the tangency fit and Gauss-Newton steps per
        triangulation (:func:`dem.packing.fit.fit`).
    cv_boost : float
        The drawn radii have ``cv_boost * cv``: the fit narrows the
        distribution a little.

    Returns
    -------
    x : (n, 2) ndarray
        Centres [m].
    r : (n,) ndarray
        Radii [m].

    Raises
    ------
    ValueError
        Before any work, naming the argument: invalid ``loops``
        (:func:`prepare_loops`), a non-positive ``mean_radius`` or one too
        large for the domain, ``cv`` outside [0, 0.6], or more discs than
        ``max_discs`` or the free memory allow (``mean_radius``).
    """
    loops = prepare_loops(loops)
    n = check_parameters(loops, mean_radius, cv, max_discs)
    r0, cv = float(mean_radius), float(cv)
    rng = np.random.default_rng(seed)
    lo, hi = (b * r0 for b in bounds(cv))
    grid = BoundaryGrid(loops, 3.0 * hi)
    x = with_wall_rows(grain_lattice(loops, grid, n, rng), loops, grid, lattice_spacing(loops, n), rng)
    rho = radius_sample(len(x), min(cv * cv_boost, CV_MAX), rng)
    corners = sharp_corners(loops)
    rho = small_at_corners(x, rho, corners, lo, hi, r0)
    r = grow(x, rho, grid, r0, 0.93, grow_sweeps)
    spacing = 0.25 * lo
    pts, loop_id, _, _ = boundary_samples(loops, spacing)
    x, r = fit(x, r, rho * r0, grid, lambda x_, r_, s_: mesh_edges(x_, r_, grid, np.isfinite(s_)),
                           (pts, loop_id, spacing), lo, hi, r0, corners,
                           outer=fit_rounds, steps=fit_steps)
    for _ in range(12):                         # a long stretch may need more than one disc
        n_before = len(r)
        x, r = fill_boundary_gaps(x, r, grid, (pts, loop_id, spacing), lo, hi, 0.8 * hi)
        if len(r) == n_before:
            break
    r = trim_overlaps(x, r, 0.09)
    snap_to_boundary(x, r, grid, 0.09)
    x, r = fill_holes(x, r, grid, lo, hi, BOND_TOLERANCE * lo)
    reseat(x, r, grid, lo, hi, BOND_TOLERANCE * lo)
    keep = seat_inside(x, r, grid, 0.5 * lo, 0.09)       # what still pokes out is made tangent
    return np.ascontiguousarray(x[keep]), r[keep]
