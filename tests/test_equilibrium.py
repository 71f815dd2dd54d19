"""Static equilibrium after relaxation; reactions balance the applied loads."""
import numpy as np

import dem
from dem.lattice import jittered_polydisperse


def test_relaxed_column_is_in_equilibrium_and_reactions_balance_loads():
    x, r = jittered_polydisperse(600, 0.01, spread=0.1, seed=4)
    a = dem.Assembly.from_discs(x, r, 2700.0, gravity=(0.0, -9.81))
    dem.bond(a, 0.2 * r.min())
    assert dem.coordination_number(a) > 5.0          # one connected bonded block
    bottom = a.x[:, 1] < a.x[:, 1].min() + 0.5 * r.mean()
    top = a.x[:, 1] > a.x[:, 1].max() - 0.5 * r.mean()
    a.fix(bottom)
    a.apply_force(top, (3.0e3, -2.0e4))
    s = dem.ExplicitSolver(a, dem.ContactLaw(1e9, 3e8), dem.Damping(0.7, 0.7, 0.5, 0.5))
    reached = s.run(200000, monitor_every=100, until_ratio=1e-8)
    assert reached
    free = ~a.kinematic
    _, _, _, f = s.contact_forces()
    fscale = np.mean(np.hypot(f[:, 0], f[:, 1]))
    assert np.abs(a.force[free]).max() <= 1e-5 * fscale
    assert np.abs(a.torque[free] / a.r[free]).max() <= 1e-5 * fscale
    applied = a.f_ext.sum(axis=0) + a.mass.sum() * a.gravity
    np.testing.assert_allclose(a.reaction[bottom].sum(axis=0), -applied,
                               rtol=0, atol=1e-6 * np.linalg.norm(applied))
    # the load went through the bonds: reactions are far from zero and vertical mostly
    assert a.reaction[bottom].sum(axis=0)[1] > 0
