"""``insitu bench tradeoff``: wall time against error for the installation methods (the speed-accuracy chart).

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

from .calibration import frob
from .install import install, prepare_zone, summary
from .plan import first_parameters, plan_scene
from .scene import load_scene

#: the variants: (method label, strategy, scene overrides {section: {key: value}}, relax_ratio)
VARIANTS = [
    ("static", "static", {}, None),
    ("A", "A", {}, None),
    ("B", "B", {}, None),
    ("A", "A", {"install": {"loading_time": 2.5e-4}}, None),
    ("A", "A", {"install": {"loading_time": 4e-3}}, None),
    ("A", "A", {}, 1e-2),
    ("A", "A", {}, 1e-3),
    ("A", "A", {}, 1e-5),
    ("A", "A", {"damping": {"alpha": 0.7, "xi": 0.1}}, None),
    ("A", "A", {"damping": {"alpha": 0.7, "xi": 0.1}}, 1e-3),
    ("A", "A", {"damping": {"alpha": 0.9, "xi": 0.0}}, None),
    ("A", "A", {"damping": {"alpha": 0.2, "xi": 0.3}}, None),
    ("A", "A", {"install": {"dt_safety": 0.3}}, None),
    ("A", "A", {"install": {"dt_safety": 0.9}}, None),
    ("B", "B", {"damping": {"alpha": 0.7, "xi": 0.1}}, None),
]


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
    exact = install(zone, kn, kt_kn, scene, strategy="static")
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
    for k, (method, strategy, overrides, ratio) in enumerate(variants):
        sc = _scene_with(scene, overrides)
        t0 = time.perf_counter()
        res = install(zone, kn, kt_kn, sc, strategy=strategy, relax_ratio=ratio)
        seconds = time.perf_counter() - t0
        st = summary(zone, res, target)
        mean_dev, field_dev = _deviation(res, exact, t_norm)
        yield {"bench": "tradeoff", "scene": scene["name"], "particles": int(len(zone.r)), "method": method,
               "variant": _label(overrides, ratio), "seconds": seconds, "steps": int(res.steps),
               "quasi_static": bool(res.quasi_static),
               "relative_error": st["relative_error"]["norm"], "field_error_rms": st["field_error"]["rms"],
               "cv_sxx": st["averaged"]["sxx"]["cv"], "cv_syy": st["averaged"]["syy"]["cv"],
               "method_error": mean_dev, "method_field_error": field_dev}
        if progress:
            progress(k + 1, len(variants))


def pareto(rows, x="seconds", y="method_field_error"):
    """Indices of the rows no other row beats in both ``x`` and ``y`` (smaller is better), by ``x``."""
    order = sorted(range(len(rows)), key=lambda i: (rows[i][x], rows[i][y]))
    front, best = [], np.inf
    for i in order:
        if rows[i][y] < best:
            front.append(i)
            best = rows[i][y]
    return front


def write_csv(path, rows):
    path = Path(path)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def plot(path, rows, y="method_field_error", floor=1e-5):
    """Wall time (log x) against error (log y), a marker per method, the Pareto front drawn and labelled."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6))
    markers = {"static": "s", "A": "o", "B": "^"}
    for scene in sorted({r["scene"] + f" ({r['particles']} discs)" for r in rows}):
        sub = [r for r in rows if r["scene"] + f" ({r['particles']} discs)" == scene]
        for m in markers:
            pts = [r for r in sub if r["method"] == m]
            if pts:
                ax.scatter([p["seconds"] for p in pts], [max(p[y], floor) for p in pts], marker=markers[m],
                           label=f"{m}, {scene}", alpha=0.8)
        explicit = [r for r in sub if r["method"] != "static"]
        for group, style in ((sub, "k--"), (explicit, "k:")):       # the front, and that of the explicit runs
            front = [group[i] for i in pareto(group, y=y)] if group else []
            ax.plot([p["seconds"] for p in front], [max(p[y], floor) for p in front], style, lw=0.8)
            for p in front:
                ax.annotate(f"{p['method']}: {p['variant']}", (p["seconds"], max(p[y], floor)), fontsize=7,
                            xytext=(4, 4), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the installation [s] (packing excluded)")
    ax.set_ylabel("rms deviation of the averaged stress from the static equilibrium / ||target||")
    ax.set_title(f"Speed against accuracy (static is the reference, drawn at {floor:g}; the explicit runs' "
                 "floor ~4e-4 is their geometric non-linearity)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: the stability chart's axes: time-step factors (of each damping's own stable limit) and damping cases
STABILITY_FACTORS = (0.5, 0.8, 0.95, 1.05, 1.2, 1.5, 2.0)
STABILITY_DAMPING = ((0.4, 0.8), (0.7, 0.1), (0.2, 0.0), (0.0, 0.0))


def stability(source, kn, kt_kn, factors=STABILITY_FACTORS, damping=STABILITY_DAMPING, progress=None):
    """Strategy A at time-step factors around the stable limit, for several dampings; one row per run.

    ``stable`` False where the solver detected the instability (``dem.InstabilityError``), else the
    deviation from the static equilibrium and whether it became quasi-static.
    """
    import dem

    scene = load_scene(source)
    target, zone, exact, t_norm = _reference(scene, kn, kt_kn)
    total, k = len(factors) * len(damping), 0
    for alpha, xi in damping:
        for f in factors:
            sc = _scene_with(scene, {"damping": {"alpha": alpha, "xi": xi},
                                     "install": {"dt_safety": f, "allow_unstable": True}})
            row = {"bench": "stability", "particles": int(len(zone.r)), "alpha": alpha, "xi": xi,
                   "dt_safety": f, "stable": True, "quasi_static": False, "steps": 0, "method_field_error": None,
                   "detail": ""}
            t0 = time.perf_counter()
            try:
                res = install(zone, kn, kt_kn, sc, strategy="A")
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


def plot_stability(path, rows):
    """Time-step factor against damping: the error where stable, a cross where the run blew up."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    cases = list(dict.fromkeys((r["alpha"], r["xi"]) for r in rows))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ok = [r for r in rows if r["stable"] and r["method_field_error"] is not None]
    sc = ax.scatter([r["dt_safety"] for r in ok], [cases.index((r["alpha"], r["xi"])) for r in ok],
                    c=[max(r["method_field_error"], 1e-6) for r in ok], norm=LogNorm(), s=160, cmap="viridis",
                    edgecolors=["k" if r["quasi_static"] else "r" for r in ok])
    bad = [r for r in rows if not r["stable"]]
    ax.scatter([r["dt_safety"] for r in bad], [cases.index((r["alpha"], r["xi"])) for r in bad], marker="x",
               s=120, c="r", label="instability detected (exit 4)")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yticks(range(len(cases)), [f"alpha {a:g}, xi {x:g}" for a, x in cases])
    ax.set_xscale("log")
    ax.set_xticks([0.5, 0.8, 1.0, 1.5, 2.0], ["0.5", "0.8", "1", "1.5", "2"])
    ax.set_xticks([], minor=True)
    ax.set_ylim(-0.5, len(cases) - 0.5)
    ax.set_xlabel("time step / stable limit of that damping (dt_safety)")
    fig.colorbar(sc, ax=ax, label="rms deviation from the static equilibrium / ||target||")
    ax.set_title("Where the explicit method fails (red edge: no quasi-static state in the time allowed)", fontsize=9)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
