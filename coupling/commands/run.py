"""``insitu run``: the whole installation of a scene, its report and its files."""
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics import handover, state
from ..physics.calibration import moduli_warnings, relations
from ..physics.compliance import correction_of
from ..physics.installation import install_scene, rve_size_study, status, warnings
from ..physics.statistics import packing_figures
from ..report import plots, vtk
from ..report.files import write_report
from ..report.folder import output_folder
from ..report.progress import Progress
from ..scene import input_files, load_scene
from ..scene.plan import plan_scene

SCHEMA = "insitu.report/1"


@dataclass
class RunResult:
    """What ``insitu run`` produced: ``report`` (report.json's content) and ``state`` (the installed
    :class:`coupling.physics.state.InstalledState`, as state.npz holds it)."""

    report: dict
    state: object


def run_scene(source, out=None, progress=True, farfield=None):
    """Install the virgin stress of a scene and write its results (the Python API of ``insitu run``).

    Parameters
    ----------
    source : path or dict
        The scene (TOML file or parsed dict).
    out : path, optional
        Output folder (default ``out/<scene name>``); replaced when complete.
    progress : bool
        Show progress bars on stderr.
    farfield : fem.FarField, optional
        A far field in memory (a user's scikit-fem model: :meth:`fem.FarField.from_skfem`) in place of
        the scene's ``[farfield]``; the hand-over and the particles' weight as for a ``.msh`` scene.

    Returns
    -------
    RunResult
        ``.report`` (the content of ``report.json``) and ``.state`` (the installed state).
    """
    t_start = time.perf_counter()
    scene = load_scene(source, farfield=farfield)
    out = Path(out) if out is not None else Path("out") / scene["name"]
    with output_folder(out, protect=input_files(scene), command="run") as stage:     # refused before any work
        bars = (lambda label: Progress(label, enabled=progress))
        bar = bars("target")
        plan = plan_scene(scene, farfield=farfield)   # what check says: the same refusals, before packing
        t = plan.target
        bar.done(t.kind + (f" (FE model of {t.farfield.n_nodes()} nodes)" if t.farfield else ""))
        inst = install_scene(plan, bars)
        report = make_report(inst)
        t_out = time.perf_counter()
        bar = bars("output")
        installed = state.of_installation(inst)
        state.write(installed, stage)
        write_files(stage, inst)
        report["timing"] = {"total_s": 0.0, "packing_s": inst.seconds["packing"],
                            "calibration_s": inst.seconds["calibration"], "install_s": float(inst.result.seconds),
                            "output_s": 0.0}
        report["timing"]["output_s"] = time.perf_counter() - t_out
        report["timing"]["total_s"] = time.perf_counter() - t_start
        bar.done(f"{len(write_report(stage, report))} files")
    return RunResult(report, installed)


def make_report(inst):
    """report.json's content (timing and files aside), made once from the installation."""
    plan, zone, result, stats = inst.plan, inst.zone, inst.result, inst.stats
    scene, s_in = plan.scene, plan.scene["install"]
    a = result.assembly
    converged, reasons = status(inst)
    last = inst.last
    report = {"schema": SCHEMA, "name": scene["name"]}
    report.update(packing_figures(result, zone, scene))
    report["contact"] = {"kn": last.kn, "kt": last.kn * last.kt_kn, "kt_kn": last.kt_kn}
    report.update(stats.as_report())
    report["calibration"] = {"iterations": [step.as_dict() for step in inst.steps]}
    report.update({
        "strategy": plan.strategy, "strategy_reason": plan.strategy_reason, "accuracy": s_in["accuracy"],
        "converged": converged,
        "reason": "; ".join(reasons) or None,
        "steps": int(result.steps), "dt": None if result.dt is None else float(result.dt),
        "quasi_static": {"reached": bool(result.quasi_static), "unbalanced_ratio": float(result.ratio)},
        "bonds": {"n_bonds": int(a.n_bonds) + result.n_broken, "n_broken": result.n_broken},
        "warnings": warnings(zone, result, stats) + moduli_warnings(inst.steps, scene["material"]),
        "inverse_displacement": {"kind": type(zone.dmap).__name__, "incompatibility": zone.dmap.incompatibility,
                                 "fixed_point": list(map(float, scene["domain"]["fixed_point"])),
                                 "strain_correction": correction_of(zone).report(zone)},
        "target_description": plan.target.description,
    })
    report["handover"] = None
    if inst.handover is not None:
        report["handover"] = handover.summary(inst.handover)
        ff = plan.target.farfield
        report["handover"]["round_trip"] = (handover.round_trip(ff, inst.handover)
                                            if ff.has_displacement and ff.supported else None)
    return report


def write_files(stage, inst):
    """The figures, the VTK files, the hand-over and the LAMMPS export of an installation into ``stage``."""
    plan, zone, result, stats = inst.plan, inst.zone, inst.result, inst.stats
    scene, target, tracked = plan.scene, plan.target, inst.tracked
    a = result.assembly
    name = scene["name"]
    plots.stress_histograms(stage / "stress_histograms.png", result.micro, result.averaged, stats.target,
                            f"{name}: micro and averaged stresses")
    h = result.history
    if "micro" in h and len(h["micro"]):
        plots.stress_history(stage / "stress_history.png", h["time"], h["micro"],
                             scene["install"]["loading_time"], tracked, target.stress_at(a.x[[tracked]])[0])
    plots.calibration(stage / "calibration.png", inst.steps, stats.target)
    factors, values = rve_size_study(a.x, a.r, result.micro, zone.loops, tracked)
    plots.rve_study(stage / "rve_study.png", factors, values, target.stress_at(a.x[[tracked]])[0])
    if scene["output"]["vtk"]:
        vtk.particle_series(stage, inst.snapshots, zone.r, zone.boundary, nu=scene["material"]["nu"])
        pi, pj, force = result.forces
        force_all = np.zeros((a.n_pairs, 2))
        force_all[pair_rows(a, pi, pj)] = force
        vtk.bonds(stage / "bonds.vtp", a.x, a.pi, a.pj, force_all, a.state)
        if target.farfield is not None:
            target.farfield.write_vtu(stage / "farfield.vtu")
    if inst.handover is not None:
        handover.write(inst.handover, stage)
        vtk.interface(stage / "interface.vtp", inst.handover)
    if scene["output"]["lammps"]:
        from ..lammps.export import export

        (stage / "lammps").mkdir()
        export(stage / "lammps", zone, inst.last.kn, inst.last.kt_kn, scene, target, result, relations())


def pair_rows(a, pi, pj):
    """Rows of the assembly's (pi, pj)-sorted pair list holding the pairs (pi, pj)."""
    key = a.pi.astype(np.int64) * a.n + a.pj
    return np.searchsorted(key, np.asarray(pi, np.int64) * a.n + pj)


def exit_status(report):
    """0 converged, 3 ran but not within accuracy or not quasi-static."""
    return 0 if report["converged"] else 3
