"""Explicit time integration of a bonded-disc assembly, with monitors.

:class:`ExplicitSolver` owns the working arrays of the kernels (pair forces,
the per-particle CSR of pairs, the Verlet candidate list of frictional
contacts) and drives :func:`dem.kernels.run_steps` in chunks: between chunks
it checks for numerical instability, rebuilds the neighbour list when a disc
has moved more than half the skin, and records the monitors.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels, stress
from .assembly import BONDED, CONTACT
from .law import ContactLaw, Damping
from .masters import run_coupled_steps
from .neighbours import pairs_within_gap
from .timestep import damping_factors, sqrt_reduced_mass, stable_time_step

#: steps between two instability checks (a blow-up is caught within this many steps)
CHECK_EVERY = 100
#: total energy growing by more than this factor between two checks is an instability
GROWTH_LIMIT = 1.0e3


class InstabilityError(RuntimeError):
    """The explicit integration diverged (energy growing without bound, or NaN)."""


class TimeStepError(ValueError):
    """A time step beyond the stable limit was asked for without ``allow_unstable``."""


@dataclass
class History:
    """Monitors recorded during runs, one entry per monitor interval.

    ``step``, ``time`` [s], ``kinetic_energy`` and ``potential_energy`` [J/m],
    ``unbalanced_ratio`` (mean unbalanced force of free particles over mean
    contact force), and ``tracked``: name -> list of arrays of the tracked
    per-particle quantities.
    """

    step: list = field(default_factory=list)
    time: list = field(default_factory=list)
    kinetic_energy: list = field(default_factory=list)
    potential_energy: list = field(default_factory=list)
    unbalanced_ratio: list = field(default_factory=list)
    tracked: dict = field(default_factory=dict)

    def as_arrays(self):
        """The monitors as numpy arrays (tracked ones stacked over time)."""
        out = {k: np.asarray(getattr(self, k)) for k in
               ("step", "time", "kinetic_energy", "potential_energy", "unbalanced_ratio")}
        out.update({k: np.asarray(v) for k, v in self.tracked.items()})
        return out


class ExplicitSolver:
    """Central-difference DEM of rigid discs with bonds and frictional contacts.

    Parameters
    ----------
    assembly : Assembly
        The state, advanced in place.
    law : ContactLaw
        Stiffnesses, friction and bond strengths.
    damping : Damping
        Non-viscous and contact damping.
    dt : float, optional
        Time step [s]. Default: ``dt_safety`` times the stable limit.
    dt_safety : float
        Fraction of the stable limit used when ``dt`` is not given.
    allow_unstable : bool
        Accept a time step beyond the stable limit (for stability studies);
        otherwise such a step raises :class:`TimeStepError` before any step.
    skin : float, optional
        Verlet skin of the frictional-contact candidate list [m]
        (default: half the smallest radius).
    moved : bool
        The state is the result of a step (positions reached with the
        velocities ``v``, an earlier run's end): the first step adds the
        tangential increment of that move to the shear springs. False (a
        given state, at rest): it adds none.
    masters : dem.masters.Masters, optional
        Master nodes driving slave particles (a linear elastic body around
        the assembly, condensed onto them): the slaves become kinematic,
        following the masters; the stable limit is the coupled system's.
    """

    def __init__(self, assembly, law, damping=None, dt=None, dt_safety=0.5,
                 allow_unstable=False, skin=None, moved=False, masters=None):
        if not isinstance(law, ContactLaw):
            raise ValueError("law: expected a dem.ContactLaw")
        damping = Damping() if damping is None else damping
        if not isinstance(damping, Damping):
            raise ValueError("damping: expected a dem.Damping")
        assembly.validate()
        self.a = assembly
        self.masters = masters
        if masters is not None:
            masters.validate(assembly.n)
            assembly.kinematic[masters.slaves] = True
            assembly.v_prescribed[masters.slaves] = masters.to_slaves(masters.v)
        self.law = law
        self.damping = damping
        self.skin = 0.5 * float(assembly.r.min()) if skin is None else float(skin)
        if not (self.skin > 0 and math.isfinite(self.skin)):
            raise ValueError(f"skin: expected a positive length in metres, got {skin!r}")
        self.cfn, self.cft = damping_factors(law, damping)
        self.rebuilds = 0
        self.steps = 0
        self.moved = bool(moved)
        self.history = History()
        self._rebuild()
        self.dt_stable = stable_time_step(assembly, law, damping, masters=masters)
        if dt is None:
            if not (0 < dt_safety and math.isfinite(dt_safety)):
                raise ValueError(f"dt_safety: expected a positive fraction of the stable limit, got {dt_safety!r}")
            dt = dt_safety * self.dt_stable
        dt = float(dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt: expected a positive time step in seconds, got {dt!r}")
        self.dt = dt
        self.allow_unstable = bool(allow_unstable)
        self._check_dt()
        self._e_prev = None

    def _check_dt(self):
        if self.dt > self.dt_stable * (1.0 + 1e-12) and not self.allow_unstable:
            raise TimeStepError(
                f"dt: {self.dt:.4g} s is {self.dt / self.dt_stable:.3g} x the stable limit "
                f"{self.dt_stable:.4g} s of this network; lower dt (or dt_safety below 1), "
                f"or pass allow_unstable=True for a stability study")

    # ------------------------------------------------------------ neighbours
    def _rebuild(self):
        """Verlet list: keep intact bonds, add every pair within the skin."""
        a = self.a
        n = a.n
        ci, cj, _ = pairs_within_gap(a.x, a.r, self.skin)
        old_key = a.pi * n + a.pj
        keep = a.state == BONDED
        if len(old_key):   # broken bonds stay while they are near contact
            keep |= a.normal_displacement() < self.skin
        key = np.union1d(ci * n + cj, old_key[keep])
        if len(old_key):
            idx = np.minimum(np.searchsorted(old_key, key), len(old_key) - 1)
            found = old_key[idx] == key
            a.g0 = np.where(found, a.g0[idx], 0.0)
            a.ut = np.where(found, a.ut[idx], 0.0)
            a.state = np.where(found, a.state[idx], CONTACT).astype(np.int8)
        else:
            a.g0 = np.zeros(len(key))
            a.ut = np.zeros(len(key))
            a.state = np.full(len(key), CONTACT, np.int8)
        a.pi = key // n
        a.pj = key % n
        self._pairs_built = (a.pi, a.pj, a.g0, a.ut, a.state)
        self.sm = sqrt_reduced_mass(a.mass, a.pi, a.pj)
        self.fpair = np.zeros((a.n_pairs, 4))
        owner = np.concatenate([a.pi, a.pj])
        entry = np.concatenate([2 * np.arange(a.n_pairs), 2 * np.arange(a.n_pairs) + 1])
        order = np.argsort(owner, kind="stable")
        self.ent = entry[order].astype(np.int64)
        self.ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(owner, minlength=n), out=self.ptr[1:])
        self.x_ref = a.x.copy()
        self.rebuilds += 1

    # --------------------------------------------------------------- stepping
    def run(self, steps, monitor_every=100, track=None, until_ratio=None, progress=None):
        """Advance ``steps`` time steps (fewer if ``until_ratio`` is reached).

        Parameters
        ----------
        steps : int
            Number of steps.
        monitor_every : int
            Steps between two records of the monitors in :attr:`history`.
        track : dict, optional
            name -> (attribute, ids): per-particle quantities recorded with the
            monitors, e.g. ``{"x1829": ("x", [1829])}``; attribute is one of
            the Assembly arrays (``x``, ``v``, ``omega``, ``force``,
            ``reaction`` ...) or a callable ``f(solver) -> array``.
        until_ratio : float, optional
            Stop at the first monitor where the unbalanced-force ratio is below
            this value (quasi-static state).
        progress : callable, optional
            Called as ``progress(steps_done, steps)`` after each chunk.

        Returns
        -------
        bool
            True if ``until_ratio`` was given and reached.

        Raises
        ------
        InstabilityError
            When the state turns non-finite or the energy grows without bound;
            raised within :data:`CHECK_EVERY` steps of the onset.
        """
        steps = int(steps)
        if steps < 0:
            raise ValueError(f"steps: expected a non-negative number of steps, got {steps}")
        self._sync()
        monitor_every = max(int(monitor_every), 1)
        track = {} if track is None else dict(track)
        a = self.a
        law = self.law
        half_skin2 = (0.5 * self.skin) ** 2
        done = 0
        next_monitor = monitor_every
        gx, gy = float(a.gravity[0]), float(a.gravity[1])
        if self._e_prev is None:
            self._e_prev = self.energies()
        while done < steps:
            chunk = min(steps - done, CHECK_EVERY, next_monitor)
            args = (chunk, a.x, a.v, a.omega, a.theta, a.r, a.mass, a.inertia, a.pi, a.pj,
                    a.g0, a.ut, a.state, self.sm, self.cfn, self.cft, law.kn, law.kt, law.friction,
                    law.tensile_strength, law.shear_strength, self.dt, self.fpair, self.ptr,
                    self.ent, a.f_ext, a.t_ext, gx, gy, a.kinematic, a.v_prescribed, a.rot_fixed,
                    self.damping.alpha_t, self.damping.alpha_r, a.force, a.torque, a.reaction,
                    a.reaction_moment, self.x_ref, half_skin2, self.moved,
                    bool(np.any(a.f_ext) or np.any(a.t_ext)))
            if self.masters is None:
                n_done = kernels.run_steps(*args)
            else:
                mm = self.masters
                n_done = run_coupled_steps(*args, mm.slaves, mm.nodes, mm.weights, mm.stiffness, mm.force0,
                                           mm.mass, mm.fixed, mm.u, mm.v, mm.force)
            done += n_done
            self.steps += n_done
            self.moved = self.moved or n_done > 0
            next_monitor -= n_done
            a.time += n_done * self.dt
            rebuild = n_done < chunk
            if rebuild or self.steps % CHECK_EVERY == 0 or next_monitor == 0 or done == steps:
                self._check_stability()
            if rebuild:
                self._rebuild()
            if next_monitor == 0:
                next_monitor = monitor_every
                ratio = self._record(track)
                if until_ratio is not None and ratio < until_ratio:
                    if progress:
                        progress(done, steps)
                    return True
            if progress:
                progress(done, steps)
        return False

    def _sync(self):
        """Validate the state; rebuild the kernels' pair arrays if the pairs were replaced.

        A script may rebond the assembly or swap arrays between runs; the
        kernels must never index with stale pair lists.
        """
        a = self.a
        a.validate()
        if self.masters is not None:
            self.masters.validate(a.n)
        if any(x is not y for x, y in zip(self._pairs_built, (a.pi, a.pj, a.g0, a.ut, a.state))):
            self._rebuild()
            self.dt_stable = stable_time_step(a, self.law, self.damping, masters=self.masters)
            self._check_dt()

    def _check_stability(self):
        what = self._non_finite()
        if what:
            self._unstable(what)
        a = self.a
        ke, pe = self.energies()
        e = ke + pe
        # a kinematic drive feeds energy in from rest: measure growth against at least the
        # kinetic energy of the prescribed motion, or loading from rest would look unstable
        driven = a.kinematic
        e0 = max(sum(self._e_prev),
                 0.5 * float(np.sum(a.mass[driven] * np.einsum("ij,ij->i", a.v_prescribed[driven],
                                                               a.v_prescribed[driven]))))
        self._e_prev = (ke, pe)
        if not math.isfinite(e):
            self._unstable("non-finite energy")
        if e0 > 0 and e > GROWTH_LIMIT * e0:
            p = int(np.argmax(a.mass * np.einsum("ij,ij->i", a.v, a.v)))
            self._unstable(f"energy grew {e / e0:.3g}x in {CHECK_EVERY} steps "
                           f"(fastest particle {p})")

    def _non_finite(self):
        """Where the state holds a NaN or inf ("" if nowhere).

        A bond's shear spring first (naming the pair and its particles), else
        a particle's position, velocity, rotation, force or torque (naming the
        particle and where it last was); with how far the fault has spread.
        """
        a = self.a
        if self.masters is not None:
            bad = ~np.isfinite(np.column_stack([self.masters.u, self.masters.v])).all(axis=1)
            if bad.any():
                return (f"non-finite displacement or velocity of master node {int(np.flatnonzero(bad)[0])}; "
                        f"{int(bad.sum())} of {len(bad)} masters non-finite")
        bad = ~np.isfinite(a.ut)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            return (f"non-finite tangential displacement of pair {k} (bond between particles "
                    f"{int(a.pi[k])} and {int(a.pj[k])}, near {self._where(int(a.pi[k]))}); "
                    f"{int(bad.sum())} of {len(bad)} pairs non-finite")
        for name in ("x", "v", "omega", "theta", "force", "torque"):
            arr = getattr(a, name)
            bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
            if bad.any():
                p = int(np.flatnonzero(bad)[0])
                return (f"non-finite {name} at particle {p} (near {self._where(p)}); "
                        f"{int(bad.sum())} of {len(bad)} particles non-finite")
        return ""

    def _where(self, p):
        """``"(x, y) m"``: the particle's position, or its last finite one (at the neighbour rebuild)."""
        x = self.a.x[p] if np.all(np.isfinite(self.a.x[p])) else self.x_ref[p]
        return f"({x[0]:.6g}, {x[1]:.6g}) m"

    def _unstable(self, what):
        raise InstabilityError(
            f"numerical instability at step {self.steps} (t = {self.a.time:.6g} s): {what}. "
            f"The time step {self.dt:.4g} s is {self.dt / self.dt_stable:.3g} x the stable "
            f"limit {self.dt_stable:.4g} s: lower dt_safety (now {self.dt / self.dt_stable:.3g}), "
            f"and keep allow_unstable off; if dt is below the limit, check the stiffnesses "
            f"and masses (a very light or very stiff particle lowers the limit)")

    # --------------------------------------------------------------- monitors
    def energies(self):
        """Kinetic and elastic (spring) energy [J per metre of thickness], the masters' included."""
        a = self.a
        ke = 0.5 * float(np.sum(a.mass * np.einsum("ij,ij->i", a.v, a.v)) +
                         np.sum(a.inertia * a.omega ** 2))
        pe = 0.0
        if self.masters is not None:
            mk, mp = self.masters.energies()
            ke, pe = ke + mk, mp
        if a.n_pairs == 0:
            return ke, pe
        un = a.normal_displacement()
        eng = (a.state == BONDED) | (un < 0)
        pe += 0.5 * float(np.sum(np.where(eng, self.law.kn * un ** 2 + self.law.kt * a.ut ** 2, 0.0)))
        return ke, pe

    def unbalanced_ratio(self):
        """Mean unbalanced force of free particles over the mean pair force.

        Uses the resultant forces of the last step (contacts, external and body
        forces, before damping). Masters count as free bodies (their
        resultant: the slaves' forces and the body's). Zero when there is no
        free particle.
        """
        a = self.a
        free = ~a.kinematic
        if not np.any(free):
            return 0.0
        unb = np.hypot(a.force[free, 0], a.force[free, 1])
        if self.masters is not None:
            fm = np.where(self.masters.fixed, 0.0, self.masters.force)
            unb = np.concatenate([unb, np.hypot(fm[:, 0], fm[:, 1])])
        unb = np.mean(unb)
        fp = np.hypot(self.fpair[:, 0], self.fpair[:, 1])
        fp = fp[fp > 0]
        if len(fp) == 0:
            return 0.0 if unb == 0 else math.inf
        return float(unb / np.mean(fp))

    def _record(self, track):
        h = self.history
        ke, pe = self.energies()
        ratio = self.unbalanced_ratio()
        h.step.append(self.steps)
        h.time.append(self.a.time)
        h.kinetic_energy.append(ke)
        h.potential_energy.append(pe)
        h.unbalanced_ratio.append(ratio)
        for name, (what, ids) in track.items():
            value = what(self) if callable(what) else getattr(self.a, what)
            h.tracked.setdefault(name, []).append(np.array(value[np.asarray(ids)]))
        return ratio

    # ---------------------------------------------------------------- output
    def contact_forces(self, pairs=None):
        """Pair forces at the present configuration, without advancing.

        Evaluates the pair kernel on copies of the tangential springs and pair
        states (the increment of the step just taken included), so positions
        and forces belong to the same instant.

        Parameters
        ----------
        pairs : (q,) int or bool mask, optional
            Only these pairs (default all).

        Returns
        -------
        pi, pj : (p,) int64
            Pair ends (only pairs that carry force).
        contact_point : (p, 2) float
            Contact points [m], at r_i + gap/2 from i along n.
        force : (p, 2) float
            Force on pi from pj [N/m], elastic plus contact damping.
        """
        pi, pj, cp, f = pair_forces_at(self.a, self.law, pairs, self.sm, self.cfn, self.cft,
                                       self.dt if self.moved else 0.0)
        return pi, pj, cp, f[:, :2]

    def micro_stress(self, corrected=True, ids=None):
        """Micro stress (Eq. 25) [Pa], (n, 2, 2), or (k, 2, 2) for particles ``ids``.

        ``corrected`` adds the reactions of constrained particles (kinematic
        or rotation-fixed) by the paper's correction (Eqs. 26-27), see
        :func:`dem.stress.reaction_correction`. With ``ids`` only their own
        pairs are evaluated (cheap enough to follow a particle every few steps).
        """
        a = self.a
        pairs = None
        if ids is not None:
            ids = np.asarray(ids, np.int64)
            mine = np.zeros(a.n, bool)
            mine[ids] = True
            pairs = mine[a.pi] | mine[a.pj]
        pi, pj, cp, f = self.contact_forces(pairs)
        s = stress.micro_stress(a.x, a.r, pi, pj, cp, f)
        if corrected:
            s = stress.reaction_correction(s, a.r, a.reaction, a.reaction_moment,
                                           a.kinematic | a.rot_fixed)
        return s if ids is None else s[ids]


def pair_forces_at(a, law, pairs=None, sm=None, cfn=0.0, cft=0.0, dt=0.0):
    """The pair kernel's forces at the assembly's present state, the state left as it is.

    Parameters
    ----------
    a : Assembly
    law : ContactLaw
    pairs : (q,) int or bool mask, optional
        Only these pairs (default all).
    sm, cfn, cft : optional
        sqrt of the reduced masses and the damping factors (default: no
        contact damping, as for a state at rest).
    dt : float
        The pending tangential increment's time step (0: none).

    Returns
    -------
    pi, pj : (p,) int64
        Pairs that carry force.
    contact_point : (p, 2) float
        At r_i + gap/2 from i along n [m].
    fpair : (p, 4) float
        Force on pi from pj [N/m] and the torques on pi and pj [N m/m].
    """
    sel = np.arange(a.n_pairs) if pairs is None else np.arange(a.n_pairs)[pairs]
    f = np.zeros((len(sel), 4))
    sm = np.zeros(a.n_pairs) if sm is None else sm
    kernels.pair_forces(a.x, a.v, a.omega, a.r, a.pi[sel], a.pj[sel], a.g0[sel], a.ut[sel].copy(),
                        a.state[sel].copy(), sm[sel], cfn, cft, law.kn, law.kt, law.friction,
                        law.tensile_strength, law.shear_strength, dt, f)
    act = np.any(f != 0.0, axis=1)
    pi, pj = a.pi[sel][act], a.pj[sel][act]
    dxy = a.x[pj] - a.x[pi]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    ai = a.r[pi] + 0.5 * (d - a.r[pi] - a.r[pj])
    return pi, pj, a.x[pi] + dxy * (ai / d)[:, None], f[act]


def resultants(a, law):
    """(n, 3) resultant force [N/m] and torque [N m/m] on each particle at rest: pairs, weights, loads."""
    pi, pj, _, f = pair_forces_at(a, law)
    out = np.zeros((a.n, 3))
    np.add.at(out, pi, np.column_stack([f[:, 0], f[:, 1], f[:, 2]]))
    np.add.at(out, pj, np.column_stack([-f[:, 0], -f[:, 1], f[:, 3]]))
    out[:, :2] += a.mass[:, None] * a.gravity[None, :] + a.f_ext
    out[:, 2] += a.t_ext
    return out
