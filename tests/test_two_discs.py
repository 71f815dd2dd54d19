"""Two bonded discs: the analytic oscillator, energy conservation and contact damping."""
import numpy as np
import pytest

import dem

KN, KT = 1.0e9, 3.0e8
RHO = 2600.0


def pair(r1=0.1, r2=0.06, gap=0.0):
    """Two bonded discs along x, at rest; returns the assembly."""
    a = dem.Assembly.from_discs([[0.0, 0.0], [r1 + r2 + gap, 0.0]], [r1, r2], RHO)
    assert dem.bond(a, abs(gap) + 1e-9) == 1
    return a


def zero_crossing_period(t, s):
    """Mean period from the upward zero crossings of a signal (linear interpolation)."""
    s = s - s.mean()
    k = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    tc = t[k] - s[k] * (t[k + 1] - t[k]) / (s[k + 1] - s[k])
    return np.mean(np.diff(tc))


def run_tracked(solver, steps, what):
    solver.run(steps, monitor_every=1, track={"q": (what, [0])})
    h = solver.history.as_arrays()
    return h["time"], h["q"][:, 0]


def gap_of(solver):
    a = solver.a
    return np.array([np.linalg.norm(a.x[1] - a.x[0]) - a.r.sum() - a.g0[0]])


def test_normal_period_matches_analytic():
    a = pair()
    s = dem.ExplicitSolver(a, dem.ContactLaw(KN, KT), dem.Damping(0, 0, 0, 0), dt_safety=0.05)
    a.v[1] = [1e-4, 0.0]
    t, un = run_tracked(s, 4000, lambda sol: gap_of(sol))
    m1, m2 = a.mass
    expected = 2 * np.pi * np.sqrt(m1 * m2 / (m1 + m2) / KN)
    assert zero_crossing_period(t, un) == pytest.approx(expected, rel=5e-3)
    # and the leapfrog phase error is far below that bound at this step
    assert zero_crossing_period(t, un) == pytest.approx(expected, rel=2e-3)


def test_tangential_period_with_free_rotation():
    a = pair()
    s = dem.ExplicitSolver(a, dem.ContactLaw(KN, KT), dem.Damping(0, 0, 0, 0), dt_safety=0.05)
    a.v[1] = [0.0, 1e-6]
    t, ut = run_tracked(s, 4000, "ut")
    (m1, m2), (j1, j2), (r1, r2) = a.mass, a.inertia, a.r
    w2 = KT * (1 / m1 + 1 / m2 + r1**2 / j1 + r2**2 / j2)
    assert zero_crossing_period(t, ut) == pytest.approx(2 * np.pi / np.sqrt(w2), rel=5e-3)


def test_undamped_energy_drift():
    a = pair()
    s = dem.ExplicitSolver(a, dem.ContactLaw(KN, KT), dem.Damping(0, 0, 0, 0), dt_safety=0.3)
    a.v[1] = [1e-4, 3e-5]
    a.omega[0] = 2e-4
    s.run(10000, monitor_every=1)
    h = s.history.as_arrays()
    e = h["kinetic_energy"] + h["potential_energy"]
    # leapfrog energy oscillates within a step; drift = change of its mean over 1000 steps
    first, last = e[:1000].mean(), e[-1000:].mean()
    assert abs(last - first) / first <= 1e-4


def _released_overlap(xi, steps=3000):
    a = pair()
    s = dem.ExplicitSolver(a, dem.ContactLaw(KN, KT), dem.Damping(0, 0, xi, xi), dt_safety=0.02)
    a.x[1, 0] -= 1e-5                       # compress the bond, release at rest
    _, un = run_tracked(s, steps, lambda sol: gap_of(sol))
    return un


def test_critical_normal_damping_does_not_overshoot():
    un = _released_overlap(1.0)
    assert un[0] < 0
    assert un.max() <= 1e-6 * abs(un[0])     # never crosses to tension
    assert abs(un[-1]) < 1e-3 * abs(un[0])   # and has decayed
    assert _released_overlap(0.7).max() > 1e-3 * abs(un[0])   # under-damped does overshoot


def test_tangential_damping_against_analytic_response():
    xi = 0.3
    a = pair()
    law = dem.ContactLaw(KN, KT)
    s = dem.ExplicitSolver(a, law, dem.Damping(0, 0, 0.0, xi), dt_safety=0.005)
    v0 = 1e-6
    a.v[1] = [0.0, v0]
    t, ut = run_tracked(s, 12000, "ut")
    (m1, m2), (j1, j2), (r1, r2) = a.mass, a.inertia, a.r
    inv_m = 1 / m1 + 1 / m2 + r1**2 / j1 + r2**2 / j2
    ct = xi * 2 * np.sqrt(KT * m1 * m2 / (m1 + m2))
    w0 = np.sqrt(KT * inv_m)
    zeta = ct * inv_m / (2 * w0)          # the mode's own ratio: xi sqrt(m_ij inv_m) > xi
    assert zeta > xi
    wd = w0 * np.sqrt(1 - zeta**2) if zeta < 1 else None
    # u(t) = v0/wd exp(-zeta w0 t) sin(wd t); after a step ut belongs to the previous position
    tt = t - s.dt
    exact = v0 / wd * np.exp(-zeta * w0 * tt) * np.sin(wd * tt)
    assert np.max(np.abs(ut - exact)) <= 0.01 * np.max(np.abs(exact))
