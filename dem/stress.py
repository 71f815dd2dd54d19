"""Stresses from contact forces: micro stress per particle, RVE averages.

Tension positive, SI. Discs are cylinders of unit thickness, so a stress
[Pa] is a force per metre of thickness [N/m] over a length [m].

* micro stress of particle p (Eq. 25): ``sigma_p = (1/V_p) sum_c s_c ⊗ F_c``,
  ``V_p = pi r_p^2``, ``s_c`` from p's centre to the contact point, ``F_c``
  the force on p; component ``[a, b] = sum s_a F_b / V_p``;
* reaction correction of constrained particles (Eqs. 26-27);
* RVE average at a point (Eq. 28):
  ``sigma_bar = (1/|RVE ∩ Ω|) sum_p sigma_p |disc_p ∩ RVE|``.
"""
from dataclasses import dataclass

import numba
import numpy as np

from geometry import boundary_distance, points_in_domain

from .geometry import circle_domain_area
from .rve import rve_sums, rve_transpose_sums

__all__ = [
    "pair_csr",
    "micro_stress",
    "micro_stress_kernel",
    "micro_stress_reference",
    "voigt",
    "tensor",
    "reaction_correction",
    "rve_average",
    "rve_solid_fraction",
    "rve_mean_weights",
    "statistics",
    "interior_mask",
]

COMPONENTS = ("sxx", "syy", "sxy")


# ----------------------------------------------------------- micro stress
def pair_csr(pi, pj, n):
    """Pairs of each particle, in increasing pair index (CSR layout).

    Parameters
    ----------
    pi, pj : (p,) array_like of int
        Pair end particles.
    n : int
        Number of particles.

    Returns
    -------
    indptr : (n + 1,) int64
        Particle q's entries are ``entries[indptr[q]:indptr[q + 1]]``.
    entries : (2 p,) int64
        ``2 c`` where q is ``pi[c]`` and ``2 c + 1`` where q is ``pj[c]``;
        sorted by pair index c within each particle.
    """
    ends = np.column_stack([np.asarray(pi, dtype=np.int64),
                            np.asarray(pj, dtype=np.int64)]).ravel()
    if ends.size and (ends.min() < 0 or ends.max() >= n):
        raise ValueError(f"pi/pj: pair refers to a particle outside 0..{n - 1}")
    entries = np.argsort(ends, kind="stable").astype(np.int64)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=indptr[1:])
    return indptr, entries


@numba.njit(cache=True, parallel=True)
def micro_stress_kernel(x, r, contact_point, force, indptr, entries):
    """Micro stress per particle from a pair CSR (numba kernel).

    Parameters
    ----------
    x : (n, 2) float64 array
        Centres [m].
    r : (n,) float64 array
        Radii [m].
    contact_point : (p, 2) float64 array
        Contact point of each pair [m], absolute coordinates.
    force : (p, 2) float64 array
        Force on ``pi`` from ``pj`` [N/m]; ``pj`` receives its negative.
    indptr, entries : int64 arrays
        From :func:`pair_csr`.

    Returns
    -------
    (n, 2, 2) float64 array
        Micro stress [Pa]. Each particle sums its own pairs in increasing
        pair index (identical for any thread count).
    """
    n = x.shape[0]
    sigma = np.zeros((n, 2, 2))
    for q in numba.prange(n):
        sxx = 0.0
        sxy = 0.0
        syx = 0.0
        syy = 0.0
        for k in range(indptr[q], indptr[q + 1]):
            c = entries[k] // 2
            sign = 1.0 if entries[k] % 2 == 0 else -1.0
            bx = contact_point[c, 0] - x[q, 0]
            by = contact_point[c, 1] - x[q, 1]
            fx = sign * force[c, 0]
            fy = sign * force[c, 1]
            sxx += bx * fx
            sxy += bx * fy
            syx += by * fx
            syy += by * fy
        vol = np.pi * r[q] * r[q]
        sigma[q, 0, 0] = sxx / vol
        sigma[q, 0, 1] = sxy / vol
        sigma[q, 1, 0] = syx / vol
        sigma[q, 1, 1] = syy / vol
    return sigma


def micro_stress_reference(x, r, pi, pj, contact_point, force):
    """Pure-numpy reference of :func:`micro_stress` (``np.add.at``)."""
    x = np.asarray(x, dtype=float)
    cp = np.asarray(contact_point, dtype=float)
    f = np.asarray(force, dtype=float)
    total = np.zeros((len(x), 2, 2))
    np.add.at(total, pi, (cp - x[pi])[:, :, None] * f[:, None, :])
    np.add.at(total, pj, (cp - x[pj])[:, :, None] * -f[:, None, :])
    return total / (np.pi * np.asarray(r, dtype=float) ** 2)[:, None, None]


def _c_array(a):
    """Contiguous, writable float64 (one compiled kernel signature)."""
    return np.require(np.asarray(a, dtype=float), requirements=["C", "W"])


def micro_stress(x, r, pi, pj, contact_point, force):
    """Micro stress of every particle (Eq. 25), tension positive.

    Parameters
    ----------
    x : (n, 2) array_like
        Particle centres [m].
    r : (n,) array_like
        Radii [m]; ``V_p = pi r_p^2`` per metre of thickness [m^2].
    pi, pj : (p,) array_like of int
        Pair end particles.
    contact_point : (p, 2) array_like
        Contact point of each pair [m], absolute coordinates.
    force : (p, 2) array_like
        Force on particle ``pi`` from ``pj`` [N/m]; the force on ``pj`` is
        its negative.

    Returns
    -------
    (n, 2, 2) ndarray
        ``sigma[q, a, b] = sum_c s_a F_b / V_q`` [Pa], with ``s`` from the
        centre of q to the contact point and ``F`` the force on q. Not
        symmetric unless the contact forces on q are torque-free:
        ``sigma[q, 0, 1] - sigma[q, 1, 0]`` is their torque over ``V_q``.
    """
    x, r, cp, f = (_c_array(a) for a in (x, r, contact_point, force))
    cp, f = cp.reshape(-1, 2), f.reshape(-1, 2)
    if x.ndim != 2 or x.shape[1] != 2 or r.shape != (len(x),):
        raise ValueError(f"x, r: expected (n, 2) and (n,), got {x.shape} and {r.shape}")
    if len(cp) != len(pi) or len(f) != len(pi) or len(pj) != len(pi):
        raise ValueError("pi, pj, contact_point, force: expected one row per pair")
    indptr, entries = pair_csr(pi, pj, len(x))
    return micro_stress_kernel(x, r, cp, f, indptr, entries)


# ---------------------------------------------------------------- layouts
def voigt(sigma):
    """(n, 2, 2) tensors → (n, 3) columns sxx, syy, sxy [Pa].

    ``sxy = (sigma[:, 0, 1] + sigma[:, 1, 0]) / 2`` (the antisymmetric part
    is dropped).
    """
    s = np.asarray(sigma, dtype=float)
    return np.column_stack([s[:, 0, 0], s[:, 1, 1], 0.5 * (s[:, 0, 1] + s[:, 1, 0])])


def tensor(s3):
    """(n, 3) columns sxx, syy, sxy → symmetric (n, 2, 2) tensors [Pa]."""
    s = np.asarray(s3, dtype=float)
    out = np.empty((len(s), 2, 2))
    out[:, 0, 0] = s[:, 0]
    out[:, 1, 1] = s[:, 1]
    out[:, 0, 1] = out[:, 1, 0] = s[:, 2]
    return out


# ---------------------------------------------------- reaction correction
def _sgn(a, at_zero):
    return np.where(a == 0.0, at_zero, np.sign(a))


def reaction_correction(sigma, r, reaction, reaction_moment, constrained, sign_at_zero=-1.0):
    """Add the constraint's reaction to the micro stress (Eqs. 26-27).

    The reaction of a constrained particle is missing from the contact sum
    of Eq. 25; the correction increases each component's magnitude, keeping
    its sign::

        s11 + sgn(s11) r |R1| / V,   s22 + sgn(s22) r |R2| / V,
        s12 + sgn(s12) |M| / V,      s21 + sgn(s21) |M| / V,

    ``V = pi r^2``.

    Parameters
    ----------
    sigma : (n, 2, 2) or (n, 3) array_like
        Micro stress [Pa] (tensor or Voigt sxx, syy, sxy; for Voigt input
        sxy is corrected like s12).
    r : (n,) array_like
        Radii [m].
    reaction : (n, 2) array_like
        Force the constraint exerts on each particle [N/m].
    reaction_moment : (n,) array_like
        Moment the constraint exerts [N m/m] (zero where rotation is free).
    constrained : (n,) bool array_like
        Rows to correct; the others are returned unchanged.
    sign_at_zero : float
        The sign ``sgn(0)`` used where a component is exactly zero, so that
        the reaction is not lost there. Default -1: such a component becomes
        compressive, as for a particle held by a support that pushes on it
        (e.g. a fixed particle carrying only its weight: ``R2 = m g`` and a
        support underneath give ``s22 = -r m g / V``). For the shear
        components no sign follows from ``|M|``; -1 is a convention there
        and keeps a symmetric tensor symmetric.

    Returns
    -------
    ndarray
        A new array, same layout as ``sigma``.
    """
    s = np.array(sigma, dtype=float)
    r = np.asarray(r, dtype=float)
    rea = np.asarray(reaction, dtype=float).reshape(-1, 2)
    mom = np.asarray(reaction_moment, dtype=float).reshape(-1)
    mask = np.asarray(constrained, dtype=bool)
    n = len(s)
    if r.shape != (n,) or rea.shape != (n, 2) or mom.shape != (n,) or mask.shape != (n,):
        raise ValueError(f"r, reaction, reaction_moment, constrained: expected {n} rows, got "
                         f"{r.shape}, {rea.shape}, {mom.shape}, {mask.shape}")
    vol = np.pi * r[mask] ** 2
    normal = r[mask, None] * np.abs(rea[mask]) / vol[:, None]
    shear = np.abs(mom[mask]) / vol
    if s.ndim == 2:
        sub = s[mask]
        sub[:, :2] += _sgn(sub[:, :2], sign_at_zero) * normal
        sub[:, 2] += _sgn(sub[:, 2], sign_at_zero) * shear
    else:
        sub = s[mask]
        diag = sub[:, [0, 1], [0, 1]]
        sub[:, [0, 1], [0, 1]] = diag + _sgn(diag, sign_at_zero) * normal
        off = sub[:, [0, 1], [1, 0]]
        sub[:, [0, 1], [1, 0]] = off + _sgn(off, sign_at_zero) * shear[:, None]
    s[mask] = sub
    return s


# ------------------------------------------------------------ RVE average
def _rve_setup(x, r, loops, r_rve, points):
    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or r.shape != (len(x),):
        raise ValueError(f"x, r: expected (n, 2) and (n,), got {x.shape} and {r.shape}")
    if not r_rve > 0:
        raise ValueError(f"r_rve: must be positive, got {r_rve!r}")
    centres = x if points is None else np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    return x, r, centres, circle_domain_area(centres, float(r_rve), loops)


def rve_average(x, r, sigma, loops, r_rve, points=None):
    """Average stress over circular RVEs (Eq. 28).

    ``sigma_bar(q) = (1/|RVE_q ∩ Ω|) sum_p sigma_p |disc_p ∩ RVE_q|``, with
    exact lens areas for the discs and the exact area of the RVE inside the
    domain, so voids count: a uniform micro stress s0 averages to s0 times
    the solid fraction of the RVE.

    Parameters
    ----------
    x : (n, 2) array_like
        Particle centres [m].
    r : (n,) array_like
        Radii [m].
    sigma : (n, 2, 2) or (n, 3) array_like
        Micro stress [Pa] (any per-particle quantity, in fact).
    loops : list of (m, 2) array_like
        Domain Ω as ``[outer, hole1, ...]`` [m].
    r_rve : float
        RVE radius [m] (the paper uses 4 r_max).
    points : (k, 2) array_like, optional
        RVE centres [m]; default the particle centres.

    Returns
    -------
    ndarray
        (k, 2, 2) or (k, 3), the layout of ``sigma`` [Pa]; NaN where the RVE
        does not meet Ω.
    """
    s = np.asarray(sigma, dtype=float)
    x, r, centres, area = _rve_setup(x, r, loops, r_rve, points)
    if len(s) != len(x) or s.shape[1:] not in ((2, 2), (3,)):
        raise ValueError(f"sigma: expected ({len(x)}, 2, 2) or ({len(x)}, 3), got {s.shape}")
    total, _ = rve_sums(x, r, centres, float(r_rve), s.reshape(len(s), -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(area[:, None] > 0, total / area[:, None], np.nan)
    return out.reshape((len(centres),) + s.shape[1:])


def rve_solid_fraction(x, r, loops, r_rve, points=None):
    """Solid fraction ``sum_p |disc_p ∩ RVE| / |RVE ∩ Ω|`` of each RVE [-].

    Arguments as for :func:`rve_average`; returns a (k,) array (NaN where
    the RVE does not meet Ω). One minus it is the RVE's porosity.
    """
    x, r, centres, area = _rve_setup(x, r, loops, r_rve, points)
    _, solid = rve_sums(x, r, centres, float(r_rve), np.zeros((len(x), 0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(area > 0, solid / area, np.nan)


def rve_mean_weights(x, r, loops, r_rve):
    """Weights ``W`` (n,) with ``W @ sigma`` = the mean of :func:`rve_average` over the particles whose
    RVE meets the domain, for any per-particle quantity ``sigma`` (n, ...) [1].

    The mean of the RVE averages is linear in the micro stresses; with the
    weights, several stress states of the same particles are averaged for
    the cost of one RVE set-up. Arguments as for :func:`rve_average` (RVEs
    at the particle centres). All zeros where no RVE meets the domain.
    """
    x, r, _, area = _rve_setup(x, r, loops, r_rve, None)
    ok = area > 0
    if not ok.any():
        return np.zeros(len(x))
    inverse = np.where(ok, 1.0 / np.where(ok, area, 1.0), 0.0)
    return rve_transpose_sums(x, r, float(r_rve), inverse) / np.count_nonzero(ok)


# ------------------------------------------------------------- statistics
def _summary(v):
    mean = float(np.mean(v))
    std = float(np.std(v))
    return {"mean": mean, "std": std, "cv": std / abs(mean) if mean != 0 else None,
            "min": float(np.min(v)), "max": float(np.max(v))}


@dataclass(frozen=True)
class Spread:
    """Mean, standard deviation (ddof 0), min and max of stresses per component (sxx, syy, sxy) [Pa].

    Each attribute is a (3,) array; ``cv = std / |mean|`` (NaN where the mean is 0).
    """

    mean: np.ndarray
    std: np.ndarray
    min: np.ndarray
    max: np.ndarray

    @classmethod
    def of(cls, values):
        """The spread of (n, 3) Voigt stresses or (n, 2, 2) tensors (NaN entries not skipped)."""
        v = np.asarray(values, dtype=float)
        if v.ndim == 3:
            v = voigt(v)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"values: expected (n, 3) or (n, 2, 2), got {v.shape}")
        cols = [v[:, j] for j in range(3)]
        return cls(*(np.array([float(f(c)) for c in cols]) for f in (np.mean, np.std, np.min, np.max)))

    @property
    def cv(self):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.mean != 0, self.std / np.abs(self.mean), np.nan)

    def as_dict(self):
        """``{"sxx": {"mean", "std", "cv", "min", "max"}, ...}`` as plain floats (cv None where the mean is 0)."""
        return {name: {"mean": float(self.mean[j]), "std": float(self.std[j]),
                       "cv": float(self.std[j]) / abs(float(self.mean[j])) if self.mean[j] != 0 else None,
                       "min": float(self.min[j]), "max": float(self.max[j])}
                for j, name in enumerate(COMPONENTS)}


def statistics(values):
    """Mean, standard deviation, CV, min and max, as plain Python floats.

    Parameters
    ----------
    values : (n, 3), (n, 2, 2) or (n,) array_like
        Stresses [Pa] as columns sxx, syy, sxy (tensors are converted with
        :func:`voigt`), or one quantity.

    Returns
    -------
    dict
        ``{"sxx": {...}, "syy": {...}, "sxy": {...}}`` for stresses, the
        inner dict ``{"mean", "std", "cv", "min", "max"}`` for a 1-D input.
        ``std`` is the population standard deviation (ddof 0);
        ``cv = std / |mean|``, None where the mean is 0. NaN entries are
        not skipped (filter them first).
    """
    v = np.asarray(values, dtype=float)
    if v.ndim == 3:
        v = voigt(v)
    if v.ndim == 1:
        return _summary(v)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"values: expected (n,), (n, 3) or (n, 2, 2), got {v.shape}")
    return Spread.of(v).as_dict()


def interior_mask(x, loops, distance):
    """Particles inside Ω whose centre is farther than ``distance`` [m] from every edge.

    Parameters
    ----------
    x : (n, 2) array_like
        Centres [m].
    loops : list of (m, 2) array_like
        ``[outer, hole1, ...]`` [m].
    distance : float
        Clearance [m], e.g. the RVE radius so that the RVE lies inside Ω.

    Returns
    -------
    (n,) bool ndarray
    """
    return points_in_domain(x, loops) & (boundary_distance(x, loops) > distance)
