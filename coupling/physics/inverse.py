"""Inverse displacement: from the virgin stress to the stress-free shape of the DEM zone.

Plane strain, tension positive (the reference paper's Eqs. 35-45): the strain
of the target stress, ``eps = D^-1 sigma``; its displacement ``u`` with
``u(x0) = 0`` and no rotation; the stress-free configuration ``x' = x - u(x)``.

* A uniform stress gives the affine ``u = [eps](x - x0)``, inverted exactly:
  ``x = x0 + (I - [eps])^-1 (x' - x0)`` (:class:`AffineMap`).
* A field is integrated in the least-squares sense, ``min ∫ |sym grad u -
  eps|^2`` over the zone (P2 triangles), with the mean displacement and mean
  rotation zero, then shifted so that ``u(x0) = 0`` (from the field's affine
  part where ``x0`` lies outside the zone). What ``eps`` has that no
  displacement can give is reported as the incompatibility
  (:class:`FieldMap`). A geostatic field is linear in depth, hence exactly
  integrable; a continuum field computed under gravity is compatible up to the
  discretisation.
"""
import numpy as np
from scipy.sparse.linalg import spsolve
from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, LinearForm, asm
from skfem.helpers import ddot, sym_grad

from fem.elasticity import skfem_mesh, strain_from_stress, vector_at
from fem.locate import Locator
from fem.polygon_mesh import mesh_polygon


class AffineMap:
    """``u(x) = [eps](x - x0)`` of a uniform stress.

    Parameters
    ----------
    stress : (3,) float
        ``(sxx, syy, sxy)`` [Pa].
    E, nu : float
        Plane-strain Young's modulus [Pa] and Poisson's ratio.
    x0 : (2,) float
        Fixed point [m] (may lie outside the zone).
    """

    incompatibility = 0.0

    def __init__(self, stress, E, nu, x0):
        exx, eyy, exy = strain_from_stress(np.asarray(stress, float), E, nu)
        self.eps = np.array([[exx, exy], [exy, eyy]])
        self.x0 = np.asarray(x0, float)

    def u(self, x):
        """Displacement [m] at current-configuration points (m, 2)."""
        return (np.atleast_2d(x) - self.x0) @ self.eps.T

    def to_free(self, x):
        """Stress-free positions ``x - u(x)`` of current positions."""
        x = np.atleast_2d(np.asarray(x, float))
        return x - self.u(x)

    def to_current(self, xf):
        """Current positions of stress-free positions: ``x0 + (I - eps)^-1 (x' - x0)``."""
        xf = np.atleast_2d(np.asarray(xf, float))
        return self.x0 + np.linalg.solve(np.eye(2) - self.eps, (xf - self.x0).T).T


class FieldMap:
    """Least-squares displacement of a strain field over the zone (see the module docstring).

    Parameters
    ----------
    stress_at : callable
        ``(m, 2) -> (m, 3)`` target stress [Pa] in the current configuration.
    loops : list of (m, 2) arrays
        The zone [outer, holes...] [m].
    E, nu : float
    x0 : (2,) float
    size : float
        Edge length of the integration mesh [m].
    """

    def __init__(self, stress_at, loops, E, nu, x0, size):
        self.mesh = mesh_polygon(loops, size)
        self.x0 = np.asarray(x0, float)
        skm = skfem_mesh(self.mesh)
        self.basis = Basis(skm, ElementVector(ElementTriP2()), intorder=4)
        self.locator = Locator(self.mesh.p, self.mesh.t)
        u, self.incompatibility = _integrate(self.basis, stress_at, E, nu)
        self._u = u
        self._u -= np.tile(self._at(self.x0[None, :])[0], len(u) // 2)       # u(x0) = 0 (interleaved dofs)

    def _fe(self, x):
        elem, bary = self.locator.find(x, "points", extrapolate=True)
        return vector_at(self.basis, self._u, elem, bary)

    def _at(self, x):
        """u at x: the FE field inside the zone, its affine part outside (for x0 off the zone)."""
        x = np.atleast_2d(x)
        try:
            self.locator.find(x, "x0")
            return self._fe(x)
        except ValueError:
            pass
        nodes = self.basis.doflocs[:, self.basis.nodal_dofs[0]].T
        vals = self._fe(nodes)
        design = np.column_stack([np.ones(len(nodes)), nodes])
        coef, *_ = np.linalg.lstsq(design, vals, rcond=None)
        return np.column_stack([np.ones(len(x)), x]) @ coef

    def u(self, x):
        """Displacement [m] at current-configuration points (m, 2) (linear extrapolation just outside)."""
        return self._fe(np.atleast_2d(np.asarray(x, float)))

    def to_free(self, x):
        x = np.atleast_2d(np.asarray(x, float))
        return x - self.u(x)

    def to_current(self, xf, iterations=8):
        """Solve ``x - u(x) = x'`` by fixed-point iteration (u is small: it converges in a few)."""
        xf = np.atleast_2d(np.asarray(xf, float))
        x = xf.copy()
        for _ in range(iterations):
            x_new = xf + self.u(x)
            if np.max(np.abs(x_new - x), initial=0.0) <= 1e-15 * max(1.0, np.abs(xf).max()):
                return x_new
            x = x_new
        return x


def _integrate(basis, stress_at, E, nu):
    """P2 displacement minimising ∫|sym grad u - eps|^2, mean u = 0, mean rotation = 0."""
    xq = basis.mapping.F(basis.X)                       # (2, k, q)
    pts = xq.reshape(2, -1).T
    exx, eyy, exy = strain_from_stress(stress_at(pts), E, nu).T
    shape = xq.shape[1:]
    eps = np.array([[exx.reshape(shape), exy.reshape(shape)], [exy.reshape(shape), eyy.reshape(shape)]])

    @BilinearForm
    def a(u, v, w):
        return ddot(sym_grad(u), sym_grad(v))

    @LinearForm
    def b(v, w):
        return ddot(w["eps"], sym_grad(v))

    @LinearForm
    def mean_x(v, w):
        return v[0]

    @LinearForm
    def mean_y(v, w):
        return v[1]

    @LinearForm
    def mean_rot(v, w):
        g = v.grad
        return 0.5 * (g[1, 0] - g[0, 1])

    K = asm(a, basis)
    f = asm(b, basis, eps=eps)
    # the misfit does not change under a rigid motion: pin three DOFs (a sparse SPD solve; constraint rows
    # with every DOF in them would fill the factorisation), then take out the rigid motion that makes the
    # mean displacement and the mean rotation zero
    pinned = _pinned_dofs(basis)
    free = np.setdiff1d(np.arange(basis.N), pinned)
    u = np.zeros(basis.N)
    u[free] = spsolve(K[free][:, free].tocsc(), f[free])
    C = np.vstack([asm(mean_x, basis), asm(mean_y, basis), asm(mean_rot, basis)])
    R = _rigid_modes(basis)
    u -= R @ np.linalg.solve(C @ R, C @ u)
    # incompatibility: the misfit left over, relative to the strain field (L2 norms)
    g = basis.interpolate(u).grad
    e_u = 0.5 * (g + np.swapaxes(g, 0, 1))
    dx = basis.dx
    misfit = np.sqrt(np.sum(np.sum((e_u - eps) ** 2, axis=(0, 1)) * dx))
    size = np.sqrt(np.sum(np.sum(eps**2, axis=(0, 1)) * dx))
    return u, float(misfit / size) if size > 0 else 0.0


def _rigid_modes(basis):
    """(N, 3) the translations x, y and the rotation about the centroid, as DOF vectors of the vector basis."""
    xy = basis.doflocs                                   # (2, N): where each DOF sits
    c = xy.mean(axis=1, keepdims=True)
    is_x = np.zeros(basis.N, bool)
    is_x[basis.nodal_dofs[0]] = True
    if basis.facet_dofs.size:
        is_x[basis.facet_dofs[0]] = True
    R = np.zeros((basis.N, 3))
    R[is_x, 0] = 1.0
    R[~is_x, 1] = 1.0
    R[is_x, 2] = -(xy[1, is_x] - c[1, 0])
    R[~is_x, 2] = xy[0, ~is_x] - c[0, 0]
    return R


def _pinned_dofs(basis):
    """Three DOFs that hold the mesh against rigid motion: a vertex both ways, the farthest one across."""
    p = basis.mesh.p
    a = int(np.argmin(np.sum((p - p.mean(axis=1, keepdims=True)) ** 2, axis=0)))
    b = int(np.argmax(np.sum((p - p[:, [a]]) ** 2, axis=0)))
    across = 1 if abs(p[0, b] - p[0, a]) >= abs(p[1, b] - p[1, a]) else 0
    d = basis.nodal_dofs
    return np.array([d[0, a], d[1, a], d[across, b]], np.int64)


def displacement_map(target, loops, E, nu, x0, size):
    """:class:`AffineMap` for a uniform target, :class:`FieldMap` otherwise."""
    if target.constant is not None:
        return AffineMap(target.constant, E, nu, x0)
    return FieldMap(target.stress_at, loops, E, nu, x0, size)


def free_loops(dmap, loops, spacing):
    """The boundary S' = S - u(S): each loop densified to ``spacing`` [m] (an affine map keeps edges
    straight, so its loops are mapped vertex by vertex), then mapped."""
    out = []
    for poly in loops:
        poly = np.asarray(poly, float)
        if isinstance(dmap, AffineMap):
            out.append(dmap.to_free(poly))
            continue
        pts = []
        for a, b in zip(poly, np.roll(poly, -1, axis=0)):
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
            pts.append(a + np.linspace(0.0, 1.0, k, endpoint=False)[:, None] * (b - a))
        out.append(dmap.to_free(np.vstack(pts)))
    return out
