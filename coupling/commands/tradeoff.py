"""``insitu bench tradeoff`` and ``stability``: wall time against error for the installation methods.

On a scene (default the paper's square) with fixed micro-parameters, each
method variant installs the virgin stress on the same packing; recorded are
the wall time of the installation (packing excluded) and its errors: against
the target (report.json's ``relative_error.norm``, ``field_error.rms``, CVs)
and against the exact relaxed state (the static equilibrium of the same
packing: ``method_error`` = the largest deviation of the averaged means,
``method_field_error`` = the rms per-particle deviation, both over
‖target‖), which isolates what the method itself costs in accuracy.
"""
import csv
import time
import tomllib
from pathlib import Path

import numpy as np

import dem

from ..physics.statistics import frob, summary
from ..physics.strategies import STRATEGIES, install
from ..physics.zone import prepare_zone
from ..scene import load_scene
from ..scene.plan import first_parameters, plan_scene

#: the variants: (strategy of :data:`STRATEGIES`, scene overrides {section: {key: value}}, relax_ratio):
#: every strategy with the scene's settings first, then the explicit ones varied
VARIANTS = [(name, {}, None) for name in ("static", "A", "B")] + [
    ("A", {"install": {"loading_time": 2.5e-4}}, None),
    ("A", {"install": {"loading_time": 4e-3}}, None),
    ("A", {}, 1e-2),
    ("A", {}, 1e-3),
    ("A", {}, 1e-5),
    ("A", {"damping": {"alpha": 0.7, "xi": 0.1}}, None),
    ("A", {"damping": {"alpha": 0.7, "xi": 0.1}}, 1e-3),
    ("A", {"damping": {"alpha": 0.9, "xi": 0.0}}, None),
    ("A", {"damping": {"alpha": 0.2, "xi": 0.3}}, None),
    ("A", {"install": {"dt_safety": 0.3}}, None),
    ("A", {"install": {"dt_safety": 0.9}}, None),
    ("B", {"damping": {"alpha": 0.7, "xi": 0.1}}, None),
]
assert all(v[0] in STRATEGIES for v in VARIANTS)


def default_variants(n):
    """The variants of a sweep at ``n`` discs: all of them up to 20 000, each strategy's defaults beyond."""
    return VARIANTS if n <= 20000 else [v for v in VARIANTS if v[1:] == ({}, None)]


def paper_square():
    """The paper's square scene (``examples/paper_square.toml``, installed with the package), validated."""
    from importlib.resources import files

    return load_scene({**tomllib.loads(files("coupling").joinpath("data/paper_square.toml").read_text()),
                       "path": None})


def _label(overrides, relax_ratio):
    parts = [f"{k}={v:g}" for sec in overrides.values() for k, v in sec.items()]
    if relax_ratio is not None:
        parts.append(f"ratio={relax_ratio:g}")
    return ", ".join(parts) or "defaults"


def _scene_with(scene, overrides):
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in scene.items()}
    for sec, kv in overrides.items():
        out[sec].update(kv)
    return out


def _reference(scene, kn, kt_kn):
    """Target, zone (one packing) and the exact relaxed state (static equilibrium) of a scene; ‖target‖."""
    plan = plan_scene(scene)
    target = plan.target
    zone = prepare_zone(plan)
    exact = install(zone, kn, kt_kn, scene, "static")
    return target, zone, exact, frob(target.stress_at(zone.x_target).mean(axis=0))


def _deviation(res, exact, t_norm):
    """(largest deviation of the averaged means, rms per-particle deviation) from ``exact``, over ‖target‖."""
    dev = res.averaged - exact.averaged
    ok = ~np.isnan(dev[:, 0])
    return (float(np.abs(np.nanmean(dev, axis=0)).max() / t_norm),
            float(np.sqrt(np.mean(np.sum(dev[ok] ** 2, axis=1))) / t_norm))


def sweep(source, kn=None, kt_kn=None, variants=VARIANTS, mean_radius=None, progress=None):
    """Run every variant on one packing of the scene; yield one row (dict) per run.

    Parameters
    ----------
    source : path or dict
        The scene; its ``[contact]`` kn, kt_kn are used (else the given ones, else the relations'
        first guess).
    mean_radius : float, optional
        Override the scene's mean radius (the particle-count axis).
    """
    scene = load_scene(source)
    if mean_radius is not None:
        scene["particles"]["mean_radius"] = float(mean_radius)
    k0, r0 = first_parameters(scene)
    kn, kt_kn = kn or k0, kt_kn or r0
    target, zone, exact, t_norm = _reference(scene, kn, kt_kn)
    for k, (strategy, overrides, ratio) in enumerate(variants):
        sc = _scene_with(scene, overrides)
        t0 = time.perf_counter()
        res = install(zone, kn, kt_kn, sc, strategy, relax_ratio=ratio)
        seconds = time.perf_counter() - t0
        st = summary(zone, res, target)
        mean_dev, field_dev = _deviation(res, exact, t_norm)
        cv = st.averaged.as_dict()
        yield {"bench": "tradeoff", "scene": scene["name"], "particles": int(len(zone.r)), "method": strategy,
               "variant": _label(overrides, ratio), "seconds": seconds, "steps": int(res.steps),
               "quasi_static": bool(res.quasi_static),
               "relative_error": st.relative_norm, "field_error_rms": st.field.rms,
               "cv_sxx": cv["sxx"]["cv"], "cv_syy": cv["syy"]["cv"],
               "method_error": mean_dev, "method_field_error": field_dev}
        if progress:
            progress(k + 1, len(variants))


def write_csv(path, rows):
    """The rows (dicts with the same keys) as a CSV with a header."""
    path = Path(path)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


#: the stability chart's axes: time-step factors (of each damping's own stable limit) and damping cases
STABILITY_FACTORS = (0.5, 0.8, 0.95, 1.05, 1.2, 1.5, 2.0)
STABILITY_DAMPING = ((0.4, 0.8), (0.7, 0.1), (0.2, 0.0), (0.0, 0.0))


def stability(source, kn, kt_kn, factors=STABILITY_FACTORS, damping=STABILITY_DAMPING, progress=None):
    """Strategy A at time-step factors around the stable limit, for several dampings; one row per run.

    ``stable`` False where the solver detected the instability (``dem.InstabilityError``), else the
    deviation from the static equilibrium and whether it became quasi-static.
    """
    scene = load_scene(source)
    target, zone, exact, t_norm = _reference(scene, kn, kt_kn)
    total, k = len(factors) * len(damping), 0
    for alpha, xi in damping:
        for f in factors:
            sc = _scene_with(scene, {"damping": {"alpha": alpha, "xi": xi},
                                     "install": {"dt_safety": f, "allow_unstable": True}})
            row = {"bench": "stability", "case": "installation", "particles": int(len(zone.r)), "alpha": alpha,
                   "xi": xi,
                   "dt_safety": f, "stable": True, "quasi_static": False, "steps": 0, "method_field_error": None,
                   "detail": ""}
            t0 = time.perf_counter()
            try:
                res = install(zone, kn, kt_kn, sc, "A")
            except dem.InstabilityError as e:
                row.update(stable=False, detail=str(e).split(";")[0][:120])
            else:
                row.update(quasi_static=bool(res.quasi_static), steps=int(res.steps),
                           method_field_error=_deviation(res, exact, t_norm)[1])
            row["seconds"] = time.perf_counter() - t0
            k += 1
            if progress:
                progress(k, total)
            yield row
