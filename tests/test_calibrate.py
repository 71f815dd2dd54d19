"""Micro-parameter relations (dem.calibrate): closed forms, linearity, the shipped table, inversion."""
import json

import numpy as np
import pytest

from dem import calibrate
from dem.lattice import hexagonal_lattice
from fem.elasticity import stress_from_strain

R = 0.01


@pytest.fixture(scope="module")
def lattice():
    """A hexagonal lattice and a window spanning whole periods (2R x 2 sqrt(3) R) at its centre."""
    x = hexagonal_lattice(40, 46, R)
    c = x.mean(axis=0)
    w, h = 2 * R * 24, 2 * np.sqrt(3) * R * 13
    window = c + np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    return x, np.full(len(x), R), window


@pytest.fixture(scope="module")
def packing():
    x, r, _ = calibrate.square_packing(1500, seed=1)
    return x, r


# ------------------------------------------------------------ closed forms
@pytest.mark.parametrize("k", [0.0, 0.24, 1.0])
def test_hexagonal_lattice_moduli_equal_the_closed_form(lattice, k):
    x, r, window = lattice
    # the edge discs of both row parities prescribed, their rotations held: the lattice then
    # deforms affinely everywhere (a free edge disc short of neighbours would push or turn)
    m = calibrate.measure_moduli(x, r, k, window=window, boundary_width=2.5 * R,
                                 boundary_rotations="fixed")
    assert m["n_held"] == 0
    # closed forms written out independently of lattice_moduli
    K2 = np.sqrt(3) / 2                                   # lambda + mu, lambda = sqrt3/4 (1 - k)
    mu = np.sqrt(3) / 4 * (1 + k)
    assert m["K2_over_kn"] == pytest.approx(K2, rel=1e-6)
    assert m["mu_over_kn"] == pytest.approx(mu, rel=1e-6)
    assert m["nu2d"] == pytest.approx((1 - k) / (3 + k), rel=1e-6, abs=1e-9)
    assert m["E2d_over_kn"] == pytest.approx(2 * np.sqrt(3) * (1 + k) / (3 + k), rel=1e-6)
    assert m["nu"] == pytest.approx((1 - k) / 4, rel=1e-6, abs=1e-9)
    assert m["E_over_kn"] == pytest.approx(np.sqrt(3) / 8 * (1 + k) * (5 - k), rel=1e-6)
    closed = calibrate.lattice_moduli(k)
    assert m["E_over_kn"] == pytest.approx(float(closed["E_over_kn"]), rel=1e-6)
    assert m["nu"] == pytest.approx(float(closed["nu"]), rel=1e-6, abs=1e-9)
    assert m["fit_residual"] <= 1e-8                     # the lattice is isotropic
    # plane strain and 2D constants: nu = nu2d/(1 + nu2d), E = E2d (1 - nu^2)
    assert m["nu"] == pytest.approx(m["nu2d"] / (1 + m["nu2d"]), rel=1e-12, abs=1e-15)
    assert m["E_over_kn"] == pytest.approx(m["E2d_over_kn"] * (1 - m["nu"] ** 2), rel=1e-12)


def test_plane_strain_constants_give_back_the_stresses_through_the_far_field_law(lattice):
    """The (E, nu) measured are those fem's plane-strain law needs to give the same stresses."""
    x, r, window = lattice
    m = calibrate.measure_moduli(x, r, 0.3, kn=2e9, window=window, boundary_width=2.5 * R,
                                 boundary_rotations="fixed")
    for case, s in m["stress"].items():
        exx, eyy, exy = (m["strain"] * c for c in calibrate.STRAIN_CASES[case])
        expected = stress_from_strain(np.array([exx, eyy, exy]), m["E_over_kn"] * 2e9, m["nu"])
        np.testing.assert_allclose(s, expected, rtol=0, atol=1e-6 * np.abs(expected).max())


# ------------------------------------------------------------- a packing
def test_nu_decreases_and_e_increases_with_kt_kn_on_a_packing(packing):
    x, r = packing
    ms = [calibrate.measure_moduli(x, r, k) for k in (0.0, 0.2, 0.5, 1.0)]
    nu = [m["nu"] for m in ms]
    e = [m["E_over_kn"] for m in ms]
    assert np.all(np.diff(nu) < -0.02)
    assert np.all(np.diff(e) > 0.02)
    assert 0.2 < nu[0] < 0.3 and abs(nu[-1]) < 0.02      # the band of bonded discs
    assert all(m["fit_residual"] < 0.03 for m in ms)      # nearly isotropic
    # one case alone agrees with the fit: isotropy of the packing
    m = ms[1]
    assert m["mu_pure_shear_over_kn"] == pytest.approx(m["mu_simple_shear_over_kn"], rel=0.03)


def test_stresses_scale_with_kn(packing):
    x, r = packing
    one = calibrate.measure_moduli(x, r, 0.25, kn=1.0e9)
    two = calibrate.measure_moduli(x, r, 0.25, kn=2.0e9)
    for case in calibrate.STRAIN_CASES:
        np.testing.assert_allclose(two["stress"][case], 2.0 * np.array(one["stress"][case]),
                                   rtol=1e-9, atol=1e-9 * np.abs(one["stress"][case]).max())
    assert two["E_over_kn"] == pytest.approx(one["E_over_kn"], rel=1e-9)
    assert two["nu"] == pytest.approx(one["nu"], rel=1e-9)


def test_refuses_bad_arguments(packing):
    x, r = packing
    with pytest.raises(ValueError, match="kt_kn"):
        calibrate.measure_moduli(x, r, -0.1)
    with pytest.raises(ValueError, match="margin"):
        calibrate.measure_moduli(x, r, 0.2, margin=10.0)
    with pytest.raises(ValueError, match="window"):
        calibrate.measure_moduli(x, r, 0.2, margin=2.5 * r.max())   # into the prescribed layer
    with pytest.raises(ValueError, match="boundary_rotations"):
        calibrate.measure_moduli(x, r, 0.2, boundary_rotations="held")


# ------------------------------------------------------------ the table
def test_shipped_table_loads_and_covers_the_range():
    t = calibrate.load_table()
    kt = t["kt_kn"]
    assert kt[0] == 0.0 and kt[-1] == 1.0
    assert np.diff(kt).max() <= 0.05 + 1e-12
    assert np.all(np.diff(t["nu"]["mean"]) < 0)           # monotone: invertible
    assert np.all(np.diff(t["E_over_kn"]["mean"]) > 0)
    assert np.all(t["nu"]["std"] > 0) and np.all(t["E_over_kn"]["std"] > 0)
    md = t["metadata"]
    for key in ("date", "command", "n_discs", "seeds", "cv", "tolerance", "insitu_version"):
        assert key in md
    assert t["E_over_kn"]["per_seed"].shape == (len(md["seeds"]), len(kt))
    lo, hi = calibrate.reachable_nu()
    assert lo < 0.01 and 0.24 < hi < 0.27


def test_a_new_measurement_lies_within_the_table_spread():
    t = calibrate.load_table()
    md = t["metadata"]
    k = int(np.flatnonzero(np.isclose(t["kt_kn"], 0.2))[0])
    x, r, _ = calibrate.square_packing(md["n_discs"], cv=md["cv"], seed=11)
    m = calibrate.measure_moduli(x, r, 0.2)
    for key in ("E_over_kn", "nu"):
        mean, std = t[key]["mean"][k], t[key]["std"][k]
        assert abs(m[key] - mean) <= max(3 * std, 0.02 * abs(mean))
    # and a seed of the table reproduces its entry: to the last bit on one machine (packing and solve are
    # deterministic), to 1e-3 on another CPU, whose vector width rounds sums differently and whose rounding
    # the packing's iterations amplify (4e-5 measured on an AVX2 machine against a table made elsewhere)
    seed = md["seeds"][0]
    x, r, _ = calibrate.square_packing(md["n_discs"], cv=md["cv"], seed=seed)
    again = calibrate.measure_moduli(x, r, 0.2)
    x2, r2, _ = calibrate.square_packing(md["n_discs"], cv=md["cv"], seed=seed)
    assert np.array_equal(x2, x) and np.array_equal(r2, r)
    assert again["E_over_kn"] == pytest.approx(t["E_over_kn"]["per_seed"][0, k], rel=1e-3)
    assert again["nu"] == pytest.approx(t["nu"]["per_seed"][0, k], rel=1e-3)


def test_regenerate_writes_a_table_that_loads(tmp_path):
    calls = []
    path = tmp_path / "rel.json"
    calibrate.regenerate(path, kt_kn_values=(0.0, 0.5, 1.0), n_discs=300, seeds=(1, 2),
                         progress=lambda done, total: calls.append((done, total)))
    assert calls == [(i, 6) for i in range(1, 7)]
    t = calibrate.load_table(path)
    np.testing.assert_array_equal(t["kt_kn"], [0.0, 0.5, 1.0])
    assert t["metadata"]["seeds"] == [1, 2] and t["metadata"]["n_discs"] == 300
    assert json.loads(path.read_text())["schema"] == calibrate.SCHEMA
    with pytest.raises(ValueError, match="kt_kn_values"):
        calibrate.relations((0.5, 0.2), n_discs=300, seeds=(1,))


# -------------------------------------------------------------- inversion
def test_first_guess_inverts_the_table():
    t = calibrate.load_table()
    kt, nu, e = t["kt_kn"], t["nu"]["mean"], t["E_over_kn"]["mean"]
    kn0 = 12.0e9
    for k in (0, 5, len(kt) - 1):                         # table points, ends included
        kn, ratio = calibrate.first_guess(kn0 * e[k], nu[k])
        assert ratio == pytest.approx(kt[k], abs=1e-9)
        assert kn == pytest.approx(kn0, rel=1e-9)
    # between points: round trip through the same (monotone) interpolants
    from scipy.interpolate import PchipInterpolator
    for ratio0 in (0.013, 0.24, 0.61):
        target_nu = float(PchipInterpolator(kt, nu)(ratio0))
        target_e = kn0 * float(PchipInterpolator(kt, e)(ratio0))
        kn, ratio = calibrate.first_guess(target_e, target_nu)
        assert ratio == pytest.approx(ratio0, abs=1e-9)
        assert kn == pytest.approx(kn0, rel=1e-9)
    # and between points the interpolant is close to the table's straight line
    kn, ratio = calibrate.first_guess(16.5e9, 0.19)
    assert 0.2 < ratio < 0.25 and 1.1e10 < kn < 1.4e10


@pytest.mark.parametrize("bad", [0.3, 0.26, -0.05])
def test_first_guess_refuses_nu_outside_the_reachable_band(bad):
    lo, hi = calibrate.reachable_nu()
    with pytest.raises(ValueError, match=r"nu: .*\[" + f"{lo:.4f}, {hi:.4f}"):
        calibrate.first_guess(16.5e9, bad)


def test_first_guess_refuses_a_non_monotone_table_and_bad_e():
    t = calibrate.load_table()
    broken = {**t, "nu": {**t["nu"], "mean": t["nu"]["mean"].copy()}}
    broken["nu"]["mean"][3] = broken["nu"]["mean"][2] + 0.01
    with pytest.raises(ValueError, match="table"):
        calibrate.first_guess(16.5e9, 0.2, table=broken)
    with pytest.raises(ValueError, match="E"):
        calibrate.first_guess(-1.0, 0.2)


def test_plot_relations_draws_the_table_and_the_references(tmp_path):
    """Fig. 9: both panels show the packings' curve (C0), the lattice (grey) and the paper's point (C3)."""
    from coupling.report import plots
    from _figures import assert_drawn
    path = tmp_path / "fig9.png"
    plots.relations(calibrate.load_table(), path)
    assert_drawn(path, (1080, 456), 2, ["C0", "C3", "0.5"])
