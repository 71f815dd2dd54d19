"""Where methods fail: each failure is detected and explained with its exit status, never silent garbage.

2 input refused, 3 ran but no quasi-static state / accuracy missed (files written, the reason in
report.json), 4 numerical instability. Small zones (a few hundred discs), so each case takes seconds.
"""
import json
import subprocess
import sys


BASE = """
name = "{name}"
[material]
E = 16.5e9
nu = 0.19
density = 2600.0
[virgin_stress]
kind = "uniform"
sxx = {sxx}
syy = -6.0e6
[domain]
polygon = {polygon}
[particles]
mean_radius = 0.03
[install]
calibrate = false
strategy = "{strategy}"
{install}
[contact]
kn = 12.5e9
kt_kn = 0.24
{contact}
[damping]
{damping}
"""
SQUARE = "[[-0.6, -0.6], [0.6, -0.6], [0.6, 0.6], [-0.6, 0.6]]"


def run(tmp_path, name="case", sxx=-1.33e6, polygon=SQUARE, strategy="A", install="", contact="",
        damping="alpha = 0.7\nxi = 0.1"):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(BASE.format(name=name, sxx=sxx, polygon=polygon, strategy=strategy, install=install,
                                 contact=contact, damping=damping))
    out = tmp_path / name
    p = subprocess.run([sys.executable, "-m", "coupling", "run", str(scene), "--out", str(out)],
                       capture_output=True, text=True)
    report = json.loads((out / "report.json").read_text()) if (out / "report.json").is_file() else None
    return p, report


def test_a_time_step_above_the_limit_is_refused_unless_allowed(tmp_path):
    p, rep = run(tmp_path, "refused", install="dt_safety = 1.5")
    assert p.returncode == 2 and "dt_safety" in p.stderr and rep is None
    p, rep = run(tmp_path, "forced", install="dt_safety = 1.5\nallow_unstable = true")
    assert p.returncode == 4, p.stderr
    assert "instability" in p.stderr and "Traceback" not in p.stderr


def test_no_damping_reaches_no_quasi_static_state(tmp_path):
    p, rep = run(tmp_path, "undamped", damping="alpha = 0.0\nxi = 0.0", install="relax_time = 2e-3")
    assert p.returncode == 3, p.stderr
    assert not rep["converged"] and not rep["quasi_static"]["reached"]
    assert "no quasi-static state" in rep["reason"] and rep["quasi_static"]["unbalanced_ratio"] > 1e-4


def test_fast_loading_of_weak_bonds_breaks_them_and_says_so(tmp_path):
    p, rep = run(tmp_path, "fast_b", strategy="B", install="loading_time = 2e-6",
                 contact="tensile_strength = 2e4\nshear_strength = 2e4")
    assert p.returncode == 3, p.stderr
    assert rep["bonds"]["n_broken"] > 0 and not rep["converged"]
    assert "bonds broke" in rep["reason"]


def test_a_tensile_target_beyond_the_bond_strength(tmp_path):
    p, rep = run(tmp_path, "tension", sxx=2.0e6, contact="tensile_strength = 1e4")
    assert p.returncode == 3, p.stderr
    assert rep["bonds"]["n_broken"] > 0 and "bonds broke" in rep["reason"]


def test_an_rve_larger_than_the_zone_is_warned_with_the_largest_sound_factor(tmp_path):
    strip = "[[-1.5, -0.1], [1.5, -0.1], [1.5, 0.1], [-1.5, 0.1]]"           # 0.2 m thin: depth 0.1 m
    p, rep = run(tmp_path, "thin", polygon=strip, strategy="static")
    assert p.returncode == 3, p.stderr
    w = " ".join(rep["warnings"])
    assert "rve_factor" in w and "largest sound rve_factor" in w and "meaningless" in w
    factor = float(w.split("largest sound rve_factor is ")[1].split()[0])
    assert 0.5 < factor < 4.0                                 # 0.1 m of depth over r_max (~2.2 x 0.03 m)
    assert "warning:" in p.stdout


def test_a_poisson_ratio_out_of_reach_is_refused(tmp_path):
    scene = tmp_path / "nu.toml"
    scene.write_text(BASE.format(name="nu", sxx=-1.33e6, polygon=SQUARE, strategy="A", install="",
                                 contact="", damping="").replace("nu = 0.19", "nu = 0.4")
                     .replace("kn = 12.5e9\nkt_kn = 0.24\n", "").replace("calibrate = false", "calibrate = true"))
    p = subprocess.run([sys.executable, "-m", "coupling", "run", str(scene), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "material.nu" in p.stderr
