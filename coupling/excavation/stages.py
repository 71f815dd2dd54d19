"""The excavation in stages (the β, or convergence-confinement, method) from an installed state.

1. The core -- the particles whose centres lie in the opening -- is taken
   out. What its particles exerted on the rest (forces and moments, at rest)
   acts on the wall particles from then on as external loads ``F_w``.
2. For each support fraction λ of ``stages`` the wall carries ``λ F_w``, and
   the zone relaxes (explicit, :class:`dem.ExplicitSolver`) until the
   unbalanced-force ratio falls below ``until_ratio`` or ``max_steps`` have
   run. λ = 1 is the installed state, in equilibrium as it is; λ = 0 the
   fully excavated opening.
3. The zone's boundary is coupled to the far field (``boundary =
   "farfield"``: the hand-over's particles are slaves of the FE interface
   nodes, which carry the rock's condensed stiffness, :mod:`.rock`) or held
   where it was installed (``"fixed"``).

Bonds break by the ``[contact]`` strengths (elastic-brittle) and go on as
frictional contacts.
"""
import time
from dataclasses import dataclass, field

import numpy as np

import dem
from dem import stress as dstress
from dem.solver import pair_forces_at

from ..physics.installation import silent
from . import opening as openings
from . import static
from .rock import fixed_balance, force_balance, link

#: steps between the monitors of a stage (the quasi-static check)
MONITOR_EVERY = 50
#: wall discs averaged at each probe
PROBE_DISCS = 3


@dataclass(frozen=True)
class Settings:
    """``[excavation]`` and the time-step keys of ``[install]``."""

    stages: tuple
    boundary: str
    until_ratio: float
    max_steps: int
    dt_safety: float
    allow_unstable: bool
    method: str = "explicit"

    @classmethod
    def of(cls, scene):
        """The settings of a validated scene."""
        e, i = scene["excavation"], scene["install"]
        return cls(tuple(e["stages"]), e["boundary"], e["until_ratio"], e["max_steps"], i["dt_safety"],
                   i["allow_unstable"], e["method"])


@dataclass
class Stage:
    """One support fraction relaxed.

    ``convergence`` maps the probes (crown, invert, left, right) to the wall's
    inward displacement since the installed state [m]; ``steps`` are time
    steps (explicit) or Newton steps (static); ``n_overloaded`` the bonds a
    static stage loads beyond the strengths (which would break); ``held`` marks
    the free particles a static stage holds in place or whose rotation it
    fixes (floating clusters, mechanisms the loads drive); ``n_broken`` counts
    the bonds that broke in this stage, ``n_broken_total`` since the
    installation; ``force_balance`` is the interface's (None without a far
    field); ``x``, ``velocity``, ``micro``, ``averaged``, ``displacement`` the
    particle state for ParaView.
    """

    lam: float
    steps: int
    unbalanced_ratio: float
    quasi_static: bool
    n_broken: int
    n_broken_total: int
    convergence: dict
    force_balance: dict
    seconds: float
    n_overloaded: int = 0
    held: np.ndarray = None
    x: np.ndarray = None
    velocity: np.ndarray = None
    micro: np.ndarray = None
    averaged: np.ndarray = None
    displacement: np.ndarray = None

    @property
    def n_held(self):
        """Free particles the static stage held (``held``), 0 for time steps."""
        return 0 if self.held is None else int(np.count_nonzero(self.held))


@dataclass
class Excavation:
    """The excavated zone.

    Attributes
    ----------
    stages : list of Stage
    assembly : dem.Assembly
        The final state (the core's particles removed).
    ids : (n,) int
        Each remaining particle's index in the installed state.
    x_installed : (n, 2) float
        Their installed positions [m].
    wall : (w,) int
        The wall particles (those the core touched), in ``assembly``'s numbering.
    n_core : int
        Particles taken out.
    wall_geometry : dict
        :func:`coupling.excavation.opening.wall_geometry`.
    probes : list of coupling.excavation.opening.Probe
    rock : coupling.excavation.rock.RockLink or None
    solver : dem.ExplicitSolver
        On the final state (for a static excavation: its state at rest).
    method : str
        ``"explicit"`` or ``"static"``: how the stages were relaxed.
    method_why : str
        Why (``auto`` chose, or the scene asked).
    loops : list of (m, 2) arrays
        The excavated zone: the zone's loops and the opening as a hole.
    p0 : dict
        The virgin normal traction on the wall at each probe [Pa, compression positive].
    seconds : dict
        ``setup``, ``stages`` [s].
    """

    stages: list
    assembly: object
    ids: np.ndarray
    x_installed: np.ndarray
    wall: np.ndarray
    n_core: int
    wall_geometry: dict
    probes: list
    rock: object
    solver: object
    loops: list
    p0: dict
    r_rve: float
    method: str = "explicit"
    method_why: str = ""
    seconds: dict = field(default_factory=dict)


def core_forces(a, law, core):
    """(n, 3) force [N/m] and moment [N m/m] the ``core`` particles exert on each other particle, at rest."""
    pi, pj, _, f = pair_forces_at(a, law)
    on_i = core[pj] & ~core[pi]
    on_j = core[pi] & ~core[pj]
    out = np.zeros((a.n, 3))
    np.add.at(out, pi[on_i], f[on_i][:, [0, 1, 2]])
    np.add.at(out, pj[on_j], np.column_stack([-f[on_j, 0], -f[on_j, 1], f[on_j, 3]]))
    return out


def excavate(state, opening, settings, farfield=None, bars=silent):
    """Excavate ``opening`` from the installed ``state`` in the stages of ``settings``.

    ``settings.method``: ``"explicit"`` relaxes each stage in time steps (bonds
    may break); ``"static"`` solves each stage's elastic equilibrium with the
    factorised coupled network (:mod:`.static`: bonds cannot break; a stage
    that loads a bond beyond the strengths says so); ``"auto"`` takes the
    static solve when no bond of it is overloaded in any stage (always with
    unbreakable bonds) and the explicit stages otherwise.

    Parameters
    ----------
    state : coupling.physics.state.InstalledState
        Left as it is (the excavation works on a copy).
    opening : (m, 2) array
        The outline, counter-clockwise [m].
    settings : Settings
    farfield : fem.FarField, optional
        Needed for ``boundary = "farfield"`` (with the state's hand-over).
    bars : callable
        Progress bars, as :func:`coupling.physics.installation.install_scene`'s.

    Returns
    -------
    Excavation

    Raises
    ------
    ValueError
        No particle in the opening, or the coupling without far field or hand-over.
    dem.InstabilityError
        A stage diverged.
    """
    if settings.method == "explicit":
        return _excavate(state, opening, settings, farfield, bars, "explicit", "excavation.method = 'explicit'")
    if settings.method == "static":
        return _excavate(state, opening, settings, farfield, bars, "static", "excavation.method = 'static'")
    try:
        ex = _excavate(state, opening, settings, farfield, bars, "static",
                       "auto: the elastic solution overloads no bond, so no bond breaks")
    except np.linalg.LinAlgError as e:
        return _excavate(state, opening, settings, farfield, bars, "explicit",
                         f"auto: no static equilibrium ({' '.join(str(e).split())}); relaxed in time steps")
    over = [(k, s) for k, s in enumerate(ex.stages) if s.n_overloaded]
    late = [(k, s) for k, s in enumerate(ex.stages) if not s.quasi_static]
    if over:
        k, s = over[0]
        why = (f"auto: the elastic solution loads {s.n_overloaded} bonds beyond the strengths at stage {k + 1} "
               f"(λ = {s.lam:g}); bonds break, which the explicit stages follow")
    elif late:
        k, s = late[0]
        why = (f"auto: the Newton steps reached no equilibrium at stage {k + 1} (λ = {s.lam:g}, ratio "
               f"{s.unbalanced_ratio:.2e}); relaxed in time steps")
    else:
        return ex
    return _excavate(state, opening, settings, farfield, bars, "explicit", why)


def _excavate(state, opening, settings, farfield, bars, method, why):
    t0 = time.perf_counter()
    law, damping = state.law, state.damping
    full = state.assembly.copy()
    core = openings.inside(full.x, opening)
    if not np.any(core):
        raise ValueError("excavation.outline: no particle lies inside the opening")
    f_wall_all = core_forces(full, law, core)
    ids = np.flatnonzero(~core)
    a = full.subset(~core)
    f_wall = f_wall_all[ids]
    wall = np.flatnonzero(np.any(f_wall != 0.0, axis=1))
    new_id = np.full(full.n, -1, np.int64)
    new_id[ids] = np.arange(len(ids))
    held = a.kinematic.copy()
    a.v_prescribed[held] = 0.0
    rock, slaves, masters = None, None, None
    if state.handover is not None:
        slaves = new_id[state.handover.particle_ids]
        if np.any(slaves < 0):
            raise ValueError("excavation.outline: the opening takes particles of the zone's boundary")
    if settings.boundary == "farfield":
        if farfield is None or state.handover is None:
            raise ValueError("excavation.boundary: 'farfield' needs the far-field mesh and the installed "
                             "state's hand-over (a zone located by farfield.dem_group)")
        bar = bars("couple")
        rock = link(farfield, state.handover, a, law, damping, slaves)
        masters = rock.masters
        bar.done(f"{masters.k} FE nodes, {len(slaves)} particles")
    solver = dem.ExplicitSolver(a, law, damping, dt_safety=settings.dt_safety,
                                allow_unstable=settings.allow_unstable, moved=state.moved, masters=masters)
    probes = openings.probes(opening)
    x_installed = a.x.copy()
    near = [wall[np.argsort(np.linalg.norm(a.x[wall] - p.point, axis=1))[:PROBE_DISCS]] for p in probes]
    loops = [*state.loops, np.asarray(opening, float)[::-1]]
    out = Excavation([], a, ids, x_installed, wall, int(core.sum()),
                     openings.wall_geometry(a.x, a.r, wall, opening), probes, rock, solver, loops,
                     _p0(state, full, core, probes), state.rve_radius, method, why)
    if method == "static":
        bar = bars("factorise")
        relax = static.relaxation(a, law, masters, settings)
        bar.done(f"{relax.system.n_unknowns} unknowns")
    else:
        relax = _explicit_relaxation(solver, settings, a.n)
    f0, t0_ext = a.f_ext.copy(), a.t_ext.copy()
    out.seconds["setup"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    for k, lam in enumerate(settings.stages):
        bar = bars(f"stage {k + 1} λ={lam:g}")
        a.f_ext[:] = f0 + lam * f_wall[:, :2]
        a.t_ext[:] = t0_ext + lam * f_wall[:, 2]
        t = time.perf_counter()
        broken_before = int(np.count_nonzero(a.state == dem.BROKEN))
        out.stages.append(_measure(out, lam, relax(bar), near, state, slaves, broken_before, t))
        s = out.stages[-1]
        bar.done(f"{s.steps} {'Newton' if method == 'static' else ''} steps, ratio {s.unbalanced_ratio:.2e}, "
                 + (f"{s.n_overloaded} bonds overloaded" if method == "static" else f"{s.n_broken} bonds broke"))
    out.seconds["stages"] = time.perf_counter() - t1
    return out


def _explicit_relaxation(solver, settings, n):
    """A stage relaxed in time steps: (steps, ratio, reached, 0, nothing held) for a progress bar."""
    def relax(bar):
        steps_before = solver.steps
        reached = solver.run(settings.max_steps, monitor_every=MONITOR_EVERY, until_ratio=settings.until_ratio,
                             progress=lambda k, n: bar.update(k / n))
        ratio = solver.history.unbalanced_ratio[-1] if solver.history.unbalanced_ratio else solver.unbalanced_ratio()
        return (solver.steps - steps_before, float(ratio), bool(reached or ratio < settings.until_ratio), 0,
                np.zeros(n, bool))
    return relax


def _measure(out, lam, relaxed, near, state, slaves, broken_before, t):
    """The :class:`Stage` of the state now; ``relaxed`` the relaxation's (steps, ratio, reached, n_overloaded,
    held)."""
    steps, ratio, reached, n_over, held = relaxed
    solver, rock, a = out.solver, out.rock, out.assembly
    d = a.x - out.x_installed
    conv = {p.name: float(np.mean(d[ids] @ p.inward)) for p, ids in zip(out.probes, near)}
    if rock is not None:
        fb = force_balance(rock, a, solver.law)
    elif state.handover is not None:
        fb = fixed_balance(state.handover, a, slaves)
    else:
        fb = None
    micro = dstress.voigt(solver.micro_stress(corrected=True))
    averaged = dstress.rve_average(a.x, a.r, micro, out.loops, out.r_rve)
    broken = int(np.count_nonzero(a.state == dem.BROKEN))
    return Stage(float(lam), int(steps), float(ratio), bool(reached), broken - broken_before, broken, conv, fb,
                 time.perf_counter() - t, int(n_over), held.copy(), a.x.copy(), a.v.copy(), micro, averaged, d)


def _p0(state, full, core, probes):
    """The virgin normal traction on the wall at each probe [Pa, compression positive] (the particles' target)."""
    out = {}
    outside = np.flatnonzero(~core)
    for p in probes:
        k = outside[np.argmin(np.linalg.norm(full.x[outside] - p.point, axis=1))]
        s = state.target[k]
        n = p.inward
        out[p.name] = float(-(s[0] * n[0] * n[0] + s[1] * n[1] * n[1] + 2 * s[2] * n[0] * n[1]))
    return out
