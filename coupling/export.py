"""``insitu export lammps``: calibrate a scene, then write its installation for LAMMPS.

The calibration tunes (kn, kt/kn) on the static equilibrium (as ``insitu run``
does before its explicit run); that state is the reference LAMMPS's result is
compared with. ``insitu run`` with ``[output] lammps = true`` writes the same
files into ``<out>/lammps`` from its own (explicit) run.
"""
from pathlib import Path

from .check import preflight
from .install import prepare_zone
from .lammps_export import export
from .output import output_folder
from .progress import Progress
from .run import _calibrate, _central_particle, relations
from .scene import load_scene
from .target import build_target


def export_lammps(source, out, progress=True):
    """Calibrate the scene and write ``in.insitu``, ``data.insitu`` and the sidecar into ``out``.

    Parameters
    ----------
    source : path or dict
        The scene.
    out : path
        Folder, replaced whole when complete.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        The content of ``insitu_lammps.json``.
    """
    scene = load_scene(source)
    strategy = scene["install"]["strategy"]
    tuned = {**scene, "install": dict(scene["install"], strategy="static")}
    bar = Progress("target", enabled=progress)
    target = build_target(tuned)
    preflight(tuned, target.loops)
    bar.done(target.kind)
    bar = Progress("pack", enabled=progress)
    zone = prepare_zone(tuned, target)
    bar.done(f"{len(zone.r)} discs")
    result, _, iterations, _ = _calibrate(tuned, target, zone, [_central_particle(zone)], progress)
    last = iterations[-1]
    bar = Progress("export", enabled=progress)
    with output_folder(Path(out)) as stage:
        meta = export(stage, zone, last["kn"], last["kt_kn"], scene, target, result, relations(),
                      strategy=strategy)
    bar.done(f"{meta['n_particles']} discs, {meta['n_bonds']} bonds, Kr {meta['mapping']['Kr']:.4g}, "
             f"Ks {meta['mapping']['Ks']:.4g}")
    return meta
