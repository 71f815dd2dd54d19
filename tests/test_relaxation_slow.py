"""A long physics run: boundary-driven compression of a polydisperse packing, then relaxation."""
import numpy as np
import pytest

import dem
from dem.lattice import jittered_polydisperse


@pytest.mark.slow
def test_boundary_compression_relaxes_to_the_virial_of_the_reactions():
    x, r = jittered_polydisperse(5000, 0.01, seed=7)
    a = dem.Assembly.from_discs(x, r, 2700.0)
    dem.bond(a, 0.2 * r.min())
    law = dem.ContactLaw(1e9, 2.4e8)
    s = dem.ExplicitSolver(a, law, dem.Damping(0.4, 0.4, 0.8, 0.8))
    lo, hi = a.x.min(axis=0), a.x.max(axis=0)
    boundary = np.any((a.x < lo + 1.5 * r.max()) | (a.x > hi - 1.5 * r.max()), axis=1)
    centre = 0.5 * (lo + hi)
    eps = np.array([[-2e-4, 0.0], [0.0, -9e-4]])
    loading = 2000
    a.prescribe_velocity(boundary, (a.x[boundary] - centre) @ eps.T / (loading * s.dt))
    s.run(loading)
    a.prescribe_velocity(boundary, (0.0, 0.0))          # hold the boundary, relax the interior
    assert s.run(100000, until_ratio=1e-7)
    # equilibrium of the interior
    pi, pj, cp, f = s.contact_forces()
    fscale = np.mean(np.hypot(f[:, 0], f[:, 1]))
    assert np.abs(a.force[~boundary]).max() <= 1e-4 * fscale
    # virial theorem: sum_p V_p sigma_p (contact forces only) = sum_b x_b (x) R_b
    sig = s.micro_stress(corrected=False)
    total = np.einsum("p,pij->ij", np.pi * a.r ** 2, sig)
    virial = np.einsum("pi,pj->ij", a.x[boundary] - centre, a.reaction[boundary])
    np.testing.assert_allclose(total, virial, rtol=0, atol=1e-5 * np.abs(virial).max())
    # compressed more in y than in x, and the tensor is symmetric overall
    assert virial[1, 1] < virial[0, 0] < 0
    assert abs(total[0, 1] - total[1, 0]) <= 1e-5 * np.abs(total).max()
