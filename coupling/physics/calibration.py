"""Tune the contact stiffnesses (kn, kt/kn) until the averaged stress matches the target.

The DEM's averaged stress under the imposed strain is, to first order, that of
an elastic medium with its own plane-strain constants: the mean part scales
with the 2D bulk modulus K2 = lambda + mu, the deviatoric part with mu. So for
averaged means ``a`` against the target means ``t``

* ``m = p(a) / p(t)`` (p the mean in-plane stress) measures K2_DEM / K2, and
* ``d = q(a).q(t) / |q(t)|^2`` (q the deviator (sxx - syy)/2, sxy) measures mu_DEM / mu.

kt/kn sets the ratio mu/K2 = 1 - 2 nu (the paper tunes the stress ratio first
for that reason); kn scales both. Each iteration corrects both: kt/kn by the
measured ratio ``d/m`` (through the relation nu(kt/kn) of the shipped table on
the first step, by the secant of the measured ratios after), kn by ``1/m``
and the table's K2/kn at the old and new kt/kn.
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class Relations:
    """Tabulated ``E/kn`` and ``nu`` against ``kt/kn`` of the project's packings."""

    kt_kn: np.ndarray
    e_over_kn: np.ndarray
    nu: np.ndarray

    def ratio(self, kt_kn):
        """mu / K2 = 1 - 2 nu at kt/kn."""
        return 1.0 - 2.0 * np.interp(kt_kn, self.kt_kn, self.nu)

    def bulk(self, kt_kn):
        """K2 / kn = (E/kn) / (2 (1 + nu) (1 - 2 nu)) at kt/kn."""
        nu = np.interp(kt_kn, self.kt_kn, self.nu)
        return np.interp(kt_kn, self.kt_kn, self.e_over_kn) / (2.0 * (1 + nu) * (1 - 2 * nu))

    def kt_kn_for_ratio(self, g):
        """kt/kn where mu/K2 = g (the table's range clamps it)."""
        gr = 1.0 - 2.0 * self.nu                    # increasing with kt/kn
        order = np.argsort(gr)
        return float(np.interp(g, gr[order], self.kt_kn[order]))


def _parts(s):
    s = np.asarray(s, float)
    return 0.5 * (s[0] + s[1]), np.array([0.5 * (s[0] - s[1]), s[2]])


def frob(s):
    """Frobenius norm of plane stresses ``(..., 3)`` = (sxx, syy, sxy): a float for one, an array for many."""
    s = np.asarray(s, float)
    n = np.sqrt(s[..., 0] ** 2 + s[..., 1] ** 2 + 2 * s[..., 2] ** 2)
    return float(n) if n.ndim == 0 else n


def next_parameters(kn, kt_kn, averaged, target, relations, history):
    """One calibration update.

    Parameters
    ----------
    kn, kt_kn : float
        The parameters of the run just done.
    averaged, target : (3,) float
        Mean averaged stress of the run and the target mean [Pa].
    relations : Relations
    history : list of (kt_kn, d/m)
        Earlier runs' ratio measurements (this run's is appended).

    Returns
    -------
    kn, kt_kn : float
    """
    p_a, q_a = _parts(averaged)
    p_t, q_t = _parts(target)
    size = frob(target)
    m = p_a / p_t if abs(p_t) > 1e-6 * size else None
    qq = float(q_t @ q_t)
    d = float(q_a @ q_t) / qq if qq > (1e-3 * size) ** 2 else None
    if m is None and d is None:
        return kn, kt_kn
    if m is None:                                  # pure shear: only mu matters, kn scales it
        return kn / d, kt_kn
    if d is None or d <= 0:                        # isotropic target: the level alone
        return kn / m, kt_kn
    f = d / m
    history.append((kt_kn, f))
    # the table's relation corrected by the measured ratio; the secant once two runs differ in kt/kn
    r_new = relations.kt_kn_for_ratio(relations.ratio(kt_kn) / f)
    if len(history) >= 2:
        (r0, f0), (r1, f1) = history[-2], history[-1]
        if abs(r1 - r0) > 1e-9 and abs(f1 - f0) > 1e-12:
            r_new = r1 + (1.0 - f1) * (r1 - r0) / (f1 - f0)
    lo, hi = float(relations.kt_kn.min()), float(relations.kt_kn.max())
    r_new = float(np.clip(r_new, lo, hi))
    kn_new = kn / m * relations.bulk(kt_kn) / relations.bulk(r_new)
    return float(kn_new), r_new
