"""The static equilibrium of an assembly whose boundary particles follow master nodes.

The linear counterpart of :func:`dem.masters.run_coupled_steps`: the
unknowns are the free particles' translations and rotations and the free
master DOFs; a slave's translation is ``W u_masters`` (its weights). With
``T`` the map from the unknowns to every particle DOF, the stiffness is

    K_c = T^T K T + S ,

``K`` the bonded network's (:func:`dem.stiffness.assemble`) and ``S`` the
masters' body. :class:`CoupledStaticSystem` factorises ``K_c`` once (Jacobi
scaled, shifted by :data:`dem.static.REGULARISATION`,
:func:`dem.static.factor.factorise`) and takes Newton steps with it against
the explicit law's own resultants (:func:`dem.solver.resultants`), so the state it leaves is in
equilibrium for the explicit solver as well (bonds rotate: a linear solve
alone leaves an unbalance of the order of the strain).

Particles that no path of bonds and touching contacts ties to a prescribed
particle or to a slave (floating clusters) are held where they are; a
Newton step that would move a particle by more than
:data:`dem.static.SMALL_STRAIN` of its radius is refused (a mechanism), and
what it moves is held (:meth:`CoupledStaticSystem.hold_mechanism`).
"""
import math
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from ..solver import pair_forces_at, resultants
from .factor import factorise
from .network import MECHANISM_ROUNDS, REGULARISATION, SMALL_STRAIN, unsupported
from .ordering import nested_dissection
from ..stiffness import assemble, engaged_pairs, pair_geometry

#: Newton steps at most per :meth:`CoupledStaticSystem.relax`
MAX_NEWTON = 8
#: a step that misses the linear equations by more than this (relative, largest entry) is loading a mechanism
MECHANISM_MISS = 1e-6


class CoupledStaticSystem:
    """The factorised linear network of ``assembly`` with its slaves driven by ``masters``.

    Parameters
    ----------
    assembly : Assembly
        The reference configuration; ``kinematic`` particles that are not
        slaves stay where they are, ``rot_fixed`` rotations too.
    law : ContactLaw
        ``kn``, ``kt`` [Pa]; the intact bonds and the touching contacts are
        the network. Its strengths are not used: the system is elastic (no
        bond breaks in a residual either).
    masters : dem.masters.Masters or None
        The master nodes (``stiffness``, ``force0``, ``fixed``, ``u``); None:
        every kinematic particle is held.
    solver : str, optional
        The factorisation, a name in :data:`dem.static.factor.SOLVERS`
        (default :func:`dem.static.factor.default_solver`).

    Attributes
    ----------
    law : ContactLaw
        ``law`` with unbreakable bonds (the residuals' law).
    held : (n,) bool
        Free particles held (no path of bonds or contacts to a support, or a
        mechanism's that holding its rotation did not stop).
    turn_held : (n,) bool
        Rotations fixed (a mechanism the loads drive, :meth:`hold_mechanism`).
    bonds : (p,) bool
        The pairs in the network.
    n_unknowns : int
    """

    def __init__(self, assembly, law, masters=None, solver=None):
        a = self.assembly = assembly
        self.solver = solver
        # elastic: a bond beyond the strengths is not broken here (the caller counts such bonds)
        self.law = replace(law, tensile_strength=math.inf, shear_strength=math.inf)
        self.masters = masters
        n = a.n
        slave = np.zeros(n, bool)
        if masters is not None:
            slave[masters.slaves] = True
        # the intact bonds and the contacts touching now (a state relaxed in time steps has some): the
        # explicit law's tangent, so that the Newton steps converge
        # Particles with fewer than two bonds stay free (the shift takes their zero modes; they are the wall's
        # discs that the core held): holding them would leave their pairs' forces out of the tangent. Where the
        # loads drive such a mode, hold_mechanism holds it.
        self._engaged = engaged_pairs(a)
        self.slave = slave
        self._build(unsupported(a.pi, a.pj, self._engaged, a.kinematic | slave, np.zeros(n, bool)), np.zeros(n, bool))

    def _build(self, held, turn_held):
        """Assemble and factorise ``K_c`` with the particles ``held`` in place and the rotations
        ``turn_held`` fixed (a pair with one held end stays in the network, a spring to a fixed point)."""
        a, law, n = self.assembly, self.law, self.assembly.n
        self.held, self.turn_held = held, turn_held
        self.bonds = self._engaged & ~(held[a.pi] & held[a.pj])
        degree = np.bincount(np.concatenate([a.pi[self.bonds], a.pj[self.bonds]]), minlength=n)
        free_t = ~(a.kinematic | self.slave | held)
        free_r = ~(a.rot_fixed | held | turn_held) & (degree > 0) & (law.kt > 0)
        self.t_map = self._map(free_t, free_r)
        k = assemble(a.x, a.r, a.pi[self.bonds], a.pj[self.bonds], law.kn, law.kt if law.kt > 0 else 0.0)
        kc = (self.t_map.T @ k @ self.t_map).tocsc()
        masters = self.masters
        if len(self._m_free):
            s = masters.stiffness[np.ix_(self._m_free, self._m_free)]
            ms = np.arange(self.t_map.shape[1] - len(self._m_free), self.t_map.shape[1])
            kc = kc + sp.coo_matrix((s.ravel(), (np.repeat(ms, len(ms)), np.tile(ms, len(ms)))),
                                    shape=kc.shape).tocsc()
        diag = kc.diagonal()
        if np.any(diag <= 0):
            raise np.linalg.LinAlgError("a DOF of the coupled network has no stiffness")
        self._scale = 1.0 / np.sqrt(diag)
        d = sp.diags(self._scale)
        # the shift (dem.static's) removes the zero modes of free rotations (two discs turning against each
        # other about a bond); the Newton steps converge against the unshifted residual all the same
        self._ks = (d @ kc @ d).tocsr()
        shifted = self._ks + REGULARISATION * sp.identity(kc.shape[0])
        self._lu = factorise(shifted, lambda: self._order(free_t, free_r), self.solver)
        self.n_unknowns = kc.shape[0]

    def _map(self, free_t, free_r):
        """T (3n x unknowns): free translations, free rotations, then the free master DOFs."""
        n = self.assembly.n
        rows, cols, vals = [], [], []
        moving = np.flatnonzero(free_t)
        dof_t = np.column_stack([3 * moving, 3 * moving + 1]).ravel()
        dof_r = 3 * np.flatnonzero(free_r) + 2
        own = np.concatenate([dof_t, dof_r])
        rows.append(own)
        cols.append(np.arange(len(own)))
        vals.append(np.ones(len(own)))
        m = self.masters
        self._m_free = np.zeros(0, np.int64)
        if m is not None:
            self._m_free = np.flatnonzero(~m.fixed.ravel())
            col_of = np.full(2 * m.k, -1, np.int64)
            col_of[self._m_free] = len(own) + np.arange(len(self._m_free))
            for c in range(m.weights.shape[1]):
                for axis in (0, 1):
                    col = col_of[2 * m.nodes[:, c] + axis]
                    on = col >= 0
                    rows.append(3 * m.slaves[on] + axis)
                    cols.append(col[on])
                    vals.append(m.weights[on, c])
        width = len(own) + len(self._m_free)
        return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(3 * n, width)).tocsr()

    def _order(self, free_t, free_r):
        """The unknowns in elimination order: the particles' DOFs in nested dissection, the nodes last
        (each couples to the whole boundary, a separator of everything)."""
        a = self.assembly
        rank = np.empty(a.n, np.int64)
        rank[nested_dissection(a.x, a.pi[self.bonds], a.pj[self.bonds])] = np.arange(a.n)
        # T's columns: translations (x, y per particle), rotations, then the master DOFs
        moving, turning = np.flatnonzero(free_t), np.flatnonzero(free_r)
        particle = np.concatenate([np.repeat(moving, 2), turning])
        component = np.concatenate([np.tile([0, 1], len(moving)), np.full(len(turning), 2)])
        order = np.lexsort((component, rank[particle]))
        return np.concatenate([order, np.arange(len(particle), self.t_map.shape[1])])

    def residual(self):
        """The out-of-balance of the present state on the unknowns (explicit law), unscaled."""
        r = resultants(self.assembly, self.law).ravel()
        out = self.t_map.T @ r
        m = self.masters
        if m is not None and len(self._m_free):
            rock = (m.force0 - (m.stiffness @ m.u.ravel()).reshape(-1, 2)).ravel()
            out[-len(self._m_free):] += rock[self._m_free]
        return out

    def _increment(self):
        """The Newton increment of every particle DOF (n, 3) and of the unknowns (unscaled), and how far it
        misses the linear equations (the largest entry of ``b - K_c d`` over the largest of ``b``, scaled)."""
        b = self._scale * self.residual()
        y = self._lu.solve(b)
        miss = np.abs(b - self._ks @ y).max(initial=0.0) / max(np.abs(b).max(initial=0.0), np.finfo(float).tiny)
        d = self._scale * y
        return (self.t_map @ d).reshape(-1, 3), d, float(miss)

    def step(self):
        """One Newton step: solve ``K_c d = residual`` and move the state by ``d`` (in place).

        Raises
        ------
        numpy.linalg.LinAlgError
            The step would move a particle by more than :data:`dem.static.SMALL_STRAIN` of its radius
            or turn it by more (a mechanism the loads drive); the state is left as it was.
        """
        full, d, _ = self._increment()
        a = self.assembly
        motion = largest_motion(a, full)
        if not motion <= SMALL_STRAIN:
            raise np.linalg.LinAlgError(f"a Newton step would move a particle by {motion:.3g} of its radius "
                                        f"(more than {SMALL_STRAIN}): the loads drive a mechanism of the network")
        apply_increment(a, full, self.bonds)
        m = self.masters
        if m is not None and len(self._m_free):
            u = m.u.ravel()
            u[self._m_free] += d[-len(self._m_free):]
            m.u[:] = u.reshape(-1, 2)

    def hold_mechanism(self):
        """Hold what the loads drive as a mechanism, and factorise again; False if nothing stands out.

        A load on a zero mode of the network (a disc hanging by one pair rolls
        about it) has no solution: the shifted factorisation answers with
        the mode at about 1/REGULARISATION times that load, and the step
        misses the linear equations by the load itself. Only then
        (:data:`MECHANISM_MISS`) are the particles whose step exceeds
        :data:`dem.static.SMALL_STRAIN` caught; a large step that solves the
        equations is a large load, not a mechanism, and is refused as such.
        A caught particle's rotation is fixed first (the pair then holds its
        translation, so its force balance still counts); caught again, it is
        held in place.
        """
        full, _, miss = self._increment()
        a = self.assembly
        motion = np.maximum(np.hypot(full[:, 0], full[:, 1]) / a.r, np.abs(full[:, 2]))
        caught = motion > SMALL_STRAIN
        if miss <= MECHANISM_MISS or not caught.any():
            return False
        turning = caught & ~(a.rot_fixed | self.turn_held | self.held)
        self._build(self.held | (caught & ~turning), self.turn_held | turning)
        return True

    @property
    def held_free(self):
        """(n,) bool: the free particles held in place or with their rotation fixed (floating clusters,
        mechanisms)."""
        a = self.assembly
        return (self.held | self.turn_held) & ~(a.kinematic | self.slave)

    @property
    def n_held(self):
        """How many free particles :attr:`held_free` marks."""
        return int(np.count_nonzero(self.held_free))

    def unbalanced_ratio(self):
        """Mean unbalanced force of the free particles and masters over the mean pair force (as
        :meth:`dem.ExplicitSolver.unbalanced_ratio`), at the present state at rest."""
        a = self.assembly
        r = resultants(a, self.law)
        free = ~(a.kinematic | self.slave | self.held)
        unb = list(np.hypot(r[free, 0], r[free, 1]))
        m = self.masters
        if m is not None:
            fm = m.force0 - (m.stiffness @ m.u.ravel()).reshape(-1, 2) + m.to_masters(r[m.slaves, :2])
            m.force[:] = fm
            unb += list(np.hypot(*np.where(m.fixed, 0.0, fm).T))
        _, _, _, f = pair_forces_at(a, self.law)
        fp = np.hypot(f[:, 0], f[:, 1])
        fp = fp[fp > 0]
        if not unb:
            return 0.0
        if len(fp) == 0:
            return 0.0 if np.mean(unb) == 0 else np.inf
        return float(np.mean(unb) / np.mean(fp))

    def relax(self, until_ratio, max_steps=MAX_NEWTON):
        """Newton steps (one at least, unless the state is in exact balance) until the unbalanced ratio
        is below ``until_ratio``; (steps, ratio).

        A step refused as a mechanism (:meth:`step`) holds what the mechanism
        moves (:meth:`hold_mechanism`, up to :data:`dem.static.MECHANISM_ROUNDS`
        times) and is tried again; refused still, the steps end: the state
        stays where the last step took it, its ratio says it is not in balance.
        """
        ratio = self.unbalanced_ratio()
        steps = rounds = 0
        while (ratio >= until_ratio or (steps == 0 and ratio > 0)) and steps < max_steps:
            try:
                self.step()
            except np.linalg.LinAlgError:
                if rounds == MECHANISM_ROUNDS or not self.hold_mechanism():
                    break
                rounds += 1
                continue
            steps += 1
            ratio = self.unbalanced_ratio()
        return steps, ratio


def largest_motion(a, d):
    """The largest translation of an increment ``d`` (n, 3) over the particle's radius, or its largest
    rotation [rad] if larger: what a small-strain step must keep below :data:`dem.static.SMALL_STRAIN`."""
    return max(float(np.max(np.hypot(d[:, 0], d[:, 1]) / a.r, initial=0.0)), float(np.abs(d[:, 2]).max(initial=0.0)))


def apply_increment(a, d, bonds, lever="contact"):
    """Move ``a`` by the increment ``d`` (n, 3): translations, rotations, and the shear springs of ``bonds``.

    A bond's shear spring grows by the tangential relative displacement of
    its contact points, ``t . (d_j - d_i) - a_j dθ_j - a_i dθ_i`` (the
    static force ``kt d_t``), with the geometry before the move.
    """
    pi, pj = a.pi[bonds], a.pj[bonds]
    _, t, ai, aj = pair_geometry(a.x, a.r, pi, pj, lever)
    a.ut[bonds] += np.einsum("ij,ij->i", d[pj, :2] - d[pi, :2], t) - aj * d[pj, 2] - ai * d[pi, 2]
    a.x += d[:, :2]
    a.theta += d[:, 2]


__all__ = ["CoupledStaticSystem", "MAX_NEWTON", "MECHANISM_MISS", "apply_increment", "largest_motion"]
