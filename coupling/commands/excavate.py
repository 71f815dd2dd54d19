"""``insitu excavate``: the staged excavation of a scene's opening, from its installed state.

The installed state is read from an earlier ``insitu run`` output of the same
scene (``--from DIR``: ``state.npz`` and the hand-over, checked against the
scene) or made first (the installation runs as ``insitu run`` would). The
stages (:mod:`coupling.excavation.stages`) follow; the report and the files go
into the output folder (default ``out/<name>-excavation``), written whole.
"""
import csv
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem import CONTACT

from ..excavation import opening as openings
from ..excavation.rock import rock_fields
from ..excavation.stages import Settings, excavate
from ..physics import state as states
from ..physics.installation import Snapshot, install_scene, status
from ..report import plots, vtk
from ..report.files import write_report
from ..report.folder import output_folder
from ..report.progress import Progress
from ..scene import input_files, load_scene
from ..scene.plan import plan_scene
from ..scene.schema import SceneError

SCHEMA = "insitu.excavation/1"


@dataclass
class ExcavationResult:
    """What ``insitu excavate`` produced: ``report`` (report.json's content) and ``excavation``
    (:class:`coupling.excavation.stages.Excavation`: the final assembly, the stages, the coupling)."""

    report: dict
    excavation: object


def default_out(scene):
    """``out/<name>-excavation``."""
    return Path("out") / f"{scene['name']}-excavation"


def excavate_scene(source, out=None, start=None, progress=True, farfield=None):
    """Excavate the scene's opening in stages and write the results (the Python API of ``insitu excavate``).

    Parameters
    ----------
    source : path or dict
        The scene (TOML file or parsed dict), with its ``[excavation]`` table.
    out : path, optional
        Output folder (default ``out/<name>-excavation``); replaced when complete.
    start : path, optional
        An ``insitu run`` output folder of the same scene to continue; default:
        install first.
    progress : bool
        Show progress bars on stderr.
    farfield : fem.FarField, optional
        A far field in memory in place of the scene's ``[farfield]`` (as for
        :func:`coupling.run_scene`).

    Returns
    -------
    ExcavationResult

    Raises
    ------
    coupling.scene.SceneError
        Naming the key: no opening, an opening outside the zone, a coupling
        the scene cannot have.
    coupling.physics.state.StateError
        ``start`` is not a readable state, or not this scene's.
    """
    t_start = time.perf_counter()
    scene = load_scene(source, farfield=farfield)
    out = Path(out) if out is not None else default_out(scene)
    start = None if start is None else Path(start)
    protect = input_files(scene) + ([] if start is None else [start / "state.npz", start / "handover.npz"])
    with output_folder(out, protect=protect, command="excavate") as stage:
        bars = (lambda label: Progress(label, enabled=progress))
        bar = bars("target")
        plan = plan_scene(scene, farfield=farfield)
        opening = _opening(plan)
        bar.done(f"opening of {openings.area(opening):.4g} m², boundary {scene['excavation']['boundary']}")
        installed, installation = _start(plan, start, bars)
        t_start_done = time.perf_counter()
        ex = excavate(installed, opening, Settings.of(scene), plan.target.farfield, bars)
        t_out = time.perf_counter()
        bar = bars("output")
        report = make_report(plan, installed, installation, ex, start)
        write_files(stage, plan, installed, ex, opening, report)
        report["timing"] = {"start_s": t_start_done - t_start, "setup_s": ex.seconds["setup"],
                            "stages_s": ex.seconds["stages"], "output_s": time.perf_counter() - t_out}
        report["timing"]["total_s"] = time.perf_counter() - t_start
        bar.done(f"{len(write_report(stage, report))} files")
    return ExcavationResult(report, ex)


def _opening(plan):
    """The plan's opening, or the scene's reason there is none; and the coupling's requirements."""
    scene = plan.scene
    if plan.opening is None:
        raise SceneError(plan.opening_why)
    if scene["excavation"]["boundary"] == "farfield":
        if plan.target.farfield is None or scene["domain"]["polygon"] is not None:
            raise SceneError("excavation.boundary: 'farfield' couples the zone to the far-field mesh through the "
                             "hand-over, which needs the zone located by the mesh (farfield.mesh or "
                             "[farfield.tunnel], no domain.polygon); use boundary = \"fixed\"")
    return plan.opening


def _start(plan, start, bars):
    """The installed state: read from ``start`` and checked against the plan, or installed now."""
    if start is None:
        inst = install_scene(plan, bars)
        return states.of_installation(inst), inst
    bar = bars("load state")
    installed = states.load(start)
    check_start(plan, installed, start)
    bar.done(f"{installed.assembly.n} particles from {start}")
    return installed, None


#: relative tolerance of the comparison of a state's zone and hand-over with the scene's
MATCH = 1e-9
#: the far field's excavation displacement error per r̄/a (rms; measured on a circular tunnel with FE edges
#: of 15-21 r̄, docs/excavation.md): the DEM's resolution of the opening's wall
RESOLUTION_ERROR = 2.3
#: the far-field error above which the report warns (the excavation tests' 5 % bound)
RESOLUTION_WARNING = 0.05


def check_start(plan, installed, start):
    """Refuse a state that is not the installation of this scene (its zone, its hand-over, its opening).

    Raises
    ------
    coupling.physics.state.StateError
        Naming the folder and what differs.
    """
    loops = plan.target.loops
    scale = max(float(np.ptp(np.vstack(loops), axis=0).max()), 1e-300)
    same = len(loops) == len(installed.loops) and all(
        a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=MATCH * scale) for a, b in zip(loops, installed.loops))
    if not same:
        raise states.StateError(f"{start}: the installed zone is not this scene's (its outline differs): run "
                                "`insitu run` on this scene, or give --from the output of this scene's run")
    h = installed.handover
    if plan.scene["excavation"]["boundary"] == "farfield":
        if h is None:
            raise states.StateError(f"{start}: no hand-over (handover.npz) to couple the far field through")
        xy = plan.target.farfield.node_coordinates(h.node_ids) if h.node_ids.max(initial=-1) < \
            plan.target.farfield.n_nodes() else None
        if xy is None or not np.allclose(xy, h.node_xy, rtol=0.0, atol=MATCH * scale):
            raise states.StateError(f"{start}: the hand-over's FE nodes are not this scene's far-field mesh "
                                    "(was the mesh changed since the run?)")


def make_report(plan, installed, installation, ex, start):
    """report.json's content (timing and files aside)."""
    scene = plan.scene
    reasons, warnings = [], []
    stages = [{"lambda": s.lam, "steps": s.steps, "unbalanced_ratio": s.unbalanced_ratio,
               "quasi_static": s.quasi_static, "n_broken": s.n_broken, "n_broken_total": s.n_broken_total,
               "n_overloaded": s.n_overloaded, "n_held": s.n_held,
               "convergence": s.convergence, "force_balance_error": s.force_balance, "seconds": s.seconds}
              for s in ex.stages]
    late = [f"{k + 1} (λ = {s.lam:g}, ratio {s.unbalanced_ratio:.2e})" for k, s in enumerate(ex.stages)
            if not s.quasi_static]
    if late and ex.method == "static":
        reasons.append(f"stage {', '.join(late)}: the Newton steps on the factorised network reached no "
                       f"equilibrium (until_ratio {scene['excavation']['until_ratio']:g})")
    elif late:
        reasons.append(f"stage {', '.join(late)} reached no quasi-static state within excavation.max_steps "
                       f"= {scene['excavation']['max_steps']} (until_ratio {scene['excavation']['until_ratio']:g})")
    over = [f"{k + 1} (λ = {s.lam:g}, {s.n_overloaded} bonds)" for k, s in enumerate(ex.stages) if s.n_overloaded]
    if over:
        reasons.append(f"excavation.method = 'static' is elastic, but stage {', '.join(over)} loads bonds beyond "
                       "the [contact] strengths (they would break): use method = \"explicit\" or \"auto\"")
    inst_report = None
    if installation is not None:
        ok, why = status(installation)
        inst_report = {"converged": ok, "reason": "; ".join(why) or None,
                       "relative_error": float(installation.stats.relative_norm)}
        if not ok:
            reasons.append("the installation did not converge: " + "; ".join(why))
    warnings += resolution_warnings(plan.opening, ex.assembly.r)
    rock = ex.rock
    return {
        "schema": SCHEMA, "name": scene["name"], "converged": not reasons, "reason": "; ".join(reasons) or None,
        "warnings": warnings,
        "start": {"from": None if start is None else str(start), "strategy": installed.strategy,
                  "installation": inst_report},
        "outline": {"kind": "tunnel" if isinstance(scene["excavation"]["outline"], str) else "polygon",
                    "area": openings.area(plan.opening), "centroid": openings.centroid(plan.opening),
                    "probes": {p.name: {"point": p.point, "inward": p.inward} for p in ex.probes}},
        "wall": ex.wall_geometry, "n_removed": ex.n_core, "n_particles": int(ex.assembly.n),
        "boundary": scene["excavation"]["boundary"],
        "method": ex.method, "method_why": ex.method_why,
        "coupling": None if rock is None else {
            "n_interface_nodes": int(rock.masters.k), "n_slaves": int(len(rock.masters.slaves)),
            "order": int(installed.handover.order), "n_mass_scaled": rock.n_scaled,
            "interface_stiffness_max": float(np.abs(rock.masters.stiffness).max())},
        "dt": ex.solver.dt, "dt_stable": ex.solver.dt_stable, "dt_safety": scene["install"]["dt_safety"],
        "until_ratio": scene["excavation"]["until_ratio"], "max_steps": scene["excavation"]["max_steps"],
        "support_pressure": ex.p0, "stages": stages,
    }


def resolution_warnings(opening, radii):
    """A warning when the discs resolve the opening too coarsely for a far field within 5 %."""
    a = float(np.sqrt(openings.area(opening) / np.pi))
    ratio = float(np.mean(radii)) / a
    expected = RESOLUTION_ERROR * ratio
    if expected <= RESOLUTION_WARNING:
        return []
    return [f"the discs (mean radius {np.mean(radii):.3g} m) resolve the opening (equivalent radius {a:.3g} m) "
            f"at a/{1 / ratio:.0f}: expect the excavation displacement around the zone to be off by about "
            f"{100 * expected:.0f} % rms ({RESOLUTION_ERROR} r/a, measured on a circular tunnel; "
            f"a/{RESOLUTION_ERROR / RESOLUTION_WARNING:.0f} or finer keeps it within "
            f"{100 * RESOLUTION_WARNING:.0f} %)"]


def write_files(stage, plan, installed, ex, opening, report):
    """particles.pvd, bonds.vtp, farfield.vtu, ground_reaction.png and convergence.csv into ``stage``."""
    scene = plan.scene
    a = ex.assembly
    boundary = (a.kinematic | installed.boundary[ex.ids]).astype(np.int8)
    if scene["output"]["vtk"]:
        snaps = [Snapshot(f"stage {k + 1} lambda {s.lam:g}", s.x, s.velocity, s.micro, s.averaged, s.displacement)
                 for k, s in enumerate(ex.stages)]
        vtk.particle_series(stage, snaps, a.r, boundary, nu=scene["material"]["nu"], ids=ex.ids)
        _bonds(stage / "bonds.vtp", ex)
        ff = plan.target.farfield
        if ff is not None:
            _farfield(stage / "farfield.vtu", ff, ex, opening)
    conv = {name: [s.convergence[name] for s in ex.stages] for name in openings.PROBES}
    plots.ground_reaction(stage / "ground_reaction.png", [s.lam for s in ex.stages], conv, ex.p0,
                          f"{scene['name']}: ground reaction ({report['boundary']} boundary)")
    _convergence_csv(stage / "convergence.csv", ex)


def _bonds(path, ex):
    """Every bond (intact or broken: the cracks) and every contact that carries force, as lines."""
    a = ex.assembly
    pi, pj, _, f = ex.solver.contact_forces()
    key = a.pi * a.n + a.pj
    rows = np.searchsorted(key, pi * a.n + pj)
    force = np.zeros((a.n_pairs, 2))
    force[rows] = f
    carries = np.zeros(a.n_pairs, bool)
    carries[rows] = True
    keep = (a.state != CONTACT) | carries            # a contact only while it touches
    vtk.bonds(path, a.x, a.pi[keep], a.pj[keep], force[keep], a.state[keep])


def _farfield(path, ff, ex, opening):
    rock = ex.rock
    du_nodes = rock.masters.u if rock is not None else None
    in_opening = openings.inside(ff.mesh.p, opening)
    last = ex.stages[-1]
    fields = rock_fields(ff, None if rock is None else rock.condensed, du_nodes, ex.assembly.x, last.displacement,
                         np.nan_to_num(last.averaged), in_opening)
    ff.write_vtu(path, extra={"excavation_displacement": (fields.excavation_displacement, "m"),
                              "excavated": (fields.excavated, "-")},
                 displacement=fields.displacement, stress=fields.stress, gauss=False)


def _convergence_csv(path, ex):
    names = list(openings.PROBES)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["stage", "lambda", *[f"{n}_m" for n in names], *[f"pressure_{n}_Pa" for n in names],
                    "n_broken", "n_broken_total", "unbalanced_ratio", "steps", "quasi_static"])
        w.writerow([0, 1.0, *[0.0] * 4, *[ex.p0[n] for n in names], 0, 0, "", 0, True])
        for k, s in enumerate(ex.stages):
            w.writerow([k + 1, s.lam, *[f"{s.convergence[n]:.9e}" for n in names],
                        *[f"{s.lam * ex.p0[n]:.9e}" for n in names], s.n_broken, s.n_broken_total,
                        f"{s.unbalanced_ratio:.6e}", s.steps, s.quasi_static])


def exit_status(report):
    """0 every stage quasi-static (and the installation converged), 3 otherwise."""
    return 0 if report["converged"] else 3
