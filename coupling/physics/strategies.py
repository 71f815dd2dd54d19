"""Install a virgin stress in a DEM zone: pack the stress-free shape, push it back, relax.

The paper's Section 5: pack A' = A - u(A) stress-free (bonds at their
generated gaps carry nothing), move the particles at constant velocity over
``loading_time`` to their places in the current configuration (strategy A:
all particles, then the interior is released; strategy B: the boundary
particles only, the interior follows through the bonds), rotations free, then
relax with the boundary particles held until quasi-static. Micro stresses
with the reaction correction, RVE averages at the particle centres.
"""
import math
from dataclasses import dataclass, field

import numpy as np

import dem
from dem import stress as dstress
from dem.geometry import boundary_distance, domain_area
from dem.packing import pack
from dem.packing_quality import packing_statistics

from . import handover
from .calibration import frob

#: quasi-static: the mean unbalanced force of the free particles below this fraction of the mean pair force
RELAX_RATIO = 1e-4
#: the relaxation goes on past ``relax_time`` until quasi-static, up to this many times it (a zone 20 m
#: tall needs about 17 ms where the paper's 5 m square needs 7)
RELAX_CAP = 10.0
G = 9.81


@dataclass
class Zone:
    """The packed zone: stress-free and target positions of every particle.

    Attributes
    ----------
    loops, free : list of (m, 2) arrays
        The zone in the current and in the stress-free configuration [m].
    x_free, x_target : (n, 2) float
        Particle centres as packed (in A') and where they must go (in A) [m].
    r : (n,) float
        Radii [m].
    boundary : (n,) bool
        Particles held during relaxation: touching the boundary (within the
        bond tolerance), except where the far field's edge is traction-free.
    free_surface : (n,) bool
        Particles touching a traction-free edge (the ground surface, an
        opening of the far-field mesh): free like the interior.
    density : float
        Particle density rho / (1 - porosity) [kg/m^3].
    gravity : bool
        Particles carry their weight.
    porosity : float
        Of the packing in A'.
    dmap : AffineMap or FieldMap
    seconds : float
        Packing time [s].
    """

    loops: list
    free: list
    x_free: np.ndarray
    r: np.ndarray
    x_target: np.ndarray
    boundary: np.ndarray
    density: float
    gravity: bool
    porosity: float
    dmap: object
    seconds: float = 0.0
    free_surface: np.ndarray = None


def prepare_zone(plan):
    """Packing of the stress-free shape A' and the target positions (steps 1-3 of the procedure).

    Parameters
    ----------
    plan : coupling.plan.Plan
        The checked scene with its target, inverse displacement and stress-free loops.
    """
    import time

    from dem.packing import BYTES_PER_DISC

    scene, target, dmap, free = plan.scene, plan.target, plan.dmap, plan.free
    m, p, c = scene["material"], scene["particles"], scene["contact"]
    loops = target.loops
    r0 = p["mean_radius"]
    t0 = time.perf_counter()
    try:
        x_free, r = pack(free, r0, p["cv"], seed=p["seed"], max_discs=plan.memory_available / BYTES_PER_DISC)
    except ValueError as e:
        from .plan import scene_names
        from .scene import SceneError

        raise SceneError(scene_names(str(e))) from None
    seconds = time.perf_counter() - t0
    solid = np.pi * np.sum(r**2)
    porosity = 1.0 - solid / domain_area(free)
    tol = c["tolerance"] * r.min()
    boundary = boundary_distance(x_free, free) - r <= tol
    x_target = dmap.to_current(x_free)
    free_surface = np.zeros(len(r), bool)
    if target.farfield is not None and scene["domain"]["polygon"] is None:
        rim = np.flatnonzero(boundary)               # on a traction-free edge of the far field: not held
        free_surface[rim[handover.free_surface(target.farfield, x_target, rim)]] = True
        boundary &= ~free_surface
    return Zone(loops, free, x_free, r, x_target, boundary, m["density"] / (1.0 - porosity), target.gravity,
                porosity, dmap, seconds, free_surface)


@dataclass
class Installed:
    """The result of one installation run."""

    assembly: object
    solver: object
    micro: np.ndarray            # (n, 3) corrected micro stress [Pa]
    averaged: np.ndarray         # (n, 3) RVE average at the particle centres [Pa]
    r_rve: float
    steps: int
    dt: float
    quasi_static: bool
    ratio: float
    history: dict = field(default_factory=dict)
    seconds: float = 0.0         # wall time of the run [s] (set by the caller that times it)
    loaded: dict = None          # the state at the end of loading: x, velocity, micro, averaged
    forces: tuple = None         # (pi, pj, force on pi from pj [N/m]) of the final state
    n_overloaded: int = 0        # bonds of a static state beyond the strengths (they would break)


def make_assembly(zone, kn, kt_kn, scene):
    """Bonded assembly in the stress-free configuration, its law and damping."""
    c, d = scene["contact"], scene["damping"]
    gravity = (0.0, -G) if zone.gravity else (0.0, 0.0)
    a = dem.Assembly.from_discs(zone.x_free.copy(), zone.r, zone.density, gravity=gravity)
    dem.bond(a, c["tolerance"] * zone.r.min())
    law = dem.ContactLaw(kn, kt_kn * kn, friction=c["friction"], tensile_strength=c["tensile_strength"],
                         shear_strength=c["shear_strength"])
    damping = dem.Damping(d["alpha"], d["alpha"], d["xi"], d["xi"])
    return a, law, damping


def install(zone, kn, kt_kn, scene, track=None, progress=None, strategy=None, relax_ratio=None):
    """Kinematic loading to the current configuration, then relaxation (steps 4, 6, 7).

    Parameters
    ----------
    zone : Zone
    kn : float
        Normal contact stiffness [N/m per m].
    kt_kn : float
        Tangential to normal stiffness ratio.
    scene : dict
        The validated scene (``[install]``, ``[contact]``, ``[damping]``).
    track : list of int, optional
        Particles whose micro stress is recorded every 20 steps.
    progress : callable, optional
        ``progress(fraction)``.
    strategy : str, optional
        ``"A"``, ``"B"`` or ``"static"`` (default: the scene's).
    relax_ratio : float, optional
        Unbalanced-force ratio that ends the relaxation (default
        :data:`RELAX_RATIO`; the trade-off benchmark varies it).

    Returns
    -------
    Installed
    """
    s_in = scene["install"]
    strategy = strategy or s_in["strategy"]
    if strategy == "static":
        return install_static(zone, kn, kt_kn, scene, progress=progress)
    if strategy not in ("A", "B"):
        raise ValueError(f"install.strategy: {strategy!r} is not a strategy of install (A, B or static)")
    a, law, damping = make_assembly(zone, kn, kt_kn, scene)
    solver = dem.ExplicitSolver(a, law, damping, dt_safety=s_in["dt_safety"],
                                allow_unstable=s_in["allow_unstable"])
    dt = solver.dt
    n_load = max(1, math.ceil(s_in["loading_time"] / dt))
    n_relax = math.ceil(RELAX_CAP * s_in["relax_time"] / dt)
    v = (zone.x_target - zone.x_free) / (n_load * dt)
    moving = np.ones(a.n, bool) if strategy == "A" else zone.boundary
    a.prescribe_velocity(np.flatnonzero(moving), v[moving])
    total = n_load + n_relax
    # the callable returns the tracked particles' rows only, so the ids index into those rows
    tracked = {} if not track else {
        "micro": (lambda sv: dstress.voigt(sv.micro_stress(corrected=True, ids=track)), np.arange(len(track)))}
    def report(offset):
        return (lambda k, n: progress((offset + k) / total)) if progress else None

    solver.run(n_load, monitor_every=20, track=tracked, progress=report(0))
    a.x[moving] = zone.x_target[moving]            # the rounding of n_load velocity steps
    r_rve = s_in["rve_factor"] * zone.r.max()
    micro = dstress.voigt(solver.micro_stress(corrected=True))
    loaded = {"x": a.x.copy(), "velocity": a.v.copy(), "micro": micro,
              "averaged": dstress.rve_average(a.x, a.r, micro, zone.loops, r_rve)}
    interior = np.flatnonzero(~zone.boundary)
    if strategy == "A":
        a.release(interior)
    a.fix(np.flatnonzero(zone.boundary))
    relax_ratio = RELAX_RATIO if relax_ratio is None else float(relax_ratio)
    quasi = solver.run(n_relax, monitor_every=20, track=tracked, until_ratio=relax_ratio,
                       progress=report(n_load))
    ratio = solver.unbalanced_ratio()
    quasi = bool(quasi or ratio < relax_ratio)
    micro = dstress.voigt(solver.micro_stress(corrected=True))
    averaged = dstress.rve_average(a.x, a.r, micro, zone.loops, r_rve)
    hist = solver.history.as_arrays()
    pi, pj, _, force = solver.contact_forces()
    return Installed(a, solver, micro, averaged, r_rve, solver.steps, dt, quasi, ratio, hist, loaded=loaded,
                     forces=(pi, pj, force))


def install_static(zone, kn, kt_kn, scene, progress=None, lever="contact"):
    """Strategy ``static``: the relaxed state solved directly, as the linear equilibrium of the bonds.

    The boundary particles get their target displacement, the others (and all
    rotations) are free, the weights load where the field has gravity:
    :func:`dem.static.solve_static`, one sparse factorisation. It is the state
    strategies A and B relax to (README: they agree to the solver tolerance);
    there is no loading history (``steps`` 0, no loaded state).
    ``lever="midpoint"`` puts the springs at the bonds' middles, as LAMMPS's
    BPM bonds act (the LAMMPS export tunes its stiffnesses with it).
    """
    from dem.static import solve_static, static_micro_stress, static_pair_forces

    a, law, _ = make_assembly(zone, kn, kt_kn, scene)
    sol = solve_static(a, law, displacement=(zone.x_target - zone.x_free)[zone.boundary], fixed=zone.boundary,
                       gravity=zone.gravity, lever=lever)
    micro = dstress.voigt(static_micro_stress(a, law, sol))
    pi, pj, _, force = static_pair_forces(a, law, sol)
    a.x = zone.x_free + sol.u
    a.theta = sol.theta.copy()
    a.reaction, a.reaction_moment = sol.reaction.copy(), sol.reaction_moment.copy()
    r_rve = scene["install"]["rve_factor"] * zone.r.max()
    averaged = dstress.rve_average(a.x, a.r, micro, zone.loops, r_rve)
    if progress:
        progress(1.0)
    quasi = sol.residual <= 1e-6
    return Installed(a, None, micro, averaged, r_rve, 0, None, quasi, float(sol.residual), {},
                     forces=(pi, pj, force), n_overloaded=overloaded(a.x, pi, pj, force, law))


def overloaded(x, pi, pj, force, law):
    """Number of bonds whose force exceeds the law's strengths (normal tension or shear magnitude)."""
    if math.isinf(law.tensile_strength) and math.isinf(law.shear_strength):
        return 0
    d = x[pj] - x[pi]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    fn = np.einsum("ij,ij->i", force, n)                  # on i from j along i -> j: tension positive
    ft = force[:, 1] * n[:, 0] - force[:, 0] * n[:, 1]
    return int(np.count_nonzero((fn > law.tensile_strength) | (np.abs(ft) > law.shear_strength)))


def state_statistics(micro, averaged, target):
    """report.json's ``target``, ``micro``, ``averaged`` and ``relative_error`` of a state.

    Parameters
    ----------
    micro, averaged, target : (n, 3) float
        Micro stress, RVE average (NaN where undefined) and target stress per
        particle (sxx, syy, sxy) [Pa].
    """
    t_mean = target.mean(axis=0)
    norm = frob(t_mean)
    ok = ~np.isnan(averaged[:, 0])
    avg_mean = averaged[ok].mean(axis=0)
    rel = {k: float((avg_mean[j] - t_mean[j]) / norm) for j, k in enumerate(("sxx", "syy", "sxy"))}
    rel["norm"] = float(frob(avg_mean - t_mean) / norm)
    return {
        "target": {k: float(t_mean[j]) for j, k in enumerate(("sxx", "syy", "sxy"))},
        "micro": dstress.statistics(micro),
        "averaged": dstress.statistics(averaged[ok]),
        "relative_error": rel,
    }


def field_error(x, averaged, target, loops, r_rve):
    """report.json's ``field_error``: ‖σ̄ − σ_target‖ / ‖σ_target‖ per interior particle.

    Returns
    -------
    dict, (n,) bool
        ``rms``, ``max``, ``n_interior``; the interior mask (farther than
        ``r_rve`` from the boundary).
    """
    inner = dstress.interior_mask(x, loops, r_rve)
    if not np.any(inner):
        return {"rms": None, "max": None, "n_interior": 0}, inner
    err = frob(averaged[inner] - target[inner]) / frob(target[inner])
    return {"rms": float(np.sqrt(np.mean(err**2))), "max": float(err.max()), "n_interior": int(inner.sum())}, inner


def summary(zone, result, target):
    """Statistics of a run against the target (report.json's stress keys)."""
    a = result.assembly
    t = target.stress_at(a.x)
    stats = state_statistics(result.micro, result.averaged, t)
    errors, inner = field_error(a.x, result.averaged, t, zone.loops, result.r_rve)
    return {
        "target": stats["target"],
        "micro": stats["micro"],
        "averaged": stats["averaged"],
        "averaged_interior": dstress.statistics(result.averaged[inner]) if np.any(inner) else None,
        "rve_radius": float(result.r_rve),
        "relative_error": stats["relative_error"],
        "field_error": errors,
    }


def packing_figures(result, zone, scene):
    """Porosity, coordination, radii of the installed assembly in the current configuration."""
    a = result.assembly
    st = packing_statistics(a.x, a.r, zone.loops, tolerance_fraction=scene["contact"]["tolerance"])
    return {"n_particles": int(a.n), "porosity": st["porosity"],
            "coordination_number": float(2.0 * a.n_bonds / a.n), "radius": st["radius"]}
