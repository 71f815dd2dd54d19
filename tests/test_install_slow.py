"""The reference paper's two examples at full size (Tables 2-4): accuracy of the averaged means."""
from pathlib import Path

import numpy as np
import pytest

from coupling.commands.run import run_scene
from coupling.physics.compliance import StrainCorrection
from coupling.physics.statistics import summary
from coupling.physics.strategies import install
from coupling.physics.zone import prepare_zone
from coupling.scene import load_scene
from coupling.scene.plan import plan_scene

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
pytestmark = pytest.mark.slow


def _means(rep):
    return {c: rep["averaged"][c]["mean"] for c in ("sxx", "syy", "sxy")}


def _calibrated_within(rep, accuracy=0.005):
    """Converged in at most 4 runs (of which at most 2 static tuning steps and then one run of the scene's
    strategy), sxx and syy each within ``accuracy`` of its own target."""
    its = rep["calibration"]["iterations"]
    assert rep["converged"] and len(its) <= 4
    assert sum(i["method"] == "static" for i in its) <= 2 and its[-1]["method"] == rep["strategy"]
    t, m = rep["target"], _means(rep)
    for c in ("sxx", "syy"):
        assert abs(m[c] - t[c]) <= accuracy * abs(t[c]), c
    return m


def _strategy_b_at(rep):
    """The paper's square installed by strategy B with A's calibrated parameters and strain correction
    (no calibration of its own): its averaged means (3,) [Pa]."""
    scene = load_scene(EXAMPLES / "paper_square.toml")
    scene["install"].update(strategy="B", calibrate=False)
    scene["contact"].update(kn=rep["contact"]["kn"], kt_kn=rep["contact"]["kt_kn"])
    plan = plan_scene(scene)
    inv = rep["inverse_displacement"]
    de = np.array([inv["strain_correction"][c] for c in ("exx", "eyy", "exy")])
    zone = StrainCorrection(de, np.array(inv["fixed_point"])).apply(prepare_zone(plan))
    return summary(zone, install(zone, plan.kn, plan.kt_kn, plan.scene, "B"), plan.target).averaged.mean


def test_paper_square_strategies_a_and_b(tmp_path):
    rep = run_scene(EXAMPLES / "paper_square.toml", out=tmp_path / "a", progress=False).report
    m = _calibrated_within(rep)
    b = dict(zip(("sxx", "syy", "sxy"), _strategy_b_at(rep)))
    for c in ("sxx", "syy"):
        assert abs(b[c] - m[c]) <= 0.005 * abs(m[c]), c           # Table 3 against Table 2


def test_paper_arbitrary_shape(tmp_path):
    _calibrated_within(run_scene(EXAMPLES / "paper_arbitrary.toml", out=tmp_path / "arb", progress=False).report)
