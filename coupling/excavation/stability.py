"""Where the coupled explicit scheme fails: the excavation's stage around the coupled stable time step.

A small circular tunnel (1 m radius at 20 m depth, gravity, about 2 000
discs, its zone coupled to the condensed far field) is installed once; then
its full excavation (one stage, λ = 0) is relaxed at time-step factors
around the coupled system's stable limit, for several dampings. A row per
run: ``stable`` False where the solver detected the instability
(:class:`dem.InstabilityError`), else whether the stage became quasi-static
and how far its wall convergence lies from the reference run's (factor 0.5,
the heaviest damping), over the crown's.
"""
import dataclasses
import time

import numpy as np

import dem

from ..physics import state as states
from ..physics.installation import install_scene, silent
from ..scene.plan import plan_scene
from .stages import Settings, excavate

#: time-step factors of the coupled limit, and (alpha, xi) damping cases
FACTORS = (0.5, 0.8, 0.95, 1.05, 1.2, 1.5, 2.0)
DAMPING = ((0.4, 0.8), (0.7, 0.1), (0.2, 0.0), (0.0, 0.0))
#: steps the stage may take (the undamped case never settles)
MAX_STEPS = 20000


def coupled_tunnel():
    """The scene: a 1 m tunnel, its DEM zone 2 m about the axis, core included, coupled to the far field."""
    return {
        "name": "coupled_stability",
        "material": {"E": 10.0e9, "nu": 0.2, "density": 2600.0},
        "virgin_stress": {"kind": "farfield"},
        "farfield": {"load": "gravity", "dem_group": "dem",
                     "tunnel": {"width": 30.0, "height": 30.0, "depth": 20.0, "radius": 1.0, "ring": 1.0,
                                "core": "dem", "h_fine": 1.5, "h_coarse": 4.0}},
        "domain": {"fixed_point": [0.0, -20.0]},
        "particles": {"mean_radius": 0.04, "cv": 0.25, "seed": 1},
        "install": {"accuracy": 0.02},
        "excavation": {"stages": [0.0]},
    }


def coupled_stability(factors=FACTORS, damping=DAMPING, progress=None):
    """Rows (dicts) of the coupled stage's runs; see the module docstring."""
    plan = plan_scene(coupled_tunnel())
    installed = states.of_installation(install_scene(plan, silent))
    runs = [(a, x, f) for a, x in damping for f in factors]
    reference = _run(installed, plan, 0.4, 0.8, 0.5)
    for k, (alpha, xi, f) in enumerate(runs):
        res = _run(installed, plan, alpha, xi, f)
        row = {"bench": "stability", "case": "coupled", "particles": int(installed.assembly.n), "alpha": alpha,
               "xi": xi, "dt_safety": f, "stable": res["stable"], "quasi_static": res["quasi_static"],
               "steps": res["steps"], "method_field_error": None, "detail": res["detail"],
               "seconds": res["seconds"]}
        if res["stable"]:
            diff = np.array(res["convergence"]) - np.array(reference["convergence"])
            row["method_field_error"] = float(np.sqrt(np.mean(diff ** 2)) / abs(reference["convergence"][0]))
        if progress:
            progress(k + 1, len(runs))
        yield row


def _run(installed, plan, alpha, xi, factor):
    state = dataclasses.replace(installed, damping=dem.Damping(alpha, alpha, xi, xi))
    settings = Settings((0.0,), "farfield", 1e-4, MAX_STEPS, factor, True)
    t0 = time.perf_counter()
    try:
        ex = excavate(state, plan.opening, settings, plan.target.farfield)
    except dem.InstabilityError as e:
        return {"stable": False, "quasi_static": False, "steps": 0, "detail": str(e).split(";")[0][:120],
                "seconds": time.perf_counter() - t0}
    s = ex.stages[-1]
    return {"stable": True, "quasi_static": s.quasi_static, "steps": s.steps, "detail": "",
            "convergence": [s.convergence[k] for k in ("crown", "invert", "left", "right")],
            "seconds": time.perf_counter() - t0}
