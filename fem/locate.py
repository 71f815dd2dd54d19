"""Which triangle holds a point, and where in it (barycentric coordinates)."""
import numpy as np
from scipy.spatial import cKDTree


class OutsideMeshError(ValueError):
    """Points that lie in no element of the mesh."""


class Locator:
    """Point location in a triangle mesh (centroid k-d tree, then a barycentric test).

    Parameters
    ----------
    p : (n, 2) float
        Node coordinates [m].
    t : (k, 3) int
        Triangles.
    """

    def __init__(self, p, t):
        self.p = np.asarray(p, float)
        self.t = np.asarray(t, np.int64)
        a, b, c = (self.p[self.t[:, k]] for k in range(3))
        self._a = a
        m = np.stack([b - a, c - a], axis=2)             # (k, 2, 2): columns b-a, c-a
        self._inv = np.linalg.inv(m)
        self._tree = cKDTree((a + b + c) / 3.0)
        lo = np.minimum(np.minimum(a, b), c)
        hi = np.maximum(np.maximum(a, b), c)
        self._box = (lo, hi)
        self._tol = 1e-10

    def barycentric(self, x, elements):
        """(m, 3) barycentric coordinates of points ``x`` (m, 2) in triangles ``elements`` (m,)."""
        rel = x - self._a[elements]
        st = np.einsum("mij,mj->mi", self._inv[elements], rel)
        return np.column_stack([1.0 - st[:, 0] - st[:, 1], st[:, 0], st[:, 1]])

    def find(self, x, what="points", extrapolate=False):
        """Containing triangle and barycentric coordinates of each point.

        Parameters
        ----------
        x : (m, 2) float
            Points [m].
        what : str
            What the points are, for the error message.
        extrapolate : bool
            For points outside the mesh, return the triangle with the
            nearest centroid and the (partly negative) barycentric
            coordinates in it, instead of raising: fields then extend
            linearly across the boundary (for points just outside it).

        Returns
        -------
        elements : (m,) int
        bary : (m, 3) float

        Raises
        ------
        OutsideMeshError
            Naming how many points lie outside the mesh and the first of them.
        """
        x = np.atleast_2d(np.asarray(x, float))
        m = len(x)
        elem = np.full(m, -1, np.int64)
        bary = np.zeros((m, 3))
        todo = np.arange(m)
        for k in (6, 24):
            if len(todo) == 0:
                break
            k = min(k, len(self.t))
            _, cand = self._tree.query(x[todo], k=k)
            cand = cand.reshape(len(todo), k)
            for col in range(k):
                if len(todo) == 0:
                    break
                e = cand[:, col]
                b = self.barycentric(x[todo], e)
                ok = b.min(axis=1) >= -self._tol
                elem[todo[ok]] = e[ok]
                bary[todo[ok]] = b[ok]
                todo, cand = todo[~ok], cand[~ok]
        for q in todo:                     # stretched elements: every triangle whose box holds the point
            lo, hi = self._box
            e = np.flatnonzero(np.all((lo <= x[q] + 1e-12) & (hi >= x[q] - 1e-12), axis=1))
            if len(e):
                b = self.barycentric(np.repeat(x[q][None, :], len(e), 0), e)
                best = int(np.argmax(b.min(axis=1)))
                if b[best].min() >= -self._tol:
                    elem[q], bary[q] = e[best], b[best]
        out = np.flatnonzero(elem < 0)
        if len(out) and extrapolate:
            _, e = self._tree.query(x[out])
            elem[out], bary[out] = e, self.barycentric(x[out], e)
            return elem, bary
        if len(out):
            raise OutsideMeshError(f"{len(out)} of {m} {what} lie outside the mesh, the first at "
                                   f"({x[out[0], 0]:.6g}, {x[out[0], 1]:.6g}) m")
        return elem, bary
