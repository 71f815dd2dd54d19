"""The stable time step: tight against the scheme's amplification matrix; refusal and detection."""
import numpy as np
import pytest

import dem
from dem.lattice import jittered_polydisperse
from dem.timestep import _scaled_matrices

LAW = dem.ContactLaw(1e10, 2e9)


def packing(n, seed=1):
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    a = dem.Assembly.from_discs(x, r, 2700.0)
    dem.bond(a, 0.2 * r.min())
    return a


def spectral_radius(k, c, h):
    """Amplification of v+ = v - h (K x + C v), x+ = x + h v+ (M-scaled), dense."""
    n = k.shape[0]
    eye = np.eye(n)
    amp = np.block([[eye - h * h * k, h * (eye - h * c)], [-h * k, eye - h * c]])
    return np.abs(np.linalg.eigvals(amp)).max()


@pytest.mark.parametrize("xi", [0.0, 0.3, 0.8])
def test_limit_is_tight_for_contact_damping(xi):
    a = packing(150)
    damping = dem.Damping(0.0, 0.0, xi, xi)
    dt = dem.stable_time_step(a, LAW, damping)
    k, c = (m.toarray() for m in _scaled_matrices(a, LAW, damping))
    # rigid-body modes give eigenvalue 1 (Jordan blocks: ~sqrt(eps) round-off)
    assert spectral_radius(k, c, 0.995 * dt) <= 1.0 + 1e-6
    assert spectral_radius(k, c, 1.01 * dt) > 1.0 + 1e-4


def test_limit_shrinks_with_damping_as_the_single_mode_formula():
    """Two discs: dt = (2/omega)(sqrt(1 + zeta^2) - zeta) with the normal mode's zeta = xi."""
    a = dem.Assembly.from_discs([[0, 0], [0.2, 0]], [0.1, 0.1], 2600.0)
    dem.bond(a, 1e-9)
    law = dem.ContactLaw(1e9, 1e8)            # the normal mode is the fastest
    m = a.mass[0] / 2
    w = np.sqrt(1e9 / m)
    for xi in (0.0, 0.5, 1.0):
        dt = dem.stable_time_step(a, law, dem.Damping(0, 0, xi, 0.0))
        assert dt == pytest.approx(2 / w * (np.sqrt(1 + xi**2) - xi), rel=1e-6)


def test_step_beyond_limit_is_refused():
    a = packing(400)
    s = dem.ExplicitSolver(a, LAW, dem.Damping())
    with pytest.raises(dem.TimeStepError, match="stable limit"):
        dem.ExplicitSolver(a, LAW, dem.Damping(), dt=1.2 * s.dt_stable)
    with pytest.raises(dem.TimeStepError):
        dem.ExplicitSolver(a, LAW, dem.Damping(), dt_safety=1.2)


@pytest.mark.parametrize("damping", [dem.Damping(0, 0, 0, 0), dem.Damping()])
def test_forced_unstable_step_raises_within_a_few_hundred_steps(damping):
    a = packing(1000)
    limit = dem.stable_time_step(a, LAW, damping)
    s = dem.ExplicitSolver(a, LAW, damping, dt=1.2 * limit, allow_unstable=True)
    a.v[:] = np.random.default_rng(0).normal(0, 1e-6, a.v.shape)
    with pytest.raises(dem.InstabilityError, match="dt_safety"):
        s.run(5000)
    assert s.steps <= 300


def test_stable_step_runs_quietly():
    a = packing(1000)
    s = dem.ExplicitSolver(a, LAW, dem.Damping(), dt_safety=0.95)
    a.v[:] = np.random.default_rng(0).normal(0, 1e-6, a.v.shape)
    ke0 = s.energies()[0]
    s.run(3000)
    assert s.energies()[0] + s.energies()[1] < ke0       # damped: energy only decays
