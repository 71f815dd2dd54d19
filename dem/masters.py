"""Master nodes: a linear elastic body, condensed onto a few nodes, that drives some particles.

An outside body (to dem: any linear spring system) reaches the assembly
through ``k`` master nodes. Each *slave* particle p follows them through
fixed weights, ``x_p = x_p0 + sum_c w_pc u_node(p,c)``, and the masters
receive the slaves' forces back through the same weights (the transpose):

    M a = f_0 - S u + W^T F_slaves - damping ,

``S`` the body's stiffness on the masters (a dense symmetric matrix), ``f_0``
a constant force, ``F_slaves`` each slave's resultant (pairs, weight, external
load). Masters have a lumped mass, non-viscous damping as the particles, and
may hold single DOFs. :func:`master_step` advances them in the central
difference scheme between the pair forces and the particles' integration
(:func:`run_coupled_steps`); :func:`master_step_reference` is its numpy twin.
"""
from dataclasses import dataclass, field

import numba
import numpy as np

from .kernels import integrate, pair_forces
from .stiffness import assemble, engaged_pairs


@dataclass
class Masters:
    """Master nodes and their slave particles.

    Attributes
    ----------
    slaves : (m,) int64
        Slave particle ids (distinct).
    nodes : (m, c) int64
        Master node of each weight (indices into the masters).
    weights : (m, c) float
        ``w_pc``: each row sums to 1 (a rigid translation of the masters moves
        the slaves alike).
    stiffness : (2k, 2k) float
        ``S`` [N/m per metre], DOFs node by node (x, y).
    force0 : (k, 2) float
        Constant force on the masters [N/m].
    mass : (k,) float
        Lumped mass per master [kg/m] (see :func:`scaled_mass`).
    fixed : (k, 2) bool
        Held master DOFs.
    u, v : (k, 2) float
        Displacement since the start [m] and velocity [m/s] of each master.
    force : (k, 2) float
        Resultant on each master at the last step, before damping [N/m].
    """

    slaves: np.ndarray
    nodes: np.ndarray
    weights: np.ndarray
    stiffness: np.ndarray
    force0: np.ndarray
    mass: np.ndarray
    fixed: np.ndarray = None
    u: np.ndarray = None
    v: np.ndarray = None
    force: np.ndarray = field(default=None)

    def __post_init__(self):
        self.slaves = np.ascontiguousarray(self.slaves, np.int64)
        self.nodes = np.ascontiguousarray(self.nodes, np.int64)
        self.weights = np.ascontiguousarray(self.weights, float)
        self.stiffness = np.ascontiguousarray(self.stiffness, float)
        self.force0 = np.ascontiguousarray(self.force0, float)
        self.mass = np.ascontiguousarray(self.mass, float)
        k = len(self.mass)
        for name in ("u", "v", "force"):
            value = getattr(self, name)
            setattr(self, name, np.zeros((k, 2)) if value is None else np.array(value, float))
        if self.fixed is None:
            self.fixed = np.zeros((k, 2), bool)
        self.fixed = np.ascontiguousarray(self.fixed, bool)

    @property
    def k(self):
        """Number of master nodes."""
        return len(self.mass)

    def validate(self, n_particles):
        """Shapes, ranges and values; ValueError naming the array."""
        m, k = len(self.slaves), self.k
        c = self.weights.shape[1] if self.weights.ndim == 2 else -1
        shapes = {"nodes": (m, c), "weights": (m, c), "stiffness": (2 * k, 2 * k), "force0": (k, 2),
                  "fixed": (k, 2), "u": (k, 2), "v": (k, 2), "force": (k, 2)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"masters.{name}: expected shape {shape}, got {getattr(self, name).shape}")
        if m and (self.slaves.min() < 0 or self.slaves.max() >= n_particles):
            raise ValueError(f"masters.slaves: particle ids must lie in [0, {n_particles})")
        if len(np.unique(self.slaves)) != m:
            raise ValueError("masters.slaves: a particle is a slave twice")
        if m and (self.nodes.min() < 0 or self.nodes.max() >= k):
            raise ValueError(f"masters.nodes: master indices must lie in [0, {k})")
        for name in ("weights", "stiffness", "force0", "mass", "u", "v"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"masters.{name}: non-finite values")
        if np.any(self.mass <= 0):
            raise ValueError("masters.mass: must be positive")
        if m and not np.allclose(self.weights.sum(axis=1), 1.0, atol=1e-9):
            raise ValueError("masters.weights: each slave's weights must sum to 1")

    def to_slaves(self, u):
        """Master vectors (k, 2) -> slave vectors (m, 2): ``sum_c w_pc u_node(p,c)``."""
        return np.einsum("pc,pcd->pd", self.weights, np.asarray(u, float)[self.nodes])

    def to_masters(self, f):
        """Slave vectors (m, 2) -> master vectors (k, 2): ``W^T f``."""
        out = np.zeros((self.k, 2))
        for c in range(self.weights.shape[1]):
            np.add.at(out, self.nodes[:, c], self.weights[:, c, None] * np.asarray(f, float))
        return out

    def energies(self):
        """Kinetic and elastic energy of the masters [J/m]: ½ m v², ½ uᵀ S u."""
        u = self.u.ravel()
        return 0.5 * float(np.sum(self.mass[:, None] * self.v ** 2)), 0.5 * float(u @ (self.stiffness @ u))


def lumped_mass(masters_nodes, weights, slave_mass, k):
    """Lumped master masses [kg/m]: ``sum_p w_pn^2 m_p``, scaled to carry the slaves' total mass."""
    diag = np.zeros(k)
    for c in range(weights.shape[1]):
        np.add.at(diag, masters_nodes[:, c], weights[:, c] ** 2 * slave_mass)
    total = float(np.sum(slave_mass))
    return diag * (total / diag.sum()) if diag.sum() > 0 else np.full(k, total / max(k, 1))


def scaled_mass(assembly, law, masters, dt, alpha, margin=0.5):
    """Master masses raised where a master alone would be stiffer than the time step ``dt`` allows.

    A master's stiffness is bounded by its Gershgorin row sum: ``S``'s row
    plus, through the weights, the pair stiffness of its slaves. Its mass is
    raised (mass scaling; a quasi-static state does not depend on masses) to
    ``(1 + alpha) dt^2 G / (4 margin)`` where that exceeds the lumped mass.

    Returns
    -------
    (k,) float
    """
    a = assembly
    eng = engaged_pairs(a)
    k_net = assemble(a.x, a.r, a.pi[eng], a.pj[eng], law.kn, law.kt)
    rows = np.asarray(abs(k_net).sum(axis=1)).ravel().reshape(-1, 3)[:, :2].max(axis=1)
    g = np.abs(masters.stiffness).sum(axis=1).reshape(-1, 2).max(axis=1)
    wsum = np.abs(masters.weights).sum(axis=1)
    for c in range(masters.weights.shape[1]):
        np.add.at(g, masters.nodes[:, c], np.abs(masters.weights[:, c]) * wsum * rows[masters.slaves])
    need = (1.0 + alpha) * dt * dt * g / (4.0 * margin)
    return np.maximum(masters.mass, need)


# ------------------------------------------------------------------ kernels
@numba.njit(cache=True, parallel=True, fastmath={"reassoc"})
def rock_force(stiffness, force0, u, fm):
    """``fm = force0 - S u`` (k, 2) [N/m]: the dense product, row by row in parallel (memory bound).

    Each row is one contiguous dot product with the flattened ``u``; only
    reassociation is allowed (so the row's sum vectorises; NaN and inf still
    propagate), and a row is summed by one thread in a fixed order, so the
    result does not depend on the thread count.
    """
    k = force0.shape[0]
    uf = u.ravel()
    for i in numba.prange(2 * k):
        row = stiffness[i]
        acc = 0.0
        for j in range(2 * k):
            acc += row[j] * uf[j]
        fm[i // 2, i % 2] = force0[i // 2, i % 2] - acc


@numba.njit(cache=True)
def master_step(slaves, nodes, weights, stiffness, force0, mass, fixed, u, v, fm, fpair, ptr, ent, pmass,
                gx, gy, f_ext, has_ext, alpha, dt, v_pre):
    """One step of the masters; sets the slaves' prescribed velocities ``v_pre``.

    Parameters
    ----------
    slaves, nodes, weights, stiffness, force0, mass, fixed, u, v : as :class:`Masters`
        (``u``, ``v`` updated: ``v`` to the half step ahead, ``u`` to the step ahead).
    fm : (k, 2) float
        Output: each master's resultant before damping [N/m].
    fpair, ptr, ent : the pair forces of this step and the per-particle CSR of pairs (:mod:`dem.kernels`).
    pmass : (n,) float
        Particle masses (the slaves' weights ``m g``).
    gx, gy : float
        Body acceleration [m/s^2].
    f_ext : (n, 2) float
        External forces; read when ``has_ext``.
    alpha : float
        Non-viscous damping factor.
    dt : float
        Time step [s].
    v_pre : (n, 2) float
        Prescribed velocities; the slaves' rows are set to ``W v``.
    """
    k = mass.shape[0]
    rock_force(stiffness, force0, u, fm)
    for s in range(slaves.shape[0]):
        p = slaves[s]
        fx = pmass[p] * gx
        fy = pmass[p] * gy
        for e in range(ptr[p], ptr[p + 1]):
            c = ent[e]
            q = c >> 1
            if c & 1:
                fx -= fpair[q, 0]
                fy -= fpair[q, 1]
            else:
                fx += fpair[q, 0]
                fy += fpair[q, 1]
        if has_ext:
            fx += f_ext[p, 0]
            fy += f_ext[p, 1]
        for c in range(nodes.shape[1]):
            fm[nodes[s, c], 0] += weights[s, c] * fx
            fm[nodes[s, c], 1] += weights[s, c] * fy
    for a in range(k):
        fx = fm[a, 0]
        fy = fm[a, 1]
        vx = v[a, 0]
        vy = v[a, 1]
        sp = np.sqrt(vx * vx + vy * vy)
        if sp > 0.0 and alpha > 0.0:
            fa = alpha * np.sqrt(fx * fx + fy * fy) / sp
            fx -= fa * vx
            fy -= fa * vy
        vx = 0.0 if fixed[a, 0] else vx + dt * fx / mass[a]
        vy = 0.0 if fixed[a, 1] else vy + dt * fy / mass[a]
        v[a, 0] = vx
        v[a, 1] = vy
        u[a, 0] += dt * vx
        u[a, 1] += dt * vy
    for s in range(slaves.shape[0]):
        p = slaves[s]
        wx = 0.0
        wy = 0.0
        for c in range(nodes.shape[1]):
            wx += weights[s, c] * v[nodes[s, c], 0]
            wy += weights[s, c] * v[nodes[s, c], 1]
        v_pre[p, 0] = wx
        v_pre[p, 1] = wy


@numba.njit(cache=True)
def run_coupled_steps(nsteps, x, v, w, theta, r, mass, inertia, pi, pj, g0, ut, state, sm, cfn, cft,
                      kn, kt, mu, sn, ss, dt, fpair, ptr, ent, f_ext, t_ext, gx, gy,
                      kinematic, v_pre, rot_fixed, alpha_t, alpha_r,
                      force, torque, reaction, reaction_m, x_ref, half_skin2, moved_before, has_ext,
                      slaves, nodes, weights, stiffness, force0, m_mass, m_fixed, m_u, m_v, m_force):
    """:func:`dem.kernels.run_steps` with masters between the pair forces and the integration.

    The master arrays follow the particle arrays (:class:`Masters`' ``slaves``,
    ``nodes``, ``weights``, ``stiffness``, ``force0``, ``mass``, ``fixed``,
    ``u``, ``v``, ``force``; see :func:`master_step`).
    Returns the number of steps done (fewer when a neighbour rebuild is due).
    """
    for s in range(nsteps):
        inc = dt if (s > 0 or moved_before) else 0.0
        pair_forces(x, v, w, r, pi, pj, g0, ut, state, sm, cfn, cft, kn, kt, mu, sn, ss, inc, fpair)
        master_step(slaves, nodes, weights, stiffness, force0, m_mass, m_fixed, m_u, m_v, m_force, fpair, ptr,
                    ent, mass, gx, gy, f_ext, has_ext, alpha_t, dt, v_pre)
        moved = integrate(x, v, w, theta, mass, inertia, fpair, ptr, ent, f_ext, t_ext, gx, gy,
                          kinematic, v_pre, rot_fixed, alpha_t, alpha_r, dt,
                          force, torque, reaction, reaction_m, x_ref, half_skin2, s == nsteps - 1,
                          has_ext)
        if moved > 0:
            return s + 1
    return nsteps


def master_step_reference(masters, fpair, pi, pj, pmass, gravity, f_ext, alpha, dt, v_pre):
    """Vectorised numpy version of :func:`master_step` on a :class:`Masters` (same in-place updates)."""
    mm = masters
    f = np.zeros((len(pmass), 2))
    np.add.at(f, pi, fpair[:, :2])
    np.add.at(f, pj, -fpair[:, :2])
    fs = f[mm.slaves] + pmass[mm.slaves, None] * np.asarray(gravity)[None, :] + f_ext[mm.slaves]
    fm = mm.force0 - (mm.stiffness @ mm.u.ravel()).reshape(-1, 2) + mm.to_masters(fs)
    mm.force[:] = fm
    sp = np.linalg.norm(mm.v, axis=1)
    fa = np.where(sp > 0, alpha * np.linalg.norm(fm, axis=1) / np.where(sp > 0, sp, 1.0), 0.0)
    vn = mm.v + dt * (fm - fa[:, None] * mm.v) / mm.mass[:, None]
    mm.v[:] = np.where(mm.fixed, 0.0, vn)
    mm.u += dt * mm.v
    v_pre[mm.slaves] = mm.to_slaves(mm.v)


__all__ = ["Masters", "lumped_mass", "master_step", "master_step_reference", "rock_force", "run_coupled_steps",
           "scaled_mass"]
