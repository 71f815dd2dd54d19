"""The sums behind the RVE averages (Eq. 28), without storing the (RVE, particle) pairs.

For RVEs of radius ``R`` at points ``q`` and discs ``(x_p, r_p)``:

- :func:`rve_sums`: ``S_q = sum_p w_qp v_p`` and ``A_q = sum_p w_qp`` with
  ``w_qp = |disc_p ∩ RVE_q|`` [m^2], for per-particle values ``v`` (n, c);
- :func:`rve_transpose_sums`: ``T_p = sum_q w_qp u_q`` for per-point values
  ``u`` (k,) (the RVE centres being the particles': the weights that turn a
  micro stress into the mean of its RVE averages).

The particles are sorted into square cells of side ``R + r_max``; each
point (each particle) visits the particles of the 3 x 3 cells about it, in
the cells' fixed order, so the sums are the same on any thread count. The
memory is O(n + k): at 10⁶ discs and the paper's ``R = 4 r_max`` the pairs
number ~7e7, which as arrays took 1.7 GB and 21 s per set-up. The
references (:func:`rve_sums_reference`, :func:`rve_transpose_sums_reference`)
build the pairs with a k-d tree.
"""
import math

import numba
import numpy as np
from scipy.spatial import cKDTree

from .geometry import lens_area

__all__ = ["rve_sums", "rve_sums_reference", "rve_transpose_sums", "rve_transpose_sums_reference"]


@numba.njit(cache=True)
def _lens(d, a, b):
    """|circle(a) ∩ circle(b)| at centre distance d [m^2] (as :func:`dem.geometry.lens_area`)."""
    if d >= a + b:
        return 0.0
    if d <= abs(a - b):
        s = min(a, b)
        return math.pi * s * s
    c1 = min(1.0, max(-1.0, (d * d + a * a - b * b) / (2.0 * d * a)))
    c2 = min(1.0, max(-1.0, (d * d + b * b - a * a) / (2.0 * d * b)))
    kite = (-d + a + b) * (d + a - b) * (d - a + b) * (d + a + b)
    return a * a * math.acos(c1) + b * b * math.acos(c2) - 0.5 * math.sqrt(max(kite, 0.0))


def _grid(x, reach):
    """Particles sorted into cells of side ``reach``: (order, starts, x0, y0, nx, ny)."""
    x0, y0 = x.min(axis=0) - 1e-9 * max(reach, 1.0)
    nx = int(np.ptp(x[:, 0]) // reach) + 1
    ny = int(np.ptp(x[:, 1]) // reach) + 1
    cx = np.minimum(((x[:, 0] - x0) // reach).astype(np.int64), nx - 1)
    cy = np.minimum(((x[:, 1] - y0) // reach).astype(np.int64), ny - 1)
    key = cy * nx + cx
    order = np.argsort(key, kind="stable")
    starts = np.searchsorted(key[order], np.arange(nx * ny + 1))
    return order, starts, float(x0), float(y0), nx, ny


@numba.njit(parallel=True, cache=True)
def _sums(x, r, points, r_rve, values, order, starts, x0, y0, nx, ny, reach):
    k = points.shape[0]
    c = values.shape[1]
    total = np.zeros((k, c))
    area = np.zeros(k)
    for q in numba.prange(k):
        px, py = points[q, 0], points[q, 1]
        gx = min(max(int((px - x0) // reach), 0), nx - 1)
        gy = min(max(int((py - y0) // reach), 0), ny - 1)
        for cy in range(max(gy - 1, 0), min(gy + 2, ny)):
            for cx in range(max(gx - 1, 0), min(gx + 2, nx)):
                cell = cy * nx + cx
                for s in range(starts[cell], starts[cell + 1]):
                    p = order[s]
                    w = _lens(math.hypot(x[p, 0] - px, x[p, 1] - py), r_rve, r[p])
                    if w > 0.0:
                        area[q] += w
                        for j in range(c):
                            total[q, j] += w * values[p, j]
    return total, area


def _check(x, r, r_rve):
    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or r.shape != (len(x),):
        raise ValueError(f"x, r: expected (n, 2) and (n,), got {x.shape} and {r.shape}")
    if not r_rve > 0 or not math.isfinite(r_rve):
        raise ValueError(f"r_rve: must be positive and finite, got {r_rve!r}")
    return x, r


def rve_sums(x, r, points, r_rve, values):
    """``S`` (k, c) and ``A`` (k,): the disc-area-weighted sums of ``values`` (n, c) in each RVE, and the
    discs' area in it [m^2]; see the module docstring."""
    x, r = _check(x, r, r_rve)
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    v = np.ascontiguousarray(values, dtype=float).reshape(len(x), -1)
    if len(x) == 0:
        return np.zeros((len(pts), v.shape[1])), np.zeros(len(pts))
    reach = float(r_rve) + float(r.max())
    order, starts, x0, y0, nx, ny = _grid(x, reach)
    return _sums(x, r, pts, float(r_rve), v, order, starts, x0, y0, nx, ny, reach)


def rve_transpose_sums(x, r, r_rve, u):
    """``T`` (n,): ``sum_q w_qp u_q`` over the RVEs at the particle centres ``q``, for ``u`` (n,)."""
    x, r = _check(x, r, r_rve)
    u = np.ascontiguousarray(u, dtype=float)
    if u.shape != (len(x),):
        raise ValueError(f"u: expected ({len(x)},), got {u.shape}")
    if len(x) == 0:
        return np.zeros(0)
    reach = float(r_rve) + float(r.max())
    order, starts, x0, y0, nx, ny = _grid(x, reach)
    return _transpose(x, r, float(r_rve), u, order, starts, x0, y0, nx, ny, reach)


@numba.njit(parallel=True, cache=True)
def _transpose(x, r, r_rve, u, order, starts, x0, y0, nx, ny, reach):
    n = x.shape[0]
    out = np.zeros(n)
    for p in numba.prange(n):
        px, py = x[p, 0], x[p, 1]
        gx = min(max(int((px - x0) // reach), 0), nx - 1)
        gy = min(max(int((py - y0) // reach), 0), ny - 1)
        acc = 0.0
        for cy in range(max(gy - 1, 0), min(gy + 2, ny)):
            for cx in range(max(gx - 1, 0), min(gx + 2, nx)):
                cell = cy * nx + cx
                for s in range(starts[cell], starts[cell + 1]):
                    q = order[s]
                    if u[q] != 0.0:
                        acc += _lens(math.hypot(px - x[q, 0], py - x[q, 1]), r_rve, r[p]) * u[q]
        out[p] = acc
    return out


def _pairs(x, r, r_rve, points):
    tree = cKDTree(x)
    pairs = cKDTree(points).sparse_distance_matrix(tree, r_rve + r.max(), output_type="ndarray")
    w = lens_area(pairs["v"], r_rve, r[pairs["j"]])
    return pairs["i"], pairs["j"], w


def rve_sums_reference(x, r, points, r_rve, values):
    """Pure-numpy reference of :func:`rve_sums` (the pairs from a k-d tree, ``np.bincount``)."""
    x, r = _check(x, r, r_rve)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    v = np.asarray(values, dtype=float).reshape(len(x), -1)
    q, p, w = _pairs(x, r, float(r_rve), pts)
    total = np.column_stack([np.bincount(q, weights=w * v[p, j], minlength=len(pts)) for j in range(v.shape[1])])
    return total.reshape(len(pts), v.shape[1]), np.bincount(q, weights=w, minlength=len(pts))


def rve_transpose_sums_reference(x, r, r_rve, u):
    """Pure-numpy reference of :func:`rve_transpose_sums`."""
    x, r = _check(x, r, r_rve)
    q, p, w = _pairs(x, r, float(r_rve), x)
    return np.bincount(p, weights=w * np.asarray(u, float)[q], minlength=len(x))
