"""``insitu check``: validate a scene and say what a run would model, without running it.

The far field is built (mesh, FE solve: seconds) because the DEM zone may be
its group; the particle count follows from the zone's area; the time step
and the step counts are measured on a small sample packing of the scene's
radii and contact parameters (about 2 000 discs, a second); the times use
the throughput measured on this machine (estimates, good to a factor of 2).
"""
import math

import numpy as np

import dem
from dem.geometry import domain_area
from dem.packing import pack, prepare_loops, zone_inradius

from .install import RELAX_CAP
from .plan import plan_scene, size_text

#: discs of the sample packing that measures the time step and the throughput
SAMPLE_DISCS = 2000
#: packing speed used for the estimate [discs/s] (``insitu bench packing``: 7 500-10 000 here)
PACKING_RATE = 7000.0
#: cost of one particle-step of the installation here [s] (tunnel 18 600 discs: 58 ns; arbitrary shape 8 500: 44 ns)
SECONDS_PER_PARTICLE_STEP = 55e-9
#: RVE radii of zone depth beyond which finer particles add nothing the installation's figures measure
RVE_DEPTHS_ENOUGH = 25.0
#: cost of one static installation per disc [s] (paper square, 4 060 discs: 0.18 s)
SECONDS_PER_STATIC_DISC = 50e-6
#: relaxation steps of a typical run in units of relax_time (quasi-static after 0.1-4 times relax_time measured)
RELAX_TYPICAL = 1.0


def _sample(scene, kn, kt_kn):
    """A square sample packing with the scene's radii, bonded: (assembly, law, damping)."""
    p, c, d = scene["particles"], scene["contact"], scene["damping"]
    r0, cv = p["mean_radius"], p["cv"]
    side = math.sqrt(SAMPLE_DISCS * math.pi * r0**2 * (1 + cv**2) / 0.91)
    x, r = pack([np.array([[0, 0], [side, 0], [side, side], [0, side]], float)], r0, cv, seed=p["seed"])
    density = scene["material"]["density"] / 0.91
    a = dem.Assembly.from_discs(x, r, density)
    dem.bond(a, c["tolerance"] * r.min())
    law = dem.ContactLaw(kn, kt_kn * kn)
    return a, law, dem.Damping(d["alpha"], d["alpha"], d["xi"], d["xi"])


def check_scene(source, sample=True):
    """What a run of the scene would model.

    ``sample=False`` (``insitu check --quick``) validates and estimates without
    the sample packing: no time step, no step counts or times.

    Returns
    -------
    dict
        ``name``, ``target`` (description), ``zone_area`` [m^2],
        ``particles`` (estimate), ``contact`` {kn, kt_kn, source}, ``dt`` [s],
        ``steps`` {loading, relaxation_min (relax_time), relaxation_max (the cap)},
        ``memory_bytes``, ``seconds`` {packing, per_run, per_run_max, typical} (estimates).

    Raises
    ------
    SceneError, ValueError
        As ``insitu run`` would, before any work.
    """
    plan = plan_scene(source)
    scene, target, strategy = plan.scene, plan.target, plan.strategy
    s_in = scene["install"]
    n = int(round(plan.n_discs))
    kn, kt_kn = plan.kn, plan.kt_kn
    out = {
        "name": scene["name"], "target": target.description, "zone_area": float(domain_area(target.loops)),
        "particles": n, "contact": {"kn": kn, "kt_kn": kt_kn, "source": plan.contact_source},
        "memory_bytes": int(plan.memory_bytes), "memory_available_bytes": int(plan.memory_available),
        "calibrate": bool(s_in["calibrate"]), "strategy": strategy, "warnings": _needs(scene, target, n),
        "dt": None, "steps": None, "seconds": None,
    }
    if not sample:
        return out
    a, law, damping = _sample(scene, kn, kt_kn)
    solver = dem.ExplicitSolver(a, law, damping, dt_safety=s_in["dt_safety"],
                                allow_unstable=s_in["allow_unstable"])
    dt = solver.dt
    n_load = max(1, math.ceil(s_in["loading_time"] / dt))
    n_relax = math.ceil(s_in["relax_time"] / dt)
    per_run = (n_load + RELAX_TYPICAL * n_relax) * n * SECONDS_PER_PARTICLE_STEP
    per_run_max = (n_load + RELAX_CAP * n_relax) * n * SECONDS_PER_PARTICLE_STEP
    if strategy == "static":
        per_run = per_run_max = n * SECONDS_PER_STATIC_DISC
    out.update({
        "dt": float(dt),
        "steps": {"loading": n_load, "relaxation_min": n_relax, "relaxation_max": math.ceil(RELAX_CAP * n_relax)},
        "seconds": {"packing": n / PACKING_RATE, "per_run": per_run,
                    "per_run_max": per_run_max,
                    "typical": n / PACKING_RATE + (2 if s_in["calibrate"] else 1) * per_run},
    })
    return out


def _needs(scene, target, n):
    """Where the scene asks for more (or less) than its figures need."""
    p, s_in = scene["particles"], scene["install"]
    r_rve = s_in["rve_factor"] * 2.2 * p["mean_radius"]          # r_max ~ 2.2 mean radii (Table 1)
    depth = zone_inradius(prepare_loops(target.loops))
    out = []
    if depth < r_rve:
        out.append(f"install.rve_factor: the RVE (radius ~{r_rve:.3g} m) is wider than the zone is deep "
                   f"({depth:.3g} m): no RVE would lie inside; use rve_factor <= {depth / (2.2 * p['mean_radius']):.2f} "
                   "or smaller particles")
    elif depth > RVE_DEPTHS_ENOUGH * r_rve:
        coarser = p["mean_radius"] * depth / (RVE_DEPTHS_ENOUGH * r_rve)
        out.append(f"particles.mean_radius: the zone is {depth / r_rve:.0f} RVE radii deep; a mean radius up to "
                   f"{coarser:.3g} m ({(coarser / p['mean_radius'])**3:.0f}x cheaper: particles x steps) still "
                   f"leaves it {RVE_DEPTHS_ENOUGH:.0f} deep, >90 % of the RVEs inside; finer discs improve the "
                   "averaged figures little (paper square: CV of the averaged syy 0.020 at 4 000 discs, 0.016 at "
                   "50 000) -- keep them if the later excavation needs the resolution")
    return out


def format_check(c):
    """The one-screen text of :func:`check_scene`."""
    s = c["seconds"]
    head = [
        f"{c['name']}: scene valid",
        f"target     {c['target']}",
        f"DEM zone   {c['zone_area']:.4g} m2, about {c['particles']} particles",
        f"contact    kn = {c['contact']['kn']:.4g} Pa, kt/kn = {c['contact']['kt_kn']:.4f} ({c['contact']['source']})",
        f"memory     about {size_text(c['memory_bytes'])} at the packing's peak ({size_text(c['memory_available_bytes'])} "
        f"available)",
    ]
    if s is None:
        return "\n".join(head + [f"warning: {w}" for w in c["warnings"]])
    return "\n".join(head + [
        ("strategy   static: one sparse solve per run, no time steps" if c["strategy"] == "static" else
         f"time step  {c['dt']:.3g} s; loading {c['steps']['loading']} steps, relaxation until quasi-static, "
         f"~{c['steps']['relaxation_min']} steps (relax_time), at most {c['steps']['relaxation_max']}"),
        f"time       packing ~{s['packing']:.0f} s, each installation run ~{s['per_run']:.0f} s "
        f"(at most {s['per_run_max']:.0f} s); "
        f"~{s['typical']:.0f} s in all with {'a calibration of usually 1-2 runs' if c['calibrate'] else 'one run'}",
    ] + [f"warning: {w}" for w in c["warnings"]])
