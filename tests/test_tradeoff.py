"""The speed-accuracy sweep: its front, and the methods converging to the same relaxed state."""
from coupling.commands import tradeoff
from coupling.report import plots

from _figures import assert_drawn


def test_pareto_front_keeps_only_undominated_runs():
    rows = [{"seconds": 1.0, "method_field_error": 1e-2}, {"seconds": 2.0, "method_field_error": 1e-3},
            {"seconds": 3.0, "method_field_error": 5e-3}, {"seconds": 0.5, "method_field_error": 1e-1},
            {"seconds": 2.0, "method_field_error": 2e-3}]
    assert plots.pareto(rows) == [3, 0, 1]


def test_sweep_rows_on_a_small_square(tmp_path):
    """static is the reference (zero method error); A relaxed ends within O(strain) of it, and a loose
    relaxation tolerance costs accuracy where a tight one does not."""
    scene = {"name": "s", "material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0},
             "virgin_stress": {"kind": "uniform", "sxx": -1.33e6, "syy": -6.0e6},
             "domain": {"polygon": [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]},
             "particles": {"mean_radius": 0.0406}}
    variants = [("static", {}, None), ("A", {"damping": {"alpha": 0.7, "xi": 0.1}}, 1e-5),
                ("A", {"damping": {"alpha": 0.7, "xi": 0.1}}, 3e-2)]
    rows = list(tradeoff.sweep(scene, kn=12.55e9, kt_kn=0.24, variants=variants))
    assert [r["method"] for r in rows] == ["static", "A", "A"]
    assert rows[0]["method_error"] == 0.0 and rows[0]["steps"] == 0
    tight, loose = rows[1], rows[2]
    assert tight["method_error"] <= 1e-3 and tight["method_field_error"] <= 2e-3
    assert loose["steps"] < tight["steps"] and loose["method_field_error"] > 3 * tight["method_field_error"]
    path = tradeoff.write_csv(tmp_path / "t.csv", rows)
    assert path.read_text().splitlines()[0].startswith("bench,scene,particles,method")
    plots.tradeoff(tmp_path / "t.png", rows)
    # three panels; in each both series are drawn (alpha 0.8): static (C0) and A (C1); the fronts in black
    assert_drawn(tmp_path / "t.png", (1950, 600), 1, [("C0", 0.8), ("C1", 0.8), "k"], least=20)


def test_stability_rows_detect_steps_beyond_the_limit():
    """Below the limit of its own damping a run is stable and relaxes; at 1.5 times it the instability
    is detected (and reported as such), for light and heavy damping alike."""
    scene = {"name": "s", "material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0},
             "virgin_stress": {"kind": "uniform", "sxx": -1.33e6, "syy": -6.0e6},
             "domain": {"polygon": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]},
             "particles": {"mean_radius": 0.03}, "install": {"relax_time": 3e-3}}
    rows = list(tradeoff.stability(scene, 12.55e9, 0.24, factors=(0.8, 1.5), damping=((0.7, 0.1), (0.4, 0.8))))
    assert [(r["alpha"], r["dt_safety"]) for r in rows] == [(0.7, 0.8), (0.7, 1.5), (0.4, 0.8), (0.4, 1.5)]
    for r in rows:
        if r["dt_safety"] == 0.8:
            assert r["stable"] and r["quasi_static"] and r["method_field_error"] < 2e-3
        else:
            assert not r["stable"] and "instability" in r["detail"]
