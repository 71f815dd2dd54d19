"""The sparse factorisation of a symmetric positive definite network matrix, in a fill-reducing order.

SuperLU (``scipy.sparse.linalg.splu``) factorises the matrix permuted
symmetrically into the given order (:func:`dem.static.ordering.nested_dissection`)
in its symmetric mode, without pivoting (the matrix is positive definite:
the networks' stiffness shifted by a small multiple of the identity), so the
order is the one the fill follows. Measured on a bonded packing of 100 000
discs (3e5 unknowns, this machine): COLAMD 1.4e8 stored entries and ~20 s,
nested dissection 8.3e7 and ~8-10 s.
"""
import numpy as np
import scipy.sparse.linalg as sla


class Factorisation:
    """``A = L U`` of ``A[order][:, order]``; :meth:`solve` takes and returns vectors in ``A``'s own order.

    Parameters
    ----------
    matrix : scipy.sparse matrix (m, m)
        Symmetric positive definite.
    order : (m,) int
        A permutation of ``range(m)``: the elimination order.
    """

    def __init__(self, matrix, order):
        self.order = np.asarray(order, np.int64)
        a = matrix.tocsr()[self.order][:, self.order].tocsc()
        self._lu = sla.splu(a, permc_spec="NATURAL", options={"SymmetricMode": True, "DiagPivotThresh": 0.0})

    @property
    def nnz(self):
        """Entries stored in the factors."""
        return int(self._lu.L.nnz + self._lu.U.nnz)

    def solve(self, b):
        """``A^-1 b`` for a vector (m,)."""
        y = np.empty_like(np.asarray(b, float))
        y[self.order] = self._lu.solve(np.asarray(b, float)[self.order])
        return y


__all__ = ["Factorisation"]
