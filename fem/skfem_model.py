"""A user's scikit-fem model in memory: their mesh, and their solve or its stresses, as insitu's far field.

:func:`to_femesh` turns a ``skfem.MeshTri`` with named ``subdomains`` and
``boundaries`` into an :class:`fem.mesh.FEMesh` of the same nodes (node ``v``
stays node ``v``; scikit-fem numbers the facets from the nodes alone, so the
mid-side node ids ``n_vertices + facet`` are the user's too).
:func:`solution_of` takes the user's displacement (their basis and DOFs) or
their stresses at their quadrature points into a
:class:`fem.elasticity.Solution` on insitu's own P2 basis.
"""
import numpy as np

from .elasticity import Solution, corner_stress, skfem_mesh, vector_basis
from .locate import Locator
from .mesh import FEMesh

SOURCE = "<scikit-fem mesh>"


def to_femesh(mesh, source=SOURCE):
    """The :class:`fem.mesh.FEMesh` of a ``skfem.MeshTri`` (its subdomains and boundaries as groups)."""
    from skfem import MeshTri

    if not isinstance(mesh, MeshTri) or type(mesh) is not MeshTri:      # MeshTri2 (curved) is not taken
        raise ValueError(f"mesh: expected a skfem.MeshTri of straight-sided triangles, got {type(mesh).__name__}")
    subdomains = dict(mesh.subdomains or {})
    if not subdomains:
        raise ValueError("mesh: no subdomains; name the DEM zone and the rock, e.g. "
                         "mesh.with_subdomains({'dem': ..., 'rock': ...})")
    lines = {name: mesh.facets[:, np.asarray(idx, np.int64)].T for name, idx in (mesh.boundaries or {}).items()}
    surfaces = {name: np.asarray(idx, np.int64) for name, idx in subdomains.items()}
    return FEMesh(np.asarray(mesh.p, float).T, np.asarray(mesh.t, np.int64).T, surfaces, lines, source)


def solution_of(femesh, E, nu, order, displacement=None, stress=None):
    """A :class:`fem.elasticity.Solution` on insitu's basis from the user's ``(basis, u)`` or ``(xy, s)``."""
    m = skfem_mesh(femesh)
    if displacement is not None:
        return _from_displacement(femesh, m, E, nu, order, displacement)
    return _from_stress(femesh, m, stress)


def _from_displacement(femesh, m, E, nu, order, displacement):
    from skfem import ElementTriP1, ElementTriP2, ElementVector

    try:
        basis, u = displacement
    except (TypeError, ValueError):
        raise ValueError("displacement: expected (basis, u), the user's skfem basis and DOF vector") from None
    elem = getattr(basis, "elem", None)
    inner = getattr(elem, "elem", None)
    if not (isinstance(elem, ElementVector) and type(inner) in (ElementTriP1, ElementTriP2)):
        raise ValueError(f"displacement: expected a basis of ElementVector(ElementTriP1()) or "
                         f"ElementVector(ElementTriP2()), got {type(elem).__name__}")
    bm = basis.mesh
    if bm.p.shape != femesh.p.T.shape or not np.array_equal(bm.p, femesh.p.T) or bm.t.shape[1] != len(femesh.t):
        raise ValueError("displacement: the basis is on another mesh than `mesh`")
    u = np.asarray(u, float)
    if u.shape != (basis.N,) or not np.all(np.isfinite(u)):
        raise ValueError(f"displacement: expected {basis.N} finite DOFs for the basis, got shape {u.shape}")
    if type(inner) is ElementTriP2 and order != 2:
        raise ValueError("order: a P2 displacement needs order 2")
    ours = vector_basis(m, order)
    nodes = np.hstack([m.p, 0.5 * (m.p[:, m.facets[0]] + m.p[:, m.facets[1]])]) if order == 2 else m.p
    values = np.asarray(basis.interpolator(u)(nodes))            # (2, points): exact for P1 / P2 on P2 nodes
    v = np.zeros(ours.N)
    nv = m.p.shape[1]
    v[ours.nodal_dofs] = values[:, :nv]
    if order == 2:
        v[ours.facet_dofs] = values[:, nv:]
    return Solution(ours, v, corner_stress(ours, v, E, nu))


def _from_stress(femesh, m, stress):
    try:
        xy, s = (np.asarray(a, float) for a in stress)
    except (TypeError, ValueError):
        raise ValueError("stress: expected (xy (q, 2), sxx_syy_sxy (q, 3)) at the user's quadrature points") from None
    if xy.ndim != 2 or xy.shape[1] != 2 or s.shape != (len(xy), 3):
        raise ValueError(f"stress: expected xy (q, 2) and stresses (q, 3), got {xy.shape} and {s.shape}")
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(s))):
        raise ValueError("stress: a non-finite coordinate or stress")
    elem, _ = Locator(femesh.p, femesh.t).find(xy, "stress points")
    k = len(femesh.t)
    count = np.bincount(elem, minlength=k)
    if np.any(count == 0):
        raise ValueError(f"stress: {int(np.count_nonzero(count == 0))} elements hold no stress point (element "
                         f"{int(np.argmin(count))} the first); give the stresses at the quadrature points of "
                         "every element (e.g. Basis(mesh, e, intorder=2))")
    corners = femesh.p[femesh.t]                                  # (k, 3, 2)
    cs = np.empty((k, 3, 3))
    order = np.argsort(elem, kind="stable")
    starts = np.concatenate([[0], np.cumsum(count)])
    for e in range(k):
        rows = order[starts[e]:starts[e + 1]]
        if len(rows) < 3:
            cs[e] = s[rows].mean(axis=0)                          # a constant stress per element
            continue
        c = xy[rows].mean(axis=0)
        design = np.column_stack([np.ones(len(rows)), xy[rows] - c])
        coef, _, rank, _ = np.linalg.lstsq(design, s[rows], rcond=None)
        if rank < 3:
            cs[e] = s[rows].mean(axis=0)
            continue
        cs[e] = np.column_stack([np.ones(3), corners[e] - c]) @ coef
    return Solution(None, None, cs)
