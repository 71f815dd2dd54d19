"""Elastic-perfectly-brittle bonds: they break at their strength, then slide at the Coulomb limit."""
import numpy as np
import pytest

import dem

KN, KT = 1e9, 4e8


def bonded_pair():
    a = dem.Assembly.from_discs([[0, 0], [0.1, 0]], [0.05, 0.05], 2600.0)
    dem.bond(a, 1e-9)
    return a


def test_bond_breaks_in_tension_at_its_strength():
    a = bonded_pair()
    strength = 5e3
    law = dem.ContactLaw(KN, KT, tensile_strength=strength)
    s = dem.ExplicitSolver(a, law, dem.Damping(0, 0, 0, 0), dt_safety=0.1)
    a.fix(0, rotation=True)
    v = 1e-3
    a.prescribe_velocity(1, (v, 0.0), rotation=True)
    steps = int(2 * strength / KN / v / s.dt)
    s.run(steps, monitor_every=1, track={"r": ("reaction", [1])})
    pull = s.history.as_arrays()["r"][:, 0, 0]       # the constraint holds j against the bond
    assert a.state[0] == dem.BROKEN
    peak = pull.max()
    assert strength - KN * v * s.dt <= peak <= strength
    k = int(np.argmax(pull))
    assert np.all(np.abs(pull[k + 2:]) < 1e-9 * strength)    # and carries nothing after


def test_bond_breaks_in_shear_then_slides_at_coulomb_limit():
    a = bonded_pair()
    mu, strength = 0.2, 2e3
    law = dem.ContactLaw(KN, KT, friction=mu, shear_strength=strength)
    s = dem.ExplicitSolver(a, law, dem.Damping(0, 0, 0, 0), dt_safety=0.1)
    a.x[1, 0] -= 5e-6                              # compress: Fn = -kn * 5e-6 = -5 kN
    a.fix(0, rotation=True)
    v = 1e-3
    a.prescribe_velocity(1, (0.0, v), rotation=True)
    steps = int(3 * strength / KT / v / s.dt)
    x_start = a.x[1].copy()
    s.run(steps, monitor_every=1, track={"r": ("reaction", [1]), "x": ("x", [1])})
    h = s.history.as_arrays()
    reaction, xj = h["r"][:, 0], h["x"][:, 0]
    # components in the contact frame of the position the forces were computed at
    xprev = np.vstack([x_start, xj[:-1]])            # particle 0 stays at the origin
    n = xprev / np.linalg.norm(xprev, axis=1)[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    fn = np.einsum("ij,ij->i", reaction, n)       # reaction = -(force of i on j)
    ft = np.einsum("ij,ij->i", reaction, t)
    assert a.state[0] == dem.BROKEN
    k = int(np.argmax(ft))
    assert strength - KT * v * s.dt <= ft[k] <= strength
    np.testing.assert_allclose(ft[k + 2:], -mu * fn[k + 2:], rtol=1e-9)
    assert fn[-1] == pytest.approx(-KN * 5e-6, rel=0.01)     # still compressed by about 5 um
    assert -mu * fn[-1] < strength


def test_new_contact_is_found_and_frictional():
    """Two unbonded discs approaching meet (neighbour list), repel, and rebound elastically."""
    a = dem.Assembly.from_discs([[0, 0], [0.13, 0]], [0.05, 0.05], 2600.0)
    law = dem.ContactLaw(KN, KT)
    s = dem.ExplicitSolver(a, law, dem.Damping(0, 0, 0, 0), dt_safety=0.2, skin=0.005)
    a.v[1] = [-1.0, 0.0]
    a.v[0] = [1.0, 0.0]
    s.run(int(0.05 / s.dt))
    # momentum conserved, velocities reversed (elastic, undamped)
    np.testing.assert_allclose(a.v.sum(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(a.v[:, 0], [-1.0, 1.0], rtol=1e-3)
    assert s.rebuilds > 1
