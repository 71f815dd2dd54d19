"""The static equilibrium of a network whose boundary follows master nodes (dem.static.coupled):
an analytic pair of springs in series, the explicit coupled solver's own rest state, and equilibrium
kept when there is nothing to do."""
import numpy as np
import pytest

import dem
from dem.static import CoupledStaticSystem
from dem.masters import Masters

from test_masters import LAW, left_edge_masters, packing


def test_a_bond_in_series_with_a_master_spring_stretches_as_two_springs():
    """Disc 0 held, disc 1 the slave of a master with S = s I and a constant force F along the bond:
    the master moves F / (s + kn) (the bond's normal spring kn per unit thickness in series with s)."""
    a = dem.Assembly.from_discs([[0.0, 0.0], [0.2, 0.0]], [0.1, 0.1], 2600.0)
    dem.bond(a, 1e-6)
    a.fix(np.array([True, False]))
    s, force = 3e9, 2e5
    mm = Masters([1], [[0]], [[1.0]], s * np.eye(2), [[force, 0.0]], [1.0])
    system = CoupledStaticSystem(a, LAW, mm)
    steps, ratio = system.relax(1e-12)
    expected = force / (s + LAW.kn)
    assert mm.u[0, 0] == pytest.approx(expected, rel=1e-6) and abs(mm.u[0, 1]) < 1e-12 * expected
    assert a.x[1, 0] - 0.2 == pytest.approx(expected, rel=1e-6)
    assert ratio < 1e-12 and 1 <= steps <= 3


def test_the_static_state_is_the_explicit_coupled_solvers_rest_state():
    """A bonded packing, its right edge held, its left edge the slaves of two masters with a dense SPD
    stiffness and a constant force, from a pre-stressed state: Newton steps on the factorised network and the damped explicit
    solver (central differences with the masters' kernel) end in the same state."""
    base = packing(400)
    base.x += np.random.default_rng(2).normal(0, 1e-6, base.x.shape)   # pre-stressed bonds, as an installed state
    base.kinematic[base.x[:, 0] > base.x[:, 0].max() - 1.5 * base.r.max()] = True
    base.v_prescribed[:] = 0.0
    results = []
    for method in ("static", "explicit"):
        a = base.copy()
        mm = left_edge_masters(a, seed=4)
        mm.force0[:] = [[2e5, -1e5], [1.5e5, 0.5e5]]
        if method == "static":
            steps, ratio = CoupledStaticSystem(a, LAW, mm).relax(1e-9)
            assert ratio < 1e-9 and steps <= 4
        else:
            solver = dem.ExplicitSolver(a, LAW, dem.Damping(0.7, 0.7, 0.0, 0.0), masters=mm)
            assert solver.run(400000, monitor_every=200, until_ratio=1e-9)
        results.append((a.x.copy(), a.theta.copy(), mm.u.copy()))
    (xs, ts, us), (xe, te, ue) = results
    moved = np.abs(xe - base.x).max()
    assert moved > 1e-6
    assert np.abs(xs - xe).max() <= 1e-4 * moved                          # measured 9e-6
    np.testing.assert_allclose(us, ue, rtol=1e-4, atol=1e-4 * np.abs(ue).max())


def test_a_network_in_balance_is_left_where_it_is():
    a = packing(200)
    a.kinematic[a.x[:, 0] > a.x[:, 0].max() - 1.5 * a.r.max()] = True
    mm = left_edge_masters(a)
    x0 = a.x.copy()
    steps, ratio = CoupledStaticSystem(a, LAW, mm).relax(1e-8)
    assert steps == 0 and ratio == 0.0 and np.array_equal(a.x, x0)


def test_a_disc_hanging_by_one_bond_gets_its_rotation_held_and_the_bond_carries_its_load():
    """Disc 1 bonded to the held disc 0 only, loaded across the bond: free to turn, it would roll about the
    bond (the shear spring's moment has nothing to balance it), a mechanism the step refuses; with its
    rotation fixed the bond holds it: it moves F_n / kn along the bond and F_t / kt across it."""
    a = dem.Assembly.from_discs([[0.0, 0.0], [0.2, 0.0]], [0.1, 0.1], 2600.0)
    dem.bond(a, 1e-6)
    a.fix(np.array([True, False]))
    fn, ft = 2e2, -1e2
    a.f_ext[1] = [fn, ft]
    system = CoupledStaticSystem(a, LAW)
    with pytest.raises(np.linalg.LinAlgError, match="mechanism"):
        system.step()
    assert np.array_equal(a.x[1], [0.2, 0.0])                            # a refused step moves nothing
    steps, ratio = system.relax(1e-8)          # the floor: kn times the rounding of x (5.6e-10)
    assert ratio < 1e-8 and 1 <= steps <= 3
    # disc 0's rotation turns with the mode too; it is no free particle
    assert system.turn_held.tolist() == [True, True] and not system.held.any() and system.n_held == 1
    assert a.x[1, 0] - 0.2 == pytest.approx(fn / LAW.kn, rel=1e-4)
    assert a.x[1, 1] == pytest.approx(ft / LAW.kt, rel=1e-4)
    assert a.theta[1] == 0.0


def test_a_large_load_that_the_network_carries_is_refused_not_held():
    """A step beyond the small-strain limit that solves the linear equations is a large load, not a
    mechanism: nothing is held and the state stays where it was."""
    a = dem.Assembly.from_discs([[0.0, 0.0], [0.2, 0.0]], [0.1, 0.1], 2600.0)
    dem.bond(a, 1e-6)
    a.fix(np.array([True, False]))
    a.rot_fixed[:] = True
    a.f_ext[1] = [0.5 * 0.1 * LAW.kn, 0.0]                # half the radius along the bond
    system = CoupledStaticSystem(a, LAW)
    assert not system.hold_mechanism()
    steps, ratio = system.relax(1e-8)
    assert steps == 0 and ratio > 0.1 and system.n_held == 0 and np.array_equal(a.x[1], [0.2, 0.0])
