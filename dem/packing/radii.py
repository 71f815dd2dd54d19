"""The radius distribution of a packing: a truncated log-normal, stratified so the sample hits its CV."""
import numpy as np
from scipy.special import ndtr, ndtri


def bounds(cv):
    """Truncation bounds of the radius distribution, relative to the mean.

    ``exp(-4.5 cv)`` and ``exp(3.1 cv)``: 0.32 and 2.2 at the paper's CV of
    0.254 (its Table 1).
    """
    return np.exp(-4.5 * cv), np.exp(3.1 * cv)

def _truncated_cv(sigma, lo, hi):
    """CV of a log-normal exp(sigma z) truncated to [lo, hi] x its mean (fixed-point in the mean)."""
    z = np.linspace(-9.0, 9.0, 4001)
    w = np.exp(-0.5 * z * z)
    v = np.exp(sigma * z)
    m = np.sum(w * v) / np.sum(w)
    for _ in range(50):
        keep = (v >= lo * m) & (v <= hi * m)
        m_new = np.sum((w * v)[keep]) / np.sum(w[keep])
        if abs(m_new - m) < 1e-14 * m:
            break
        m = m_new
    keep = (v >= lo * m) & (v <= hi * m)
    mean = np.sum((w * v)[keep]) / np.sum(w[keep])
    var = np.sum((w * (v - mean) ** 2)[keep]) / np.sum(w[keep])
    return np.sqrt(var) / mean, mean

def radius_sample(n, cv, rng):
    """Stratified sample of ``n`` radii of mean 1 and coefficient of variation ``cv``.

    A log-normal distribution truncated to ``[exp(-4.5 cv), exp(3.1 cv)]``
    times its mean (min 0.32, max 2.2 at cv = 0.254, as in the paper's
    Table 1); its shape parameter is solved so that the truncated CV is
    ``cv``. One sample per probability stratum, in random order.

    Parameters
    ----------
    n : int
        Number of radii.
    cv : float
        Coefficient of variation, in [0, 0.6].
    rng : numpy.random.Generator

    Returns
    -------
    (n,) ndarray
        Radii [-], mean exactly 1.
    """
    if cv == 0.0:
        return np.ones(n)
    lo, hi = bounds(cv)
    s_lo, s_hi = 0.0, 3.0
    for _ in range(60):
        s = 0.5 * (s_lo + s_hi)
        if _truncated_cv(s, lo, hi)[0] < cv:
            s_lo = s
        else:
            s_hi = s
    _, m = _truncated_cv(s, lo, hi)
    p_lo, p_hi = ndtr(np.log(lo * m) / s), ndtr(np.log(hi * m) / s)
    u = p_lo + (p_hi - p_lo) * (np.arange(n) + rng.random(n)) / n
    r = np.exp(s * ndtri(u))
    r = rng.permutation(r)
    return r / r.mean()


# ------------------------------------------------- point in domain
