"""``insitu export lammps``: calibrate a scene, then write its installation for LAMMPS.

The calibration tunes (kn, kt/kn) on the static equilibrium (as ``insitu run``
does before its explicit run); that state is the reference LAMMPS's result is
compared with. ``insitu run`` with ``[output] lammps = true`` writes the same
files into ``<out>/lammps`` from its own (explicit) run.
"""
from pathlib import Path

from ..lammps.export import export
from ..physics.calibration import relations
from ..physics.installation import install_scene
from ..report.folder import output_folder
from ..report.progress import Progress
from ..scene import input_files, load_scene
from ..scene.plan import plan_scene


def export_lammps(source, out, progress=True):
    """Calibrate the scene and write ``in.insitu``, ``data.insitu`` and the sidecar into ``out``.

    Parameters
    ----------
    source : path or dict
        The scene.
    out : path
        Folder, replaced whole when complete (an insitu output, or new).
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    dict
        The content of ``insitu_lammps.json``.
    """
    scene = load_scene(source)
    bars = (lambda label: Progress(label, enabled=progress))
    with output_folder(Path(out), protect=input_files(scene), command="export lammps") as stage:
        bar = bars("target")
        plan = plan_scene(scene, strategy="static")          # tuned on the static equilibrium
        bar.done(plan.target.kind)
        inst = install_scene(plan, bars)
        bar = bars("export")
        meta = export(stage, inst.zone, inst.last.kn, inst.last.kt_kn, scene, plan.target, inst.result,
                      relations(), strategy=scene["install"]["strategy"])
    bar.done(f"{meta['n_particles']} discs, {meta['n_bonds']} bonds, Kr {meta['mapping']['Kr']:.4g}, "
             f"Ks {meta['mapping']['Ks']:.4g}")
    return meta
