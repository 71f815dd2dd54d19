"""The far field during an excavation: the rock condensed onto the hand-over's nodes, as masters of the zone.

The hand-over's boundary particles become slaves of the FE interface nodes
(their trace weights: ``u_p = sum_n N_n(s_p) u_n``, the transpose gathering
their forces, a mortar-like projection onto the FE trace, so a node may
gather few particles); the rock acts on the nodes through its condensed
stiffness (:func:`fem.condensed.condense_rock`):

    f_rock = f_0 - S du,     f_0 = -W^T F_slaves(installed),

``f_0`` the force the installed particles exert, so that the installed state
is in exact equilibrium when the excavation starts. How well ``f_0`` agrees
with the rock's own virgin nodal forces ``f_FE`` (the consistent forces of the
virgin stress) is the hand-over's force balance; during the stages it is
measured against ``f_FE - S du`` (:func:`force_balance`).

After the stages the rock's displacement and stress follow from the
interface displacement (:func:`rock_fields`).
"""
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from dem.masters import Masters, lumped_mass, scaled_mass
from dem.solver import resultants
from dem.timestep import stable_time_step
from fem.condensed import condense_rock

from ..physics.handover import force_balance as balance_of


@dataclass
class RockLink:
    """The far field linked to the zone.

    Attributes
    ----------
    masters : dem.masters.Masters
        The interface nodes (one master each) and their slave particles.
    condensed : fem.condensed.CondensedRock
    force_fe : (k, 2) float
        The rock's consistent nodal forces of the virgin stress [N/m].
    n_scaled : int
        Masters whose mass was raised for the time step (:func:`dem.masters.scaled_mass`).
    """

    masters: Masters
    condensed: object
    force_fe: np.ndarray
    n_scaled: int = 0

    def rock_force(self):
        """The rock's force on the zone at the nodes now, from its own stiffness: ``f_FE - S du`` [N/m]."""
        return self.condensed.force(self.masters.u, self.force_fe)


def link(farfield, handover, assembly, law, damping, slaves):
    """Couple ``assembly`` (the zone after the core's removal) to the far field.

    Parameters
    ----------
    farfield : fem.FarField
    handover : coupling.physics.handover.Handover
    assembly : dem.Assembly
    law, damping : dem.ContactLaw, dem.Damping
    slaves : (m,) int
        The hand-over's particles, as numbered in ``assembly``.

    Returns
    -------
    RockLink
    """
    condensed = condense_rock(farfield, handover.node_ids)
    k = len(handover.node_ids)
    mass = lumped_mass(handover.particle_nodes, handover.weights, assembly.mass[slaves], k)
    m = Masters(slaves, handover.particle_nodes, handover.weights, condensed.stiffness, np.zeros((k, 2)), mass,
                fixed=condensed.held)
    m.force0 = -m.to_masters(resultants(assembly, law)[slaves, :2])
    dt_own = stable_time_step(assembly, law, damping)
    m.mass = scaled_mass(assembly, law, m, dt_own, max(damping.alpha_t, damping.alpha_r))
    return RockLink(m, condensed, handover.node_force_fe.copy(), int(np.count_nonzero(m.mass > mass)))


def force_balance(rock, assembly, law):
    """The interface's force balance now: the DEM's forces mapped to the nodes against the rock's.

    The DEM side is what the slaves need from outside to be in balance,
    ``-W^T F_slaves``; the rock's side ``f_FE - S du``. Both [N/m] at the
    nodes; :func:`coupling.physics.handover.force_balance`'s measures.
    """
    m = rock.masters
    f_dem = -m.to_masters(resultants(assembly, law)[m.slaves, :2])
    held = m.fixed
    return balance_of(np.where(held, 0.0, f_dem), np.where(held, 0.0, rock.rock_force()))


def fixed_balance(handover, assembly, slaves):
    """With the boundary held: the held particles' reactions mapped to the nodes against ``f_FE``."""
    return balance_of(handover.to_nodes(assembly.reaction[slaves]), handover.node_force_fe)


@dataclass
class FarFieldState:
    """The far field after the excavation, at its mesh's corner nodes.

    Attributes
    ----------
    displacement : (v, 2) float
        Total displacement [m]: the virgin solve's plus the excavation's.
    excavation_displacement : (v, 2) float
        Since the virgin state [m]: the rock's from the interface, the zone's
        from its particles, zero in the opening.
    stress : (v, 3) float
        [Pa]: the rock's virgin stress plus the change; in the zone, the
        particles' averaged stress; zero in the opening.
    excavated : (v,) int8
        1 for nodes in the opening.
    """

    displacement: np.ndarray
    excavation_displacement: np.ndarray
    stress: np.ndarray
    excavated: np.ndarray


def rock_fields(farfield, condensed, du_nodes, particles_x, particles_du, particles_stress, opening_nodes,
                neighbours=8):
    """The far field's nodal fields after the excavation (:class:`FarFieldState`).

    Parameters
    ----------
    farfield : fem.FarField
    condensed : fem.condensed.CondensedRock or None
        None: the zone's boundary was held (the rock does not move).
    du_nodes : (k, 2) float
        The interface's displacement since the installed state [m].
    particles_x, particles_du : (n, 2) float
        The zone's particles now and their displacement since the installed state [m].
    particles_stress : (n, 3) float
        Their averaged stress [Pa].
    opening_nodes : (v,) bool
        Corner nodes inside the opening.
    neighbours : int
        Particles averaged (inverse distance) for a node inside the zone.
    """
    mesh = farfield.mesh
    nv = len(mesh.p)
    zone_elems = mesh.surfaces[farfield.dem_group]
    in_zone = np.zeros(nv, bool)
    in_zone[np.unique(mesh.t[zone_elems])] = True
    rock = np.ones(nv, bool)
    rock_elems = np.setdiff1d(np.arange(len(mesh.t)), zone_elems)
    rock[:] = False
    rock[np.unique(mesh.t[rock_elems])] = True
    virgin_u = farfield.solution.displacement_at_nodes() if farfield.has_displacement else np.zeros((nv, 2))
    virgin_s = farfield.nodal_stress()
    du = np.zeros((nv, 2))
    ds = np.zeros((nv, 3))
    if condensed is not None:
        u = condensed.displacement(du_nodes)
        b = condensed.basis
        du = np.column_stack([u[b.nodal_dofs[0]], u[b.nodal_dofs[1]]])
        ds = _nodal_mean(mesh, condensed.elements, condensed.stress(du_nodes))
    stress = virgin_s + ds
    inner = in_zone & ~rock
    if np.any(inner):
        tree = cKDTree(particles_x)
        d, idx = tree.query(mesh.p[inner], k=min(neighbours, len(particles_x)))
        w = 1.0 / np.maximum(np.atleast_2d(d), 1e-12)
        idx = np.atleast_2d(idx)
        w /= w.sum(axis=1, keepdims=True)
        du[inner] = np.einsum("nk,nkc->nc", w, particles_du[idx])
        stress[inner] = np.einsum("nk,nkc->nc", w, particles_stress[idx])
    du[opening_nodes & inner] = 0.0
    stress[opening_nodes & inner] = 0.0
    return FarFieldState(virgin_u + du, du, stress, (opening_nodes & inner).astype(np.int8))


def _nodal_mean(mesh, elements, corner):
    """Area-weighted mean at the corner nodes of per-element corner values (e, 3, 3) of ``elements``."""
    area = mesh.areas()[elements]
    acc = np.zeros((len(mesh.p), 3))
    wsum = np.zeros(len(mesh.p))
    t = mesh.t[elements]
    for k in range(3):
        np.add.at(acc, t[:, k], area[:, None] * corner[:, k])
        np.add.at(wsum, t[:, k], area)
    return acc / np.maximum(wsum, 1e-300)[:, None]
