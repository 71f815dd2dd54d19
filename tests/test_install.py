"""Virgin-stress installation by inverse displacement, at reduced size (full size: test_install_slow)."""
import json

import numpy as np
import pytest

from coupling.physics.dem_setup import make_assembly
from coupling.physics.statistics import summary
from coupling.physics.strategies import install
from coupling.physics.zone import prepare_zone
from coupling.commands.run import run_scene
from coupling.scene import load_scene
from coupling.scene.plan import plan_scene
from dem import stress as dstress

MATERIAL = {"E": 16.5e9, "nu": 0.19, "density": 2600.0}


def _scene(polygon, stress=None, mean_radius=0.0406, **extra):
    raw = {"name": "t", "material": dict(MATERIAL), "domain": {"polygon": polygon, "fixed_point": [0.0, 0.0]},
           "particles": {"mean_radius": mean_radius, "cv": 0.25, "seed": 3}}
    raw["virgin_stress"] = stress or {"kind": "uniform", "sxx": -1.33e6, "syy": -6.0e6, "sxy": 0.0}
    for k, v in extra.items():
        raw.setdefault(k, {}).update(v)
    return load_scene(raw)


SQUARE = [[-1.25, -1.25], [1.25, -1.25], [1.25, 1.25], [-1.25, 1.25]]      # ~1 000 discs of 40.6 mm


@pytest.fixture(scope="module")
def square_zone():
    scene = _scene(SQUARE)
    plan = plan_scene(scene)
    return plan.scene, plan.target, prepare_zone(plan)


def test_bonds_carry_nothing_as_generated(square_zone):
    scene, _, zone = square_zone
    import dem
    a, law, damping = make_assembly(zone, 12.5e9, 0.24, scene)
    s = dem.ExplicitSolver(a, law, damping)
    assert a.n_bonds > 2.8 * a.n
    # zero to rounding: |x_j - x_i| - r_i - r_j - g0 is a difference of nearly equal numbers
    assert np.abs(s.micro_stress(corrected=False)).max() <= 1e-12 * 6.0e6
    s.run(50)                                          # nothing moves a stress-free bonded assembly
    assert np.abs(a.x - zone.x_free).max() <= 1e-15


def test_the_free_shape_is_the_paper_map_of_the_current_one(square_zone):
    scene, _, zone = square_zone
    exx, eyy, _ = zone.dmap.eps[0, 0], zone.dmap.eps[1, 1], zone.dmap.eps[0, 1]
    # compressive virgin stress: the stress-free square is larger
    assert exx > 0 or eyy < 0
    assert np.allclose(zone.free[0], np.asarray(SQUARE) - np.asarray(SQUARE) @ zone.dmap.eps.T)
    assert np.allclose(zone.dmap.to_current(zone.x_free), zone.x_target)


def test_strategies_a_and_b_agree_and_hit_the_target(square_zone):
    """The paper's tuned (kn, kt/kn) on our packing: both strategies, the same state (Table 3)."""
    scene, target, zone = square_zone
    means = {}
    for strategy in ("A", "B"):
        res = install(zone, 12.53e9, 0.2423, scene, strategy=strategy)
        assert res.quasi_static
        st = summary(zone, res, target)
        means[strategy] = st.averaged.mean
        assert st.relative_norm < 0.02                      # uncalibrated on this smaller packing
    norm = np.linalg.norm(means["A"][:2])
    assert np.abs(means["A"] - means["B"]).max() <= 0.005 * norm


def test_calibrated_run_meets_the_accuracy(tmp_path):
    scene = _scene(SQUARE, install={"accuracy": 0.005})
    rep = run_scene(scene, out=tmp_path / "sq", progress=False).report
    assert rep["converged"] and rep["relative_error"]["norm"] <= 0.005
    t, a = rep["target"], rep["averaged"]
    for c in ("sxx", "syy"):
        assert abs(a[c]["mean"] - t[c]) <= 0.005 * abs(t[c])
    assert len(rep["calibration"]["iterations"]) <= 4
    on_disk = json.loads((tmp_path / "sq" / "report.json").read_text())
    for key in ("n_particles", "porosity", "coordination_number", "radius", "contact", "target", "micro",
                "averaged", "rve_radius", "relative_error", "field_error", "calibration", "strategy",
                "converged", "steps", "dt", "timing", "handover"):
        assert key in on_disk, key
    assert on_disk["schema"] == "insitu.report/1"
    from _figures import assert_drawn
    sq = tmp_path / "sq"
    # micro (alpha 0.5) and averaged (alpha 0.7) histograms with the target line, for sxx and syy
    assert_drawn(sq / "stress_histograms.png", (1100, 440), 2, [("tab:blue", 0.5), ("tab:orange", 0.7), "k"])
    assert_drawn(sq / "stress_history.png", (770, 440), 1, ["tab:blue", "tab:red"])
    assert_drawn(sq / "calibration.png", (1100, 440), 1, ["tab:blue", "tab:red", "k", "tab:purple"])
    assert_drawn(sq / "rve_study.png", (1100, 440), 2, ["C0", "k"])


def test_rotated_principal_stresses_in_an_l_shaped_zone(tmp_path):
    """sxy != 0 in a non-convex zone: each component's mean within 1 % of the target's norm."""
    ell = [[-1.2, -1.2], [1.2, -1.2], [1.2, 0.0], [0.0, 0.0], [0.0, 1.2], [-1.2, 1.2]]
    s = {"kind": "uniform", "sxx": -3.0e6, "syy": -5.0e6, "sxy": 1.5e6}
    rep = run_scene(_scene(ell, s, mean_radius=0.035), out=tmp_path / "l", progress=False).report
    t = np.array([s["sxx"], s["syy"], s["sxy"]])
    norm = np.sqrt(t[0] ** 2 + t[1] ** 2 + 2 * t[2] ** 2)
    for j, c in enumerate(("sxx", "syy", "sxy")):
        assert abs(rep["averaged"][c]["mean"] - t[j]) <= 0.01 * norm, c


def test_geostatic_field_in_a_tall_zone(tmp_path):
    """20 m tall, K0 = 0.5, the particles carry their weight: field error rms <= 3 % (interior)."""
    zone = [[-2.5, -40.0], [2.5, -40.0], [2.5, -20.0], [-2.5, -20.0]]
    s = {"kind": "geostatic", "surface_y": 0.0, "K0": 0.5}
    scene = _scene(zone, s, mean_radius=0.06, domain={"fixed_point": [0.0, -30.0]},
                   particles={"seed": 1})
    rep = run_scene(scene, out=tmp_path / "g", progress=False).report
    assert rep["inverse_displacement"]["incompatibility"] < 1e-8
    assert rep["quasi_static"]["reached"]
    assert rep["field_error"]["rms"] <= 0.03


def test_a_poisson_ratio_bonded_discs_cannot_reach_is_refused(tmp_path):
    scene = _scene(SQUARE)
    scene["material"]["nu"] = 0.3
    with pytest.raises(ValueError, match=r"material\.nu: .*range"):
        run_scene(scene, out=tmp_path / "x", progress=False)
    assert not (tmp_path / "x").exists()


def test_reaction_correction_restores_boundary_particles(square_zone):
    """With the correction the boundary particles' micro stress is on the interior's level."""
    scene, target, zone = square_zone
    res = install(zone, 12.53e9, 0.2423, scene, scene["install"]["strategy"])
    plain = dstress.voigt(res.solver.micro_stress(corrected=False))
    b = zone.boundary
    ratio_plain = plain[b, 1].mean() / plain[~b, 1].mean()
    ratio_corr = res.micro[b, 1].mean() / res.micro[~b, 1].mean()
    assert abs(1 - ratio_corr) < abs(1 - ratio_plain)


def test_static_strategy_is_the_state_strategy_a_relaxes_to(square_zone):
    """Strategy static against A relaxed far (unbalanced ratio 1e-7): averaged means within 0.1 %, every
    particle's averaged stress within 1 % of the target's norm (issue: static solver)."""
    scene, target, zone = square_zone
    sc = {**scene, "install": dict(scene["install"], relax_time=0.05)}
    a_run = install(zone, 12.53e9, 0.2423, sc, "A", relax_ratio=1e-7)
    s_run = install(zone, 12.53e9, 0.2423, sc, strategy="static")
    assert a_run.quasi_static and s_run.quasi_static and s_run.steps == 0
    norm = np.linalg.norm(target.constant[:2])
    mean_a, mean_s = np.nanmean(a_run.averaged, axis=0), np.nanmean(s_run.averaged, axis=0)
    assert np.abs(mean_a - mean_s).max() <= 0.001 * norm
    assert np.nanmax(np.abs(a_run.averaged - s_run.averaged)) <= 0.01 * norm
    # the reactions the hand-over takes are the same too
    b = zone.boundary
    assert np.abs(a_run.assembly.reaction[b] - s_run.assembly.reaction[b]).max() <= \
        0.01 * np.abs(s_run.assembly.reaction[b]).max()


def test_static_strategy_carries_the_weight_of_a_geostatic_zone(tmp_path):
    """Under gravity the static solve loads the weights: the field error of a tall zone as with A."""
    scene = _scene([[-2.5, -20.0], [2.5, -20.0], [2.5, 0.0], [-2.5, 0.0]],
                   {"kind": "geostatic", "K0": 0.5, "surface_y": 0.0}, mean_radius=0.08,
                   install={"strategy": "static"})
    rep = run_scene(scene, out=tmp_path / "geo", progress=False).report
    assert rep["strategy"] == "static" and rep["steps"] == 0
    assert rep["field_error"]["rms"] <= 0.03 and rep["converged"]


def test_auto_picks_static_only_where_bonds_cannot_break():
    from coupling.physics.strategies import choose
    s = _scene(SQUARE, install={"strategy": "auto"})
    assert choose(s)[0].name == "static"
    s = _scene(SQUARE, install={"strategy": "auto"}, contact={"tensile_strength": 5e5})
    strategy, why = choose(s)
    assert strategy.name == "A" and "break" in why
    assert choose(_scene(SQUARE, install={"strategy": "B"}))[0].name == "B"
