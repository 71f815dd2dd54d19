"""A regular hexagonal lattice under a homogeneous strain: micro and RVE stress vs the analytic lattice."""
import numpy as np
import pytest

import dem
from dem import stress
from dem.lattice import hexagonal_lattice

R = 0.05
KN, KT = 2.0e9, 5.0e8
EPS = np.array([[-4e-4, 1.5e-4], [1.5e-4, -1e-4]])      # symmetric strain


def strained_lattice(eps, nx=30, ny=34):
    x0 = hexagonal_lattice(nx, ny, R)
    a = dem.Assembly.from_discs(x0, np.full(len(x0), R), 2600.0)
    dem.bond(a, 1e-6 * R)
    s = dem.ExplicitSolver(a, dem.ContactLaw(KN, KT), dem.Damping(0, 0, 0, 0), dt_safety=0.5)
    # one kinematic step of the affine motion x -> (I + eps) x, rotations held
    a.prescribe_velocity(np.arange(a.n), (x0 @ eps.T) / s.dt, rotation=True)
    s.run(1)
    return a, s, x0


def analytic_lattice_stress(eps):
    """(1/A') sum over the cell's 3 bonds of l' (x) F, the bond kinematics in closed form."""
    f = np.eye(2) + eps
    sig = np.zeros((2, 2))
    for ang in (0.0, np.pi / 3, 2 * np.pi / 3):
        l0 = 2 * R * np.array([np.cos(ang), np.sin(ang)])
        l1 = f @ l0
        n = l1 / np.linalg.norm(l1)
        t = np.array([-n[1], n[0]])
        un = np.linalg.norm(l1) - 2 * R
        ut = t @ (l1 - l0)               # one increment, in the current contact plane
        sig += np.outer(l1, KN * un * n + KT * ut * t)
    cell = 2 * np.sqrt(3) * R**2 * np.linalg.det(f)
    return sig / cell, cell


def interior(a, x0, layers=2.5):
    lo, hi = x0.min(axis=0), x0.max(axis=0)
    m = 2 * R * layers
    return np.all((x0 > lo + m) & (x0 < hi - m), axis=1)


def test_interior_micro_stress_equals_lattice_stress():
    a, s, x0 = strained_lattice(EPS)
    sig = s.micro_stress(corrected=False)
    lat, cell = analytic_lattice_stress(EPS)
    inner = interior(a, x0)
    assert inner.sum() > 500
    expected = lat * cell / (np.pi * R**2)
    err = np.abs(sig[inner] - expected).max() / np.linalg.norm(expected)
    assert err <= 1e-9
    # symmetric: torque-free interior discs
    assert np.abs(sig[inner, 0, 1] - sig[inner, 1, 0]).max() <= 1e-9 * np.linalg.norm(expected)


def test_lattice_moduli_closed_form():
    """Linear lattice elasticity: lambda = sqrt(3)/4 (kn - kt), mu = sqrt(3)/4 (kn + kt)."""
    lam = np.sqrt(3) / 4 * (KN - KT)
    mu = np.sqrt(3) / 4 * (KN + KT)
    lin = lam * np.trace(EPS) * np.eye(2) + 2 * mu * EPS
    lat, _ = analytic_lattice_stress(EPS)
    # geometric non-linearity is of the order of the strain
    assert np.abs(lat - lin).max() <= 5 * np.abs(EPS).max() * np.linalg.norm(lin)
    a, s, x0 = strained_lattice(EPS)
    sig = s.micro_stress(corrected=False)[interior(a, x0)]
    lattice_from_micro = sig.mean(axis=0) * np.pi * R**2 / (2 * np.sqrt(3) * R**2)
    assert np.abs(lattice_from_micro - lin).max() <= 5 * np.abs(EPS).max() * np.linalg.norm(lin)


@pytest.mark.parametrize("factor", [4.0, 5.0, 6.0])
def test_rve_average_of_lattice(factor):
    a, s, x0 = strained_lattice(EPS, nx=40, ny=46)
    sig = s.micro_stress(corrected=False)
    lo, hi = a.x.min(axis=0) - R, a.x.max(axis=0) + R
    loops = [np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])]
    r_rve = factor * R
    inner = interior(a, x0, layers=factor + 3)
    avg = stress.rve_average(a.x, a.r, sig, loops, r_rve, points=a.x[inner])
    lat, _ = analytic_lattice_stress(EPS)
    # exactly the lattice stress times the local solid fraction over the lattice's
    frac = stress.rve_solid_fraction(a.x, a.r, loops, r_rve, points=a.x[inner])
    phi = np.pi / (2 * np.sqrt(3)) / np.linalg.det(np.eye(2) + EPS)
    np.testing.assert_allclose(avg, lat[None] * (frac / phi)[:, None, None],
                               rtol=0, atol=1e-9 * np.linalg.norm(lat))
    # so it agrees within the lattice's area-fraction fluctuation ...
    fluctuation = np.abs(frac / phi - 1).max()
    assert np.abs(avg - lat).max() <= fluctuation * np.abs(lat).max() * (1 + 1e-9)
    # ... which is <= 1 %, but for r_RVE = 4r: a shell of neighbour centres lies on its rim (1.2 %)
    assert fluctuation <= (0.013 if factor == 4.0 else 0.01)


def test_run_after_rebonding_uses_the_new_pairs():
    """Replacing the pairs between runs rebuilds the kernels' lists (no stale indices)."""
    a, s, x0 = strained_lattice(EPS, nx=10, ny=10)
    dem.bond(a, 1e-6 * R)           # new pair arrays, re-referenced at the current positions
    a.release()
    s.run(5)
    assert len(s.fpair) == a.n_pairs
    assert np.all(np.isfinite(a.x))
