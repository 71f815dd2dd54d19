"""Plane-strain linear elasticity with scikit-fem (tension positive, SI units).

Stress components are ordered ``(sxx, syy, sxy)`` [Pa]. The solver uses P2
triangles by default; with P2 the stress is linear in each element, so it is
kept exactly as its values at the element's three corners and read anywhere
in the element by linear interpolation.
"""
from dataclasses import dataclass

import numpy as np
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, FacetBasis, LinearForm,
                   MeshTri, asm, condense, solve)
from skfem.helpers import ddot, sym_grad, trace, eye

#: reference-triangle corners, in the order of the mesh's node columns
_CORNERS = (np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), np.full(3, 1.0 / 6.0))


def check_material(E, nu, density=None):
    """Raise ValueError naming ``E``, ``nu`` or ``density`` when out of range."""
    if not (np.isfinite(E) and E > 0):
        raise ValueError(f"E: Young's modulus must be positive and finite, got {E!r} Pa")
    if not (np.isfinite(nu) and -1.0 < nu < 0.5):
        raise ValueError(f"nu: Poisson's ratio must lie in (-1, 0.5), got {nu!r}")
    if density is not None and not (np.isfinite(density) and density >= 0):
        raise ValueError(f"density: must be zero or positive, got {density!r} kg/m^3")


def lame(E, nu):
    """Lamé constants (lambda, mu) [Pa]; in plane strain these are the 3D ones."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


def strain_from_stress(s, E, nu):
    """Plane-strain strain ``(exx, eyy, exy)`` (tensor shear) of stresses ``s`` (..., 3) [Pa].

    ``exx = ((1 - nu^2) sxx - nu (1 + nu) syy) / E``, and alike for ``eyy``;
    ``exy = (1 + nu) sxy / E`` (the out-of-plane strain is zero).
    """
    s = np.asarray(s, float)
    sxx, syy, sxy = s[..., 0], s[..., 1], s[..., 2]
    exx = ((1 - nu**2) * sxx - nu * (1 + nu) * syy) / E
    eyy = ((1 - nu**2) * syy - nu * (1 + nu) * sxx) / E
    return np.stack([exx, eyy, (1 + nu) * sxy / E], axis=-1)


def stress_from_strain(e, E, nu):
    """Plane-strain stress ``(sxx, syy, sxy)`` [Pa] of strains ``(exx, eyy, exy)`` (tensor shear)."""
    lam, mu = lame(E, nu)
    e = np.asarray(e, float)
    tr = e[..., 0] + e[..., 1]
    return np.stack([lam * tr + 2 * mu * e[..., 0], lam * tr + 2 * mu * e[..., 1], 2 * mu * e[..., 2]], axis=-1)


@dataclass
class Solution:
    """A displacement field and its element-corner stresses.

    Attributes
    ----------
    basis : skfem.Basis
        The vector basis of the displacement.
    u : (N,) float
        Displacement DOFs [m].
    corner_stress : (k, 3, 3) float
        ``[element, corner, (sxx, syy, sxy)]`` [Pa].
    held : (h,) int or None
        DOFs held against the rigid motion of floating parts (see :func:`solve_elastic`).
    floating : list of (m,) int or None
        The corner nodes of each floating part.
    """

    basis: Basis
    u: np.ndarray            # None where only the stress is known (a user's stresses at points)
    corner_stress: np.ndarray
    held: np.ndarray = None
    floating: list = None

    def displacement_at_nodes(self):
        """(n, 2) displacement [m] at the mesh's corner nodes."""
        return self.u[self.basis.nodal_dofs].T


def skfem_mesh(mesh):
    """A ``skfem.MeshTri`` of an :class:`fem.mesh.FEMesh` (same node and element order)."""
    return MeshTri(np.ascontiguousarray(mesh.p.T), np.ascontiguousarray(mesh.t.T), sort_t=False)


def facets_of_edges(m, edges):
    """Indices of the facets of ``skfem.MeshTri`` ``m`` given as node pairs (e, 2)."""
    n = m.p.shape[1]
    key = m.facets[0] * n + m.facets[1]           # skfem keeps each facet's nodes sorted
    e = np.sort(np.asarray(edges, np.int64), axis=1)
    want = e[:, 0] * n + e[:, 1]
    order = np.argsort(key)
    pos = np.searchsorted(key[order], want)
    pos = np.minimum(pos, len(key) - 1)
    found = key[order][pos] == want
    if not np.all(found):
        raise ValueError(f"{np.count_nonzero(~found)} line-group edges are not edges of the triangles")
    return order[pos]


def vector_basis(m, order, elements=None):
    """The P1/P2 vector basis on ``m`` (integration exact for the stiffness), optionally on some elements."""
    elem = ElementVector(ElementTriP2() if order == 2 else ElementTriP1())
    return Basis(m, elem, intorder=2 * order, elements=elements)


def stiffness_matrix(basis, E, nu):
    """The plane-strain stiffness matrix ∫ eps(v) : C : eps(u) dA."""
    lam, mu = lame(E, nu)

    @BilinearForm
    def stiffness(u, v, w):
        eps_u, eps_v = sym_grad(u), sym_grad(v)
        return ddot(2 * mu * eps_u + lam * eye(trace(eps_u), 2), eps_v)
    return asm(stiffness, basis)


def _weight(basis, body):
    """The load vector of a uniform body force ``body`` [N/m^3]."""
    bx, by = (float(c) for c in body)

    @LinearForm
    def weight(v, w):
        return bx * v[0] + by * v[1]
    return asm(weight, basis)


def solve_elastic(mesh, E, nu, *, body=(0.0, 0.0), fixed=None, traction=None, order=2, elements=None,
                  point_loads=None):
    """Plane-strain elastic solve.

    Parameters
    ----------
    mesh : fem.mesh.FEMesh
    E, nu : float
        Young's modulus [Pa] and Poisson's ratio.
    body : (2,) float
        Body force per unit volume [N/m^3], e.g. ``(0, -density g)``.
    fixed : dict of str -> str
        Line group -> the fixed components: ``"x"`` (roller on a vertical
        side), ``"y"`` or ``"xy"`` (zero displacement).
    traction : dict of str -> (3,) float
        Line group -> a stress ``(sxx, syy, sxy)`` [Pa] whose traction
        ``sigma n`` (n the outward normal) acts on that part of the boundary.
    order : int
        1 or 2 (Lagrange triangles).
    elements : (k,) int, optional
        Solve on these triangles only (e.g. the rock with the DEM zone taken
        out); DOFs of no such triangle are zero. A part with no fixed DOF
        (a body left floating) is held at three DOFs -- a node both ways and
        a second one across -- against rigid motion; its loads should be in
        balance (what does not balance goes into those supports).
    point_loads : (dofs, values), optional
        Forces [N/m] added at displacement DOFs of the basis.

    Returns
    -------
    Solution
        ``held`` lists the DOFs held on floating parts, ``floating`` their
        corner nodes (empty if none).
    """
    check_material(E, nu)
    fixed, traction = dict(fixed or {}), dict(traction or {})
    mesh.require(lines=list(fixed) + list(traction))
    m = skfem_mesh(mesh)
    basis = vector_basis(m, order, elements)
    elem = basis.elem
    K = stiffness_matrix(basis, E, nu)
    f = _weight(basis, body)
    for name, s in traction.items():
        fb = FacetBasis(m, elem, facets=facets_of_edges(m, mesh.lines[name]), intorder=2 * order)
        sxx, syy, sxy = (float(c) for c in s)

        @LinearForm
        def load(v, w):
            n = w.n
            return (sxx * n[0] + sxy * n[1]) * v[0] + (sxy * n[0] + syy * n[1]) * v[1]

        f = f + asm(load, fb)
    if point_loads is not None:
        np.add.at(f, np.asarray(point_loads[0], np.int64), np.asarray(point_loads[1], float))
    dofs = []
    for name, comps in fixed.items():
        if not comps or set(comps) - {"x", "y"}:
            raise ValueError(f"fixed['{name}']: expected 'x', 'y' or 'xy', got {comps!r}")
        d = basis.get_dofs(facets=facets_of_edges(m, mesh.lines[name]))
        dofs += [d.all(f"u^{1 if c == 'x' else 2}") for c in comps]
    D = np.unique(np.concatenate(dofs)) if dofs else np.zeros(0, np.int64)
    held = np.zeros(0, np.int64)
    if elements is None:
        refuse_unsupported(mesh, m, basis, D)
        floating = []
    else:
        unused = np.flatnonzero(np.asarray(abs(K).sum(axis=1)).ravel() == 0.0)
        held, floating = _hold_floating(basis, np.asarray(elements), D)
        D = np.unique(np.concatenate([D, unused, held]))
    u = _solve(K, f, D)
    return Solution(basis, u, corner_stress(basis, u, E, nu), held, floating)


def _solve(K, f, D):
    """Displacements of the condensed system; ValueError if it is singular or the result not finite.

    The residual of the solved equations is checked too: a nearly singular
    matrix (a part held by too little) can come out of the factorisation
    with finite but meaningless displacements.
    """
    import warnings

    from scipy.sparse.linalg import MatrixRankWarning

    singular = ("the far-field stiffness matrix is singular: a part of the mesh is not held by the supports, "
                "or E is out of range")
    with warnings.catch_warnings():
        warnings.simplefilter("error", MatrixRankWarning)
        warnings.simplefilter("ignore", RuntimeWarning)     # overflow shows as a non-finite result below
        try:
            A, b, x, I = condense(K, f, D=D)
            u = solve(A, b, x, I)
        except MatrixRankWarning:
            raise ValueError(singular) from None
    if not np.all(np.isfinite(u)):
        raise ValueError("the far-field displacements are not finite (E, density or the loads out of range)")
    size = np.linalg.norm(b) + np.linalg.norm(A @ u[I])
    if size > 0 and np.linalg.norm(A @ u[I] - b) > 1e-6 * size:
        raise ValueError(singular)
    return u


def edge_parts(m, elements=None):
    """Parts of a triangle mesh connected through shared edges (a shared node alone is a hinge).

    Parameters
    ----------
    m : skfem.MeshTri
    elements : (k,) int, optional
        Only these triangles (default all).

    Returns
    -------
    list of (j,) int arrays
        The triangles of each part, largest part first.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nt = m.t.shape[1]
    keep = np.zeros(nt, bool)
    keep[np.arange(nt) if elements is None else np.asarray(elements, np.int64)] = True
    a, b = m.f2t
    inner = (a >= 0) & (b >= 0)
    inner[inner] = keep[a[inner]] & keep[b[inner]]
    adj = coo_matrix((np.ones(inner.sum()), (a[inner], b[inner])), shape=(nt, nt))
    _, label = connected_components(adj, directed=False)
    parts = [np.flatnonzero((label == k) & keep) for k in np.unique(label[keep])]
    return sorted(parts, key=len, reverse=True)


def refuse_unsupported(mesh, m, basis, fixed, elements=None,
                       why="so the gravity solve would leave them free to move"):
    """MeshError naming the triangles of any part that the fixed DOFs do not hold against rigid motion.

    A part joined to the rest by a node alone, or by nothing, would make the
    stiffness singular: its displacement is then any rigid motion.

    Parameters
    ----------
    mesh : fem.mesh.FEMesh
    m : skfem.MeshTri
    basis : skfem.Basis
        The vector basis whose DOFs ``fixed`` indexes.
    fixed : (d,) int
        Held DOFs.
    elements : (k,) int, optional
        Only the parts of these triangles (default all).
    why : str
        The end of the message: what the unheld part would do.
    """
    from .mesh import MeshError

    is_fixed = np.zeros(basis.N, bool)
    is_fixed[fixed] = True
    for part in edge_parts(m, elements):
        nodes = np.unique(m.t[:, part])
        xy = m.p[:, nodes] - m.p[:, nodes].mean(axis=1, keepdims=True)
        rows = []
        for c in (0, 1):
            held = is_fixed[basis.nodal_dofs[c, nodes]]
            mode = np.zeros((held.sum(), 3))
            mode[:, c] = 1.0
            mode[:, 2] = -xy[1, held] if c == 0 else xy[0, held]
            rows.append(mode)
        modes = np.vstack(rows)
        scale = max(float(np.ptp(m.p, axis=1).max()), 1e-300)
        modes[:, 2] /= scale
        if len(modes) < 3 or np.linalg.matrix_rank(modes, tol=1e-9) < 3:
            groups = [name for name, idx in mesh.surfaces.items() if np.isin(part, idx).any()]
            shown = ", ".join(str(int(e) + 1) for e in part[:5]) + (" ..." if len(part) > 5 else "")
            raise MeshError(f"{mesh.source}: {len(part)} triangle(s) of group {', '.join(groups) or '(none)'} "
                            f"(number {shown}, counting the file's triangles from 1) are not held by the supports: "
                            f"they share no edge with the supported mesh (joined by a node or by nothing), {why}; "
                            "remove them or mesh them into the model")


def _hold_floating(basis, elements, fixed):
    """Three DOFs per connected part of ``elements`` that has no fixed DOF (none for the others)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = basis.mesh
    t = m.t[:, elements]
    rows = np.repeat(np.arange(t.shape[1]), 3)
    node_elem = coo_matrix((np.ones(rows.size), (t.T.ravel(), rows)), shape=(m.p.shape[1], t.shape[1])).tocsr()
    adj = node_elem.T @ node_elem                          # elements sharing a node
    n_parts, part = connected_components(adj, directed=False)
    is_fixed = np.zeros(basis.N, bool)
    is_fixed[fixed] = True
    held, floating = [], []
    for k in range(n_parts):
        nodes = np.unique(t[:, part == k])
        dofs = basis.nodal_dofs[:, nodes]
        if is_fixed[dofs].any():
            continue
        xy = m.p[:, nodes]
        a = int(np.argmin(np.sum((xy - xy.mean(axis=1, keepdims=True)) ** 2, axis=0)))
        b = int(np.argmax(np.sum((xy - xy[:, [a]]) ** 2, axis=0)))
        across = 1 if abs(xy[0, b] - xy[0, a]) >= abs(xy[1, b] - xy[1, a]) else 0
        held += [dofs[0, a], dofs[1, a], dofs[across, b]]
        floating.append(nodes)
    return np.array(held, np.int64), floating


def boundary_flux(m, order, elements, E, nu, body, u=None, stress=None):
    """Per DOF, ``∫ (B^T sigma - N^T b) dA`` over ``elements``: the force the rest of the model exerts on them.

    The variationally consistent evaluation of ``∫ N^T sigma n ds`` on the
    boundary of the element set (divergence theorem): equal to it for an
    exact stress field, and for an FE solution in exact balance with the
    elements' body force -- its sum is the weight of the set even where the
    FE stress is not equilibrated pointwise. DOFs inside the set receive the
    FE residual (zero for a solution).

    Parameters
    ----------
    m : skfem.MeshTri
    order : int
        1 or 2.
    elements : (k,) int
    E, nu : float
    body : (2,) float
        Body force per volume [N/m^3].
    u : (N,) float, optional
        Displacement DOFs (stress from the strain of ``u``) ...
    stress : callable, optional
        ... or ``stress(points (p, 2)) -> (p, 3)`` [Pa].

    Returns
    -------
    basis : skfem.Basis
        The vector basis (its ``nodal_dofs`` / ``facet_dofs`` index the result).
    f : (N,) float
    """
    basis = vector_basis(m, order, elements)
    f_body = _weight(basis, body)
    if u is not None:
        return basis, stiffness_matrix(basis, E, nu) @ u - f_body

    @LinearForm
    def work(v, w):
        x = w.x.reshape(2, -1).T
        sg = np.asarray(stress(x), float).T.reshape((3,) + w.x.shape[1:])
        g = v.grad
        return sg[0] * g[0, 0] + sg[1] * g[1, 1] + sg[2] * (g[0, 1] + g[1, 0])
    return basis, asm(work, basis) - f_body


#: corner pairs of the element edges in scikit-fem's t2f order (the mid-side DOFs of P2)
_EDGES = ((0, 1), (1, 2), (0, 2))


def vector_at(basis, u, elements, bary):
    """A P1 or P2 vector field with DOFs ``u`` at points given by element and barycentric coordinates.

    Parameters
    ----------
    basis : skfem.Basis
        ``ElementVector(ElementTriP1())`` or ``ElementVector(ElementTriP2())`` on a MeshTri whose
        element columns are in the order of the barycentric coordinates (:func:`skfem_mesh`).
    u : (N,) float
        DOFs.
    elements : (m,) int
    bary : (m, 3) float
        As :meth:`fem.locate.Locator.find` returns them (may extrapolate: negative entries).

    Returns
    -------
    (m, 2) float
    """
    t = basis.mesh.t[:, elements].T                    # (m, 3) corner nodes
    corners = u[basis.nodal_dofs[:, t]]                # (2, m, 3)
    if basis.facet_dofs.size == 0:                     # P1: no mid-side DOFs
        return np.einsum("mk,cmk->mc", bary, corners)
    vals = np.einsum("mk,cmk->mc", bary * (2 * bary - 1), corners)
    f = basis.mesh.t2f[:, elements]
    for k, (i, j) in enumerate(_EDGES):
        vals += (4 * bary[:, i] * bary[:, j])[:, None] * u[basis.facet_dofs[:, f[k]]].T
    return vals


def corner_stress(basis, u, E, nu):
    """(k, 3, 3) stress at each element's corners from displacement DOFs ``u``."""
    cb = Basis(basis.mesh, basis.elem, quadrature=_CORNERS)
    g = cb.interpolate(u).grad                    # (2, 2, k, 3): d u_i / d x_j
    exx, eyy = g[0, 0], g[1, 1]
    exy = 0.5 * (g[0, 1] + g[1, 0])
    return stress_from_strain(np.stack([exx, eyy, exy], axis=-1), E, nu)
