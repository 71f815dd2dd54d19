"""Damped sparse least squares (LSQR) with the whole iteration compiled.

The tangency fit of a packing solves, a few times per packing, a sparse
system of about 3 residuals per disc for 3 unknowns per disc with a hundred
LSQR iterations. ``scipy.sparse.linalg.lsqr`` spends a third of that time
in Python-level vector operations and its products run on one core; this
version runs the same recurrences (Paige and Saunders 1982, with the
damping of their Section 2) in one compiled loop and computes each product
row-parallel. Every output entry is summed by one thread in a fixed order
and every norm serially, so the result does not depend on the thread count.
``scipy.sparse.linalg.lsqr`` is the reference the tests compare with.
"""
import numba
import numpy as np
import scipy.sparse as sp


@numba.njit(parallel=True, cache=True)
def _csr_matvec(indptr, indices, data, v, out):
    """out = A v for A in CSR form (row-parallel, each row summed in order)."""
    for i in numba.prange(out.shape[0]):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * v[indices[k]]
        out[i] = s


@numba.njit(cache=True)
def _norm(v):
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i] * v[i]
    return np.sqrt(s)


@numba.njit(cache=True)
def _lsqr(indptr, indices, data, t_indptr, t_indices, t_data, b, damp, atol, btol, iter_lim):
    """LSQR iterations for min |A x - b|^2 + damp^2 |x|^2; returns (x, iterations, stop code)."""
    m = b.shape[0]
    n = t_indptr.shape[0] - 1
    x = np.zeros(n)
    u = b.copy()
    av = np.empty(m)
    atu = np.empty(n)
    beta = _norm(u)
    bnorm = beta
    if beta == 0.0:
        return x, 0, 0
    for i in range(m):
        u[i] /= beta
    v = np.empty(n)
    _csr_matvec(t_indptr, t_indices, t_data, u, v)
    alpha = _norm(v)
    if alpha == 0.0:
        return x, 0, 0
    for i in range(n):
        v[i] /= alpha
    w = v.copy()
    phibar, rhobar = beta, alpha
    anorm2, res2 = 0.0, 0.0
    for it in range(1, iter_lim + 1):
        # bidiagonalisation: beta u = A v - alpha u, alpha v = A^T u - beta v
        _csr_matvec(indptr, indices, data, v, av)
        for i in range(m):
            u[i] = av[i] - alpha * u[i]
        beta = _norm(u)
        if beta > 0.0:
            for i in range(m):
                u[i] /= beta
            _csr_matvec(t_indptr, t_indices, t_data, u, atu)
            for i in range(n):
                v[i] = atu[i] - beta * v[i]
            alpha = _norm(v)
            if alpha > 0.0:
                for i in range(n):
                    v[i] /= alpha
        anorm2 += alpha * alpha + beta * beta + damp * damp
        # the damping rotation, then the plane rotation that eliminates beta
        rhobar1 = np.sqrt(rhobar * rhobar + damp * damp)
        cs1, sn1 = rhobar / rhobar1, damp / rhobar1
        psi = sn1 * phibar
        phibar = cs1 * phibar
        rho = np.sqrt(rhobar1 * rhobar1 + beta * beta)
        cs, sn = rhobar1 / rho, beta / rho
        theta = sn * alpha
        rhobar = -cs * alpha
        phi = cs * phibar
        phibar = sn * phibar
        tau = sn * phi
        t1, t2 = phi / rho, -theta / rho
        xx = 0.0
        for i in range(n):
            x[i] += t1 * w[i]
            w[i] = v[i] + t2 * w[i]
            xx += x[i] * x[i]
        # stopping rules 1 and 2 of the paper (norm of x computed, not estimated)
        res2 += psi * psi
        rnorm = np.sqrt(phibar * phibar + res2)
        anorm = np.sqrt(anorm2)
        arnorm = alpha * abs(tau)
        if rnorm <= (btol + atol * anorm * np.sqrt(xx) / bnorm) * bnorm:
            return x, it, 1
        if anorm * rnorm > 0.0 and arnorm <= atol * anorm * rnorm:
            return x, it, 2
    return x, iter_lim, 7


def lsqr(a, b, damp=0.0, atol=1e-6, btol=1e-6, iter_lim=None):
    """Solve ``min |a x - b|^2 + damp^2 |x|^2`` by LSQR.

    Parameters
    ----------
    a : (m, n) scipy sparse matrix
        The system matrix (any sparse format; converted to CSR).
    b : (m,) float
        Right-hand side.
    damp : float
        Damping (Tikhonov) factor, in the units of ``a``.
    atol, btol : float
        Stopping tolerances of Paige and Saunders (relative errors of ``a``
        and ``b``).
    iter_lim : int, optional
        Most iterations (default ``2 n``).

    Returns
    -------
    x : (n,) float
        The solution estimate.
    iterations : int
        Iterations done.
    stop : int
        0 ``b`` or ``a^T b`` is zero (x = 0); 1 the residual is small
        (compatible system); 2 the normal-equation residual is small (least
        squares solution); 7 ``iter_lim`` reached.
    """
    a = sp.csr_matrix(a, dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    if b.shape != (a.shape[0],):
        raise ValueError(f"lsqr: b has shape {b.shape}, expected ({a.shape[0]},)")
    at = a.T.tocsr()
    iters = 2 * a.shape[1] if iter_lim is None else int(iter_lim)
    return _lsqr(a.indptr.astype(np.int64), a.indices.astype(np.int64), a.data,
                 at.indptr.astype(np.int64), at.indices.astype(np.int64), at.data,
                 b, float(damp), float(atol), float(btol), iters)
