"""The rock's stiffness condensed onto the DEM zone's interface: what the far field does to the zone.

With the zone taken out, the rock (every continuum element) is linear
elastic on its supports. Split its displacement DOFs into the interface's
``I`` (the hand-over's FE nodes, mid-side nodes included for P2) and the
others ``O``; a displacement ``du_I`` of the interface since the virgin state
makes the rock push back on the zone with the force

    f = f_0 - S du_I,     S = K_II - K_IO K_OO^-1 K_OI,

(the Schur complement, exact for linear elasticity: one small dense
symmetric matrix), and moves the rest of the rock by
``du_O = -K_OO^-1 K_OI du_I``. ``f_0`` is the force of the virgin state
(the zone's installed reactions mapped to the nodes).

Supports: the gravity solve's (rollers on ``left`` and ``right``, ``bottom``
fixed) when the mesh has those line groups; otherwise every outside edge of
the mesh that is not the zone's is held (an assigned stress on a mesh
without named supports).
"""
from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import splu

from .elasticity import corner_stress, facets_of_edges, refuse_unsupported, stiffness_matrix, vector_basis
from .mesh import MeshError

#: interface columns solved at once when condensing (memory: this many dense vectors of the rock's DOFs)
COLUMNS = 64


@dataclass
class CondensedRock:
    """The rock condensed onto interface nodes.

    Attributes
    ----------
    node_ids : (k,) int
        FE node ids of the interface (:meth:`fem.FarField.node_coordinates`).
    stiffness : (2k, 2k) float
        ``S`` [N/m per metre of thickness, i.e. Pa], DOFs ordered node by node
        (x, y).
    held : (k, 2) bool
        Interface DOFs that are supports of the rock (their rows and columns
        of ``S`` are zero; they stay where they are).
    basis : skfem.Basis
        The vector basis on the rock's elements.
    elements : (e,) int
        The rock's triangles.
    """

    node_ids: np.ndarray
    stiffness: np.ndarray
    held: np.ndarray
    basis: object
    elements: np.ndarray
    E: float
    nu: float
    _interface: np.ndarray = None
    _others: np.ndarray = None
    _coupling: object = None
    _factor: object = None

    def displacement(self, du_nodes):
        """The rock's displacement DOFs (N,) [m] for interface displacements ``du_nodes`` (k, 2) [m].

        ``du_O = -K_OO^-1 K_OI du_I``; zero at the supports and outside the rock.
        """
        du = np.asarray(du_nodes, float)
        if du.shape != (len(self.node_ids), 2):
            raise ValueError(f"du_nodes: expected ({len(self.node_ids)}, 2), got {du.shape}")
        u = np.zeros(self.basis.N)
        ui = np.where(self.held, 0.0, du).ravel()
        u[self._interface] = ui
        if len(self._others):
            u[self._others] = -self._factor.solve(self._coupling @ ui)
        return u

    def stress(self, du_nodes):
        """(e, 3, 3) stress change at the corners of the rock's triangles [Pa] (rows: ``elements``)."""
        return corner_stress(self.basis, self.displacement(du_nodes), self.E, self.nu)[self.elements]

    def force(self, du_nodes, f0):
        """The force of the rock on the zone at the interface nodes, ``f0 - S du`` (k, 2) [N/m]."""
        du = np.where(self.held, 0.0, np.asarray(du_nodes, float))
        return np.asarray(f0, float) - (self.stiffness @ du.ravel()).reshape(-1, 2)


def condense_rock(farfield, node_ids):
    """:class:`CondensedRock` of ``farfield``'s rock onto the FE nodes ``node_ids`` (the zone's interface).

    Parameters
    ----------
    farfield : fem.FarField
    node_ids : (k,) int
        Interface node ids (the hand-over's ``node_ids``).

    Raises
    ------
    fem.MeshError
        A part of the rock that the supports do not hold (it would float
        once the zone is excavated), naming its triangles.
    """
    node_ids = np.asarray(node_ids, np.int64)
    mesh, m = farfield.mesh, farfield.skm
    rock = np.flatnonzero(mesh.group_of_element() != list(mesh.surfaces).index(farfield.dem_group))
    basis = vector_basis(m, farfield.order, rock)
    K = stiffness_matrix(basis, farfield.E, farfield.nu).tocsr()
    supports = _support_dofs(farfield, basis, rock)
    refuse_unsupported(mesh, m, basis, supports, elements=rock,
                       why="so once the DEM zone is taken out they would float")
    dofs = farfield.node_dofs(node_ids, basis)
    used = np.asarray(abs(K).sum(axis=1)).ravel() > 0.0
    fixed = np.zeros(basis.N, bool)
    fixed[supports] = True
    fixed |= ~used
    held = fixed[dofs]
    interface = dofs.ravel()
    is_interface = np.zeros(basis.N, bool)
    is_interface[interface] = True
    others = np.flatnonzero(~fixed & ~is_interface)
    k_oo = K[others][:, others].tocsc()
    k_oi = K[others][:, interface].tocsc()
    k_ii = K[interface][:, interface].toarray()
    factor = splu(k_oo) if len(others) else None
    s = k_ii.copy()
    for c in range(0, len(interface), COLUMNS):
        block = k_oi[:, c:c + COLUMNS].toarray()
        if len(others):
            s[:, c:c + COLUMNS] -= k_oi.T @ factor.solve(block)
    s = 0.5 * (s + s.T)
    flat = held.ravel()
    s[flat, :] = 0.0
    s[:, flat] = 0.0
    if not np.all(np.isfinite(s)):
        raise MeshError(f"{mesh.source}: the rock's condensed stiffness is not finite (E out of range?)")
    return CondensedRock(node_ids, s, held, basis, rock, farfield.E, farfield.nu, interface, others, k_oi, factor)


def _support_dofs(farfield, basis, rock):
    """DOFs held by the rock's supports (see the module docstring)."""
    mesh, m = farfield.mesh, farfield.skm
    if farfield.supported:
        out = []
        for name, comps in (("left", "x"), ("right", "x"), ("bottom", "xy")):
            d = basis.get_dofs(facets=facets_of_edges(m, mesh.lines[name]))
            out += [d.all(f"u^{1 if c == 'x' else 2}") for c in comps]
        return np.unique(np.concatenate(out))
    in_rock = np.zeros(m.t.shape[1], bool)
    in_rock[rock] = True
    outside = m.boundary_facets()
    outside = outside[in_rock[m.f2t[0, outside]]]
    if len(outside) == 0:
        raise MeshError(f"{mesh.source}: the rock has no outside edge to hold it (no line groups left, right, "
                        "bottom and no mesh boundary outside the DEM zone)")
    return basis.get_dofs(facets=outside).flatten()


def rock_nodes(farfield, condensed):
    """(v,) corner node ids of the rock's triangles."""
    return np.unique(farfield.mesh.t[condensed.elements])


__all__ = ["CondensedRock", "condense_rock", "rock_nodes"]

