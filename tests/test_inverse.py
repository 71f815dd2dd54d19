"""Inverse displacement: strain from stress, displacement from strain, the map back."""
import numpy as np
import pytest

from coupling.physics.calibration import Relations, next_parameters
from coupling.physics.inverse import AffineMap, FieldMap, free_loops
from fem.elasticity import strain_from_stress

E, NU = 16.5e9, 0.19
SQUARE = [np.array([[-10.0, -30.0], [10.0, -30.0], [10.0, -10.0], [-10.0, -10.0]])]
RING = SQUARE + [np.array([[-3.0, -23.0], [3.0, -23.0], [3.0, -17.0], [-3.0, -17.0]])]


def test_affine_map_is_the_papers_and_inverts_exactly():
    s = np.array([-1.33e6, -6.0e6, 0.7e6])
    m = AffineMap(s, E, NU, x0=[1.0, -2.0])
    exx, eyy, exy = strain_from_stress(s, E, NU)
    assert np.isclose(exx, ((1 - NU**2) * s[0] - NU * (1 + NU) * s[1]) / E)
    assert np.isclose(exy, (1 + NU) * s[2] / E)
    x = np.random.default_rng(0).uniform(-3, 3, (50, 2))
    assert np.allclose(m.u(x), (x - [1.0, -2.0]) @ np.array([[exx, exy], [exy, eyy]]).T)
    assert np.allclose(m.to_current(m.to_free(x)), x, atol=1e-14)
    assert np.allclose(m.u(np.array([[1.0, -2.0]])), 0.0)


def _geostatic(x, k0=0.5, rho_g=2600.0 * 9.81):
    syy = -rho_g * (0.0 - x[:, 1])
    return np.column_stack([k0 * syy, syy, np.zeros(len(x))])


def test_geostatic_field_is_integrated_exactly():
    """Linear in depth, so compatible: sym grad u = eps to rounding, u(x0) = 0, zero mean rotation."""
    fm = FieldMap(_geostatic, RING, E, NU, x0=[0.0, -12.0], size=1.5)
    assert fm.incompatibility < 1e-10
    assert np.allclose(fm.u(np.array([[0.0, -12.0]])), 0.0, atol=1e-12)
    rng = np.random.default_rng(1)
    p = rng.uniform([-9.5, -29.5], [9.5, -10.5], (30, 2))
    p = p[(np.abs(p[:, 0]) > 3.2) | (np.abs(p[:, 1] + 20) > 3.2)]
    h = 1e-3
    gx = (fm.u(p + [h, 0]) - fm.u(p - [h, 0])) / (2 * h)
    gy = (fm.u(p + [0, h]) - fm.u(p - [0, h])) / (2 * h)
    eps = strain_from_stress(_geostatic(p), E, NU)
    scale = np.abs(eps).max()
    assert np.abs(gx[:, 0] - eps[:, 0]).max() < 1e-6 * scale
    assert np.abs(gy[:, 1] - eps[:, 1]).max() < 1e-6 * scale
    assert np.abs(0.5 * (gx[:, 1] + gy[:, 0]) - eps[:, 2]).max() < 1e-6 * scale
    assert np.allclose(fm.to_current(fm.to_free(p)), p, atol=1e-12)


def test_uniform_field_through_the_field_map_equals_the_affine_map():
    s = np.array([-2.0e6, -3.0e6, 0.5e6])
    fm = FieldMap(lambda x: np.tile(s, (len(x), 1)), SQUARE, E, NU, x0=[0.0, 0.0], size=2.0)
    am = AffineMap(s, E, NU, x0=[0.0, 0.0])               # x0 outside the zone: the affine part there
    x = np.random.default_rng(2).uniform([-9, -29], [9, -11], (40, 2))
    assert np.allclose(fm.u(x), am.u(x), atol=1e-12 * np.abs(am.u(x)).max() + 1e-16)


def test_incompatible_strain_is_reported():
    """eps_xx = c y^2 alone violates compatibility (d2 exx / dy2 != 0): the misfit is reported."""
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = E / (2 * (1 + NU))

    def stress(x):                                    # the stress of that strain
        exx = 1e-4 * ((x[:, 1] + 20.0) / 10.0) ** 2
        return np.column_stack([(lam + 2 * mu) * exx, lam * exx, np.zeros(len(x))])

    fm = FieldMap(stress, SQUARE, E, NU, x0=[0.0, -20.0], size=1.0)
    assert 0.05 < fm.incompatibility < 1.0


def test_free_loops_of_an_affine_map_keep_vertices():
    m = AffineMap([-1e6, -2e6, 0.0], E, NU, [0.0, 0.0])
    out = free_loops(m, RING, spacing=0.5)
    assert [len(o) for o in out] == [4, 4]
    assert np.allclose(out[0], m.to_free(RING[0]))


# ------------------------------------------------------------------ calibration update
def _table():
    r = np.linspace(0.0, 1.0, 21)
    nu = 0.33 - 0.25 * r                              # a decreasing nu(kt/kn), like the packings'
    return Relations(r, 0.6 + 1.8 * r, nu)


def _medium(kn, kt_kn, target, rel, bias_nu=0.012, bias_e=0.97):
    """A 'DEM' that is an elastic medium whose constants differ from the table's by a bias."""
    nu = np.interp(kt_kn, rel.kt_kn, rel.nu) + bias_nu
    e = bias_e * kn * np.interp(kt_kn, rel.kt_kn, rel.e_over_kn)
    eps = strain_from_stress(target, E, NU)
    lam = e * nu / ((1 + nu) * (1 - 2 * nu))
    mu = e / (2 * (1 + nu))
    tr = eps[0] + eps[1]
    return np.array([lam * tr + 2 * mu * eps[0], lam * tr + 2 * mu * eps[1], 2 * mu * eps[2]])


@pytest.mark.parametrize("target", [np.array([-1.33e6, -6.0e6, 0.0]), np.array([-1.75e6, -2.75e6, 0.8e6])])
def test_calibration_update_converges_in_few_runs(target):
    rel = _table()
    kn, kt_kn, hist = 10e9, 0.5, []
    errs = []
    for _ in range(5):
        a = _medium(kn, kt_kn, target, rel)
        errs.append(np.linalg.norm(a - target) / np.linalg.norm(target))
        if errs[-1] < 1e-4:
            break
        kn, kt_kn = next_parameters(kn, kt_kn, a, target, rel, hist)
    assert errs[-1] < 1e-4 and len(errs) <= 4, errs


def test_calibration_of_an_isotropic_target_scales_kn_only():
    rel = _table()
    t = np.array([-3e6, -3e6, 0.0])
    a = _medium(10e9, 0.3, t, rel)
    kn, kt_kn = next_parameters(10e9, 0.3, a, t, rel, [])
    assert kt_kn == 0.3
    assert np.allclose(_medium(kn, kt_kn, t, rel), t, rtol=1e-12)
