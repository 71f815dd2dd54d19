"""``insitu pack``: pack a scene's domain as given and report the packing's quality."""
import time
from pathlib import Path

import numpy as np

from dem.neighbours import pairs_within_gap
from dem.packing import BYTES_PER_DISC, pack
from dem.packing.quality import packing_statistics
from dem.resources import available_memory

from ..report import plots, vtk
from ..report.files import write_json
from ..report.folder import output_folder
from ..scene import SceneError, domain_loops, input_files
from ..scene.load import scene_names
from ..scene.plan import memory_needed


def pack_scene(scene, out):
    """Pack ``[domain]`` with ``[particles]``; write packing.json, packing.vtp and two PNGs.

    Parameters
    ----------
    scene : dict
        A validated scene (:func:`coupling.scene.load_scene`).
    out : path
        Output folder, replaced whole when the files are complete.

    Returns
    -------
    dict
        The content of packing.json.
    """
    loops = domain_loops(scene)
    with output_folder(out, protect=input_files(scene), command="pack") as stage:
        have = available_memory()
        memory_needed(scene, loops, have)
        p = scene["particles"]
        t0 = time.perf_counter()
        try:
            x, r = pack(loops, p["mean_radius"], p["cv"], seed=p["seed"], max_discs=have / BYTES_PER_DISC)
        except ValueError as e:
            raise SceneError(scene_names(str(e))) from None
        seconds = time.perf_counter() - t0
        tol = scene["contact"]["tolerance"]
        stats = packing_statistics(x, r, loops, tolerance_fraction=tol)
        stats["seconds"] = seconds
        stats["warnings"] = quality_warnings(stats, p["cv"])
        pi, pj, _ = pairs_within_gap(x, r, tol * r.min())
        write_json(stage / "packing.json", stats)
        vtk.packing(stage / "packing.vtp", x, r)
        plots.radius_histogram(stage / "radius_histogram.png", r, title=f"{scene['name']}: radii")
        plots.contact_directions(stage / "contact_directions.png", x, pi, pj,
                                 title=f"{scene['name']}: bond directions")
    return stats


#: quality bounds of a packing fit for virgin-stress installation (issue 3; the paper's Table 1)
QUALITY = {"porosity": 0.10, "coordination_number": 5.5, "max_overlap_ratio": 0.10,
           "max_protrusion_ratio": 0.05, "rattler_fraction": 0.01, "fabric_anisotropy": 0.05, "cv": 0.03}


def quality_warnings(stats, cv):
    """Sentences naming each quality figure of ``stats`` outside :data:`QUALITY`.

    Parameters
    ----------
    stats : dict
        :func:`dem.packing.quality.packing_statistics`.
    cv : float
        The requested coefficient of variation.

    Returns
    -------
    list of str
        Empty for a packing that meets every bound.
    """
    q, out = QUALITY, []
    for key, worse in (("porosity", "above"), ("coordination_number", "below"),
                       ("max_overlap_ratio", "above"), ("max_protrusion_ratio", "above"),
                       ("rattler_fraction", "above"), ("fabric_anisotropy", "above")):
        value = stats[key]
        if (value > q[key]) if worse == "above" else (value < q[key]):
            out.append(f"{key} {value:.3g} is {worse} {q[key]:g}")
    got = stats["radius"]["cv"]
    if abs(got - cv) > q["cv"]:
        out.append(f"radius cv {got:.3f} differs from the requested {cv:g} by more than {q['cv']:g}"
                   " (the tangency fit needs a spread of about 0.14; cv below 0.1 packs poorly)")
    if not stats["boundary_covered"]:
        out.append(f"boundary not covered: a stretch of {stats['largest_uncovered_stretch']:.3g} m "
                   "has no disc within the bond tolerance")
    return out


def default_out(scene):
    """``out/<scene name>``."""
    return Path("out") / scene["name"]


def bench_packing(n, seed=0):
    """Time packing ~n discs in a unit square (mean radius chosen for n at porosity 0.1).

    Returns a JSON-ready dict: ``bench, particles, seconds, particles_per_s``.
    """
    side = 1.0
    cv = 0.25
    mean_r = np.sqrt(0.9 * side * side / (np.pi * n * (1 + cv * cv)))
    loops = [np.array([[0, 0], [side, 0], [side, side], [0, side]], float)]
    t0 = time.perf_counter()
    x, r = pack(loops, mean_r, cv, seed=seed)
    seconds = time.perf_counter() - t0
    return {"bench": "packing", "particles": int(len(r)), "seconds": float(f"{seconds:.6g}"),
            "particles_per_s": float(f"{len(r) / seconds:.4g}")}
