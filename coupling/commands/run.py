"""``insitu run``: the whole installation of a scene, its report and figures."""
import math
import sys
import time
from pathlib import Path

import numpy as np

import dem
from dem import stress as dstress

from . import handover, plots, vtk
from .calibration import frob, next_parameters
from .folder import output_folder
from .install import install, packing_figures, prepare_zone, summary
from .output import write_json
from .plan import plan_scene, relations
from .progress import Progress
from .scene import input_files, load_scene

SCHEMA = "insitu.report/1"
#: most static tuning steps of the calibration before the scene's strategy runs
MAX_TUNING = 6
#: most runs of the scene's explicit strategy (A, B) in the calibration
MAX_RUNS = 3
#: the static tuning aims at this fraction of ``accuracy``, so that the explicit run that follows (its
#: state differs from the static one by the geometric non-linearity, ~4e-4 on the paper's square) lands within
TUNE_MARGIN = 0.5


class RunFailed(RuntimeError):
    """The run stopped on a numerical instability (exit status 4)."""


def run_scene(source, out=None, progress=True):
    """Install the virgin stress of a scene and write its report (CONTRACT.md's Python API).

    Parameters
    ----------
    source : path or dict
        The scene (TOML file or parsed dict).
    out : path, optional
        Output folder (default ``out/<scene name>``); replaced when complete.
    progress : bool
        Show progress bars on stderr.

    Returns
    -------
    dict
        The content of ``report.json``.
    """
    t_start = time.perf_counter()
    scene = load_scene(source)
    out = Path(out) if out is not None else Path("out") / scene["name"]
    with output_folder(out, protect=input_files(scene), command="run") as stage:     # refused before any work
        return _run(scene, stage, progress, t_start)


def _run(scene, stage, progress, t_start):
    bar = Progress("target", enabled=progress)
    plan = plan_scene(scene)              # what check says: the same refusals, before packing
    scene, target, why = plan.scene, plan.target, plan.strategy_reason
    s_in = scene["install"]
    bar.done(target.kind + (f" (FE model of {target.farfield.n_nodes()} nodes)" if target.farfield else ""))
    bar = Progress("pack", enabled=progress)
    zone = prepare_zone(plan)
    bar.done(f"{len(zone.r)} discs")
    t_cal = time.perf_counter()
    track = [central_particle(zone)]
    result, stats, iterations, states = calibrate(plan, zone, track, progress)
    t_done = time.perf_counter()
    a = result.assembly
    n_broken = int(np.count_nonzero(a.state == dem.BROKEN))
    warnings = _warnings(zone, result, stats)
    converged, reasons = _status(result, stats, n_broken, s_in["accuracy"])
    last = iterations[-1]
    report = {"schema": SCHEMA, "name": scene["name"]}
    report.update(packing_figures(result, zone, scene))
    report["contact"] = {"kn": last["kn"], "kt": last["kn"] * last["kt_kn"], "kt_kn": last["kt_kn"]}
    report.update(stats)
    report["calibration"] = {"iterations": iterations}
    report.update({
        "strategy": s_in["strategy"], "strategy_reason": why, "accuracy": s_in["accuracy"],
        "converged": converged,
        "reason": "; ".join(reasons) or None,
        "steps": int(result.steps), "dt": None if result.dt is None else float(result.dt),
        "quasi_static": {"reached": bool(result.quasi_static), "unbalanced_ratio": float(result.ratio)},
        "bonds": {"n_bonds": int(a.n_bonds) + n_broken, "n_broken": n_broken},
        "warnings": warnings,
        "inverse_displacement": {"kind": type(zone.dmap).__name__, "incompatibility": zone.dmap.incompatibility,
                                 "fixed_point": list(map(float, scene["domain"]["fixed_point"]))},
        "target_description": target.description,
    })
    hand = _handover(scene, target, zone, result)
    report["handover"] = None
    if hand is not None:
        bar = Progress("hand-over", enabled=progress)
        report["handover"] = handover.summary(hand)
        report["handover"]["round_trip"] = (handover.round_trip(target.farfield, hand)
                                            if target.farfield.load == "gravity" else None)
        bar.done(f"{len(hand.node_ids)} FE nodes, {len(hand.particle_ids)} particles")
    t_out = time.perf_counter()
    bar = Progress("output", enabled=progress)
    _write(stage, scene, zone, result, stats, iterations, target, track[0], states)
    if hand is not None:
        handover.write(hand, stage)
        vtk.interface(stage / "interface.vtp", hand)
    if scene["output"]["lammps"]:
        from .lammps_export import export

        (stage / "lammps").mkdir()
        export(stage / "lammps", zone, last["kn"], last["kt_kn"], scene, target, result, relations())
    report["timing"] = {"total_s": 0.0, "packing_s": zone.seconds, "calibration_s": t_done - t_cal,
                        "install_s": float(result.seconds), "output_s": 0.0}
    report["timing"]["output_s"] = time.perf_counter() - t_out
    report["timing"]["total_s"] = time.perf_counter() - t_start
    report["files"] = sorted([p.name for p in stage.iterdir() if not p.name.startswith(".")] + ["report.json"])
    write_json(stage / "report.json", report)
    bar.done(f"{len(report['files'])} files")
    return report


def calibrate(plan, zone, track, progress):
    """The installation runs: one, or the calibration's until within accuracy.

    The calibration tunes on the static equilibrium (one sparse solve a
    step, at most :data:`MAX_TUNING`, aiming at :data:`TUNE_MARGIN` of the
    accuracy), then runs the scene's strategy with the tuned parameters and
    tunes on its runs while they miss (at most :data:`MAX_RUNS`). The last
    run is always the scene's own strategy: the report's numbers come from it.

    Returns
    -------
    result, stats : the last run and its statistics
    iterations : list of dict (report.json's calibration.iterations)
    states : list of dict (the particles.pvd series)
    """
    scene, strategy = plan.scene, plan.strategy
    s_in = scene["install"]
    kn, kt_kn = plan.kn, plan.kt_kn
    rel = relations() if s_in["calibrate"] else None
    iterations, history = [], []
    states = [{"x": zone.x_free, "r": zone.r, "boundary": zone.boundary, "stage": "initial (stress-free)"}]

    def one(method):
        k = len(iterations) + 1
        bar = Progress(f"install {k}", enabled=progress)
        result = _install(zone, kn, kt_kn, scene, track, bar.update, method)
        states.extend(_states(zone, result, k))
        stats = summary(zone, result, plan.target)
        avg = [stats["averaged"][c]["mean"] for c in ("sxx", "syy", "sxy")]
        iterations.append({"kn": kn, "kt_kn": kt_kn, "sxx": avg[0], "syy": avg[1], "sxy": avg[2],
                           "relative_error": stats["relative_error"]["norm"], "steps": result.steps,
                           "method": method})
        bar.done(f"{method}, error {stats['relative_error']['norm']:.4f}")
        return result, stats, avg

    def update(stats, avg):
        t_mean = [stats["target"][c] for c in ("sxx", "syy", "sxy")]
        return next_parameters(kn, kt_kn, avg, t_mean, rel, history)

    if s_in["calibrate"] and strategy != "static":
        for _ in range(MAX_TUNING):
            result, stats, avg = one("static")
            if _within(stats, s_in["accuracy"] * TUNE_MARGIN):
                break
            kn, kt_kn = update(stats, avg)
    runs = (MAX_TUNING if strategy == "static" else MAX_RUNS) if s_in["calibrate"] else 1
    for k in range(runs):
        result, stats, avg = one(strategy)
        if not s_in["calibrate"] or _within(stats, s_in["accuracy"]) or k == runs - 1:
            break
        kn, kt_kn = update(stats, avg)
    return result, stats, iterations, states


def _status(result, stats, n_broken, accuracy):
    """``converged`` and the reasons it is not (report.json's ``reason``)."""
    reasons = []
    if n_broken:
        reasons.append(f"{n_broken} bonds broke during the installation (the [contact] strengths are too low "
                       "for the virgin stress, or the loading too fast): the state is no longer elastic")
    if result.n_overloaded:
        reasons.append(f"{result.n_overloaded} bonds of the static state carry more than the [contact] strengths: "
                       "they would break (the static solve keeps every bond; run strategy A to follow the breakage)")
    if stats["field_error"]["n_interior"] == 0:
        reasons.append("no RVE lies inside the zone: the averaged stress cannot be judged (see warnings)")
    if not result.quasi_static:
        reasons.append(f"no quasi-static state within relax_time: unbalanced-force ratio {result.ratio:.2e}")
    if stats["relative_error"]["norm"] > accuracy:
        reasons.append(f"relative_error.norm {stats['relative_error']['norm']:.4g} > accuracy {accuracy}")
    return not reasons, reasons


def _warnings(zone, result, stats):
    """What the user should know about a run that is not an error."""
    from dem.geometry import boundary_distance

    out = []
    deepest = float(boundary_distance(result.assembly.x, zone.loops).max())
    r_max = float(zone.r.max())
    if stats["field_error"]["n_interior"] == 0:
        out.append(f"install.rve_factor: the RVE radius {result.r_rve:.4g} m exceeds the zone's depth: no particle "
                   f"lies farther than {deepest:.4g} m from its boundary, so every RVE is cut by it and the "
                   f"averaged stress is meaningless; the largest sound rve_factor is {deepest / r_max:.2f} "
                   f"(or use smaller particles)")
    elif stats["field_error"]["n_interior"] < 0.1 * len(zone.r):
        out.append(f"install.rve_factor: only {stats['field_error']['n_interior']} particles have their RVE inside "
                   f"the zone; rve_factor up to {deepest / r_max:.2f} is sound, smaller particles are better")
    return out


def _states(zone, result, k):
    """The particle states of installation run ``k`` for particles.pvd: after loading, after relaxation."""
    a = result.assembly
    loaded = [] if result.loaded is None else [dict(result.loaded, r=zone.r, boundary=zone.boundary,
                                                    stage=f"run {k} loaded")]
    return loaded + [{"x": a.x.copy(), "r": zone.r, "velocity": a.v.copy(), "micro": result.micro,
                      "averaged": result.averaged, "boundary": zone.boundary,
                      "stage": f"run {k} {'relaxed' if result.loaded is not None else 'static'}"}]


def _handover(scene, target, zone, result):
    """The interface to the far field, where the DEM zone is the mesh's zone (else None)."""
    if target.farfield is None or scene["domain"]["polygon"] is not None:
        return None
    a = result.assembly
    ids = np.flatnonzero(zone.boundary)
    return handover.build(target.farfield, a.x, a.r, ids, a.reaction[ids])


def _within(stats, accuracy):
    """The calibration's aim: relative_error.norm within ``accuracy``, and each significant component
    (at least a tenth of the target's norm) within ``accuracy`` of its own target value."""
    if stats["relative_error"]["norm"] > accuracy:
        return False
    t = stats["target"]
    norm = frob([t["sxx"], t["syy"], t["sxy"]])
    return all(abs(stats["averaged"][c]["mean"] - t[c]) <= accuracy * abs(t[c])
               for c in ("sxx", "syy", "sxy") if abs(t[c]) >= 0.1 * norm)


def _install(zone, kn, kt_kn, scene, track, update, strategy=None):
    t0 = time.perf_counter()
    try:
        res = install(zone, kn, kt_kn, scene, track=track, progress=update, strategy=strategy)
    except dem.InstabilityError as e:
        raise RunFailed(str(e)) from None
    res.seconds = time.perf_counter() - t0
    return res


def central_particle(zone):
    """The interior particle nearest the zone's centroid (the paper follows its node 1829)."""
    inner = np.flatnonzero(~zone.boundary)
    c = zone.x_target[inner].mean(axis=0)
    return int(inner[np.argmin(np.linalg.norm(zone.x_target[inner] - c, axis=1))])


def _write(stage, scene, zone, result, stats, iterations, target, tracked, states):
    a = result.assembly
    t = [stats["target"][c] for c in ("sxx", "syy", "sxy")]
    name = scene["name"]
    plots.stress_histograms(stage / "stress_histograms.png", result.micro, result.averaged, t,
                            f"{name}: micro and averaged stresses")
    h = result.history
    if "micro" in h and len(h["micro"]):
        plots.stress_history(stage / "stress_history.png", h["time"], h["micro"],
                             scene["install"]["loading_time"], tracked, target.stress_at(a.x[[tracked]])[0])
    plots.calibration(stage / "calibration.png", iterations, t)
    factors, values = rve_size_study(a.x, a.r, result.micro, zone.loops, tracked)
    plots.rve_study(stage / "rve_study.png", factors, values, target.stress_at(a.x[[tracked]])[0])
    if scene["output"]["vtk"]:
        vtk.particle_series(stage, states, nu=scene["material"]["nu"])
        pi, pj, force = result.forces
        force_all = np.zeros((a.n_pairs, 2))
        force_all[_pair_rows(a, pi, pj)] = force
        vtk.bonds(stage / "bonds.vtp", a.x, a.pi, a.pj, force_all, a.state)
        if target.farfield is not None:
            target.farfield.write_vtu(stage / "farfield.vtu")


def _pair_rows(a, pi, pj):
    """Rows of the assembly's (pi, pj)-sorted pair list holding the pairs (pi, pj)."""
    key = a.pi.astype(np.int64) * a.n + a.pj
    return np.searchsorted(key, np.asarray(pi, np.int64) * a.n + pj)


def rve_size_study(x, r, micro, loops, centre, n_cluster=7, factors=(1, 1.5, 2, 2.5, 3, 4, 5, 6, 8)):
    """Averaged stress at ``centre`` and its nearest neighbours for r_RVE = f r_max (Fig. 17)."""
    near = np.argsort(np.linalg.norm(x - x[centre], axis=1))[:n_cluster]
    vals = [dstress.rve_average(x, r, micro, loops, f * r.max(), points=x[near]) for f in factors]
    return list(factors), np.array(vals)


#: bounds of the hand-over check (issue 6): resultant and nodal RMS error of the mapped reactions
FORCE_BALANCE_BOUNDS = {"resultant": 0.005, "nodal_rms": 0.05}


def _handover_lines(h):
    if h is None:
        return []
    fb = h["force_balance_error"]
    lines = [f"hand-over: {h['n_interface_nodes']} FE nodes ({', '.join(h['interfaces'])}), "
             f"{h['n_boundary_particles']} boundary particles ({h['particles_per_node']['mean']:.0f} per node, "
             f"at least {h['particles_per_node']['min']}); force balance resultant {fb['resultant']:.2e}, "
             f"nodal rms {fb['nodal_rms']:.3f}"
             + (f"; round trip {h['round_trip']['max']:.2e} of {h['round_trip']['scale']:.3g} m"
                if h.get("round_trip") else "")]
    if fb["nodal_rms"] > FORCE_BALANCE_BOUNDS["nodal_rms"]:
        lines.append(f"  note: nodal rms above {FORCE_BALANCE_BOUNDS['nodal_rms']}: the interface nodes gather too few "
                     "particles; coarsen the FE mesh along the zone (README: sizing the interface)")
    return lines


def _files_line(files):
    """The output files, a time series as one entry."""
    steps = [f for f in files if f.startswith("particles_") and f.endswith(".vtp")]
    rest = [f for f in files if f not in steps]
    return ", ".join(f"{f} ({len(steps)} steps)" if f == "particles.pvd" else f for f in rest)


def exit_status(report):
    """0 converged, 3 ran but not within accuracy or not quasi-static."""
    return 0 if report["converged"] else 3


def print_summary(report, out, stream=sys.stdout):
    """A one-screen summary of a run."""
    e = report["relative_error"]
    ai = report.get("averaged_interior")
    lines = [
        f"{report['name']}: {report['n_particles']} particles, porosity {report['porosity']:.3f}, "
        f"coordination {report['coordination_number']:.2f}",
        f"contact kn = {report['contact']['kn']:.4g} Pa, kt/kn = {report['contact']['kt_kn']:.4f} "
        f"({len(report['calibration']['iterations'])} run(s)), strategy {report['strategy']}, "
        + (f"{report['steps']} steps of {report['dt']:.3g} s" if report["dt"] else "linear static solve"),
        "target   " + "  ".join(f"{c} {report['target'][c] / 1e6:9.4f}" for c in ("sxx", "syy", "sxy")) + " MPa",
        "averaged " + "  ".join(f"{c} {report['averaged'][c]['mean'] / 1e6:9.4f}" for c in ("sxx", "syy", "sxy"))
        + " MPa",
        f"relative error {e['norm']:.4f} (accuracy {report['accuracy']}), CV sxx "
        f"{report['averaged']['sxx']['cv'] or 0:.4f}, syy {report['averaged']['syy']['cv'] or 0:.4f}"
        + (f" (interior {ai['sxx']['cv'] or 0:.4f}, {ai['syy']['cv'] or 0:.4f})" if ai else "") + "; "
        f"field error rms {report['field_error']['rms'] if report['field_error']['rms'] is not None else float('nan'):.4f}",
        *_handover_lines(report.get("handover")),
        ("converged" if report["converged"] else f"NOT converged: {report['reason']}")
        + f"; {report['timing']['total_s']:.1f} s; wrote {out}",
    ]
    if report.get("files"):
        lines.append("files: " + _files_line(report["files"]))
    for w in report.get("warnings") or []:
        lines.append(f"warning: {w}")
    print("\n".join(lines), file=stream)
