"""Bad input gets a clear ValueError naming the argument, before any step runs."""
import numpy as np
import pytest

import dem

LAW = dem.ContactLaw(1e9, 3e8)


def two():
    a = dem.Assembly.from_discs([[0, 0], [0.2, 0]], [0.1, 0.1], 2600.0)
    dem.bond(a, 1e-6)
    return a


def test_negative_radius():
    with pytest.raises(ValueError, match=r"^r: .*particle 1"):
        dem.Assembly.from_discs([[0, 0], [1, 0]], [0.1, -0.1], 2600.0)


def test_nan_position():
    with pytest.raises(ValueError, match=r"^x: non-finite"):
        dem.Assembly.from_discs([[0, 0], [np.nan, 0]], [0.1, 0.1], 2600.0)


def test_zero_density_and_zero_mass():
    with pytest.raises(ValueError, match=r"^density"):
        dem.Assembly.from_discs([[0, 0], [1, 0]], [0.1, 0.1], 0.0)
    a = two()
    a.mass[0] = 0.0
    with pytest.raises(ValueError, match=r"^mass: .*particle 0"):
        dem.ExplicitSolver(a, LAW)


def test_mismatched_sizes():
    with pytest.raises(ValueError, match=r"^r: expected 2 radii"):
        dem.Assembly.from_discs([[0, 0], [1, 0]], [0.1, 0.1, 0.1], 2600.0)
    a = two()
    a.v = np.zeros((3, 2))
    with pytest.raises(ValueError, match=r"^v: expected shape"):
        dem.ExplicitSolver(a, LAW)


def test_unknown_particle_in_boundary_condition():
    a = two()
    with pytest.raises(ValueError, match=r"^ids: unknown particle index 5"):
        a.fix([0, 5])
    with pytest.raises(ValueError, match=r"^ids: unknown particle index -1"):
        a.prescribe_velocity([-1], (0.0, 1.0))
    with pytest.raises(ValueError, match=r"^velocity"):
        a.prescribe_velocity([0, 1], np.zeros((3, 2)))


def test_bad_parameters():
    with pytest.raises(ValueError, match=r"^kn"):
        dem.ContactLaw(-1.0, 0.0)
    with pytest.raises(ValueError, match=r"^alpha_t"):
        dem.Damping(alpha_t=1.5)
    with pytest.raises(ValueError, match=r"^tolerance"):
        dem.bond(two(), -1.0)
    with pytest.raises(ValueError, match=r"^dt"):
        dem.ExplicitSolver(two(), LAW, dt=-1.0)
    with pytest.raises(ValueError, match=r"^steps"):
        dem.ExplicitSolver(two(), LAW).run(-3)
