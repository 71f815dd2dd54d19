"""Master nodes (dem.masters): the kernel against its numpy twin, an analytic oscillator, equilibrium
kept, and the coupled stable time step (tight, refused beyond, detected when forced)."""
import numpy as np
import pytest

import dem
from dem.lattice import jittered_polydisperse
from dem.masters import Masters, master_step, master_step_reference
from dem.solver import pair_forces_at
from dem.timestep import _scaled_matrices

LAW = dem.ContactLaw(1e10, 2e9)


def packing(n, seed=1):
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    a = dem.Assembly.from_discs(x, r, 2700.0)
    dem.bond(a, 0.2 * r.min())
    return a


def left_edge_masters(a, stiffness_scale=1.0, seed=0):
    """The discs of the left edge as slaves of two masters (linear weights along y), with an SPD stiffness."""
    left = np.flatnonzero(a.x[:, 0] < a.x[:, 0].min() + 1.5 * a.r.max())
    y = a.x[left, 1]
    t = (y - y.min()) / np.ptp(y)
    weights = np.column_stack([1.0 - t, t])
    nodes = np.tile([0, 1], (len(left), 1))
    g = np.random.default_rng(seed).standard_normal((4, 4))
    s = stiffness_scale * LAW.kn * (g @ g.T / 4.0 + np.eye(4))
    mass = np.array([a.mass[left] @ (1 - t), a.mass[left] @ t])
    return Masters(left, nodes, weights, s, np.zeros((2, 2)), mass)


def test_the_master_kernel_matches_its_numpy_reference():
    rng = np.random.default_rng(3)
    n, npairs, k, m = 12, 20, 3, 5
    pi = rng.integers(0, n, npairs)
    pj = (pi + rng.integers(1, n, npairs)) % n
    order = np.lexsort((pj, pi))
    pi, pj = pi[order], pj[order]
    fpair = rng.standard_normal((npairs, 4))
    # the per-particle CSR of pairs: entry 2q for particle pi[q], 2q+1 for pj[q]
    owners = np.concatenate([pi, pj])
    ent_all = np.concatenate([2 * np.arange(npairs), 2 * np.arange(npairs) + 1])
    order = np.argsort(owners, kind="stable")
    ent = ent_all[order].astype(np.int64)
    ptr = np.concatenate([[0], np.cumsum(np.bincount(owners, minlength=n))]).astype(np.int64)
    slaves = rng.choice(n, m, replace=False)
    nodes = rng.integers(0, k, (m, 2))
    w = rng.random((m, 2))
    w /= w.sum(axis=1, keepdims=True)
    g = rng.standard_normal((2 * k, 2 * k))
    fixed = np.zeros((k, 2), bool)
    fixed[1, 0] = True

    def make():
        r = np.random.default_rng(5)
        return Masters(slaves, nodes, w, g @ g.T, r.standard_normal((k, 2)), r.random(k) + 0.5, fixed,
                       r.standard_normal((k, 2)), r.standard_normal((k, 2)))

    ref, fast = make(), make()
    pmass = np.random.default_rng(6).random(n) + 1.0
    f_ext = np.random.default_rng(7).standard_normal((n, 2))
    v_ref, v_fast = np.zeros((n, 2)), np.zeros((n, 2))
    master_step_reference(ref, fpair, pi, pj, pmass, (0.3, -9.81), f_ext, 0.4, 1e-3, v_ref)
    master_step(fast.slaves, fast.nodes, fast.weights, fast.stiffness, fast.force0, fast.mass, fast.fixed, fast.u,
                fast.v, fast.force, fpair, ptr, ent, pmass, 0.3, -9.81, f_ext, True, 0.4, 1e-3, v_fast)
    for name in ("u", "v", "force"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v_fast, v_ref, rtol=1e-12, atol=1e-12)
    assert fast.v[1, 0] == 0.0 and np.all(v_fast[np.setdiff1d(np.arange(n), slaves)] == 0.0)


def test_a_slave_on_a_spring_master_oscillates_at_the_analytic_frequency():
    """One disc, the slave of one master held by a spring s: x(t) = x0 cos(w t), w = sqrt(s / m)."""
    a = dem.Assembly.from_discs([[0.0, 0.0]], [0.1], 2600.0)
    m = float(a.mass[0])
    s = 1e8
    mm = Masters([0], [[0]], [[1.0]], np.diag([s, 4.0 * s]), np.zeros((1, 2)), [m], u=[[1e-3, 0.0]])
    solver = dem.ExplicitSolver(a, LAW, dem.Damping(0.0, 0.0, 0.0, 0.0), dt_safety=0.05, masters=mm)
    # the limit of the stiffer (y) mode: 2 / sqrt(4 s / m)
    assert solver.dt_stable == pytest.approx(2.0 / np.sqrt(4.0 * s / m), rel=1e-9)
    w = np.sqrt(s / m)
    period = 2 * np.pi / w
    steps = int(round(period / solver.dt))
    xs = []
    for _ in range(steps):
        solver.run(1, monitor_every=10**9)
        xs.append(mm.u[0, 0])
    t = solver.dt * np.arange(1, steps + 1)
    # central differences from v(0) = 0 taken as the velocity half a step before: the phase leads by dt/2
    np.testing.assert_allclose(xs, 1e-3 * np.cos(w * (t + 0.5 * solver.dt)), atol=1e-3 * w * solver.dt)
    # the slave follows the master's motion (from where it stood)
    np.testing.assert_allclose(a.x[0], mm.u[0] - [1e-3, 0.0], atol=1e-15)


def test_masters_in_balance_leave_a_bonded_packing_at_rest():
    """force0 equal to the slaves' share of the network's forces: a state at rest stays at rest."""
    a = packing(300)
    rng = np.random.default_rng(2)
    a.x += rng.normal(0, 1e-5, a.x.shape)          # pre-stressed bonds
    mm = left_edge_masters(a)
    right = a.x[:, 0] > a.x[:, 0].max() - 1.5 * a.r.max()
    a.kinematic[right] = True
    pi, pj, _, fp = pair_forces_at(a, LAW)
    res = np.zeros((a.n, 2))
    np.add.at(res, pi, fp[:, :2])
    np.add.at(res, pj, -fp[:, :2])
    mm.force0[:] = -mm.to_masters(res[mm.slaves])
    # the free particles in balance too: external loads equal and opposite to the network's
    free = ~(a.kinematic | np.isin(np.arange(a.n), mm.slaves))
    a.f_ext[free] = -res[free]
    moments = np.zeros(a.n)
    np.add.at(moments, pi, fp[:, 2])
    np.add.at(moments, pj, fp[:, 3])
    a.t_ext[:] = -moments
    x0 = a.x.copy()
    solver = dem.ExplicitSolver(a, LAW, dem.Damping(), masters=mm)
    solver.run(2000)
    scale = np.abs(x0 - x0.mean()).max()
    assert np.abs(a.x - x0).max() < 1e-12 * scale + 1e-15
    assert np.abs(mm.u).max() < 1e-15 and solver.unbalanced_ratio() < 1e-8


def test_the_coupled_limit_is_tight_against_the_amplification_matrix():
    a = packing(150)
    mm = left_edge_masters(a, stiffness_scale=20.0)
    damping = dem.Damping(0.0, 0.0, 0.0, 0.0)
    alone = dem.stable_time_step(a, LAW, damping)
    dt = dem.stable_time_step(a, LAW, damping, masters=mm)
    assert dt < alone                                   # the stiff rock lowers the limit
    k, _ = (m.toarray() for m in _scaled_matrices(a, LAW, damping, mm))
    eye = np.eye(k.shape[0])
    for h, bound in ((0.995 * dt, 1.0 + 1e-6), (1.01 * dt, None)):
        amp = np.block([[eye - h * h * k, h * eye], [-h * k, eye]])
        rho = np.abs(np.linalg.eigvals(amp)).max()
        if bound is None:
            assert rho > 1.0 + 1e-4
        else:
            assert rho <= bound


def test_the_coupled_step_beyond_the_limit_is_refused_and_detected_when_forced():
    a = packing(400)
    mm = left_edge_masters(a, stiffness_scale=20.0)
    with pytest.raises(dem.TimeStepError, match="stable limit"):
        dem.ExplicitSolver(a.copy(), LAW, dem.Damping(), dt_safety=1.2, masters=mm)
    undamped = dem.Damping(0.0, 0.0, 0.0, 0.0)
    # at the limit (dt_safety 1) it stays bounded; beyond it, forced, it blows up and is caught
    quiet = dem.ExplicitSolver(a.copy(), LAW, undamped, dt_safety=0.999, masters=left_edge_masters(a, 20.0))
    quiet.a.v[:] = np.random.default_rng(0).normal(0, 1e-6, a.v.shape)
    e0 = sum(quiet.energies()) if hasattr(quiet, "energies") else None
    quiet.run(3000)
    assert np.all(np.isfinite(quiet.a.x)) and np.all(np.isfinite(quiet.masters.u))
    if e0 is not None:
        assert sum(quiet.energies()) < 10 * e0
    loud = dem.ExplicitSolver(a.copy(), LAW, undamped, dt_safety=1.2, allow_unstable=True,
                              masters=left_edge_masters(a, 20.0))
    loud.a.v[:] = np.random.default_rng(0).normal(0, 1e-6, a.v.shape)
    with pytest.raises(dem.InstabilityError, match="dt_safety"):
        loud.run(5000)
    assert loud.steps <= 500


@pytest.mark.parametrize("bad, match", [
    (dict(weights=[[0.5, 0.4]]), "sum to 1"),
    (dict(mass=[1.0, 0.0]), "masters.mass"),
    (dict(slaves=[7]), "masters.slaves"),
    (dict(stiffness=np.full((4, 4), np.inf)), "masters.stiffness"),
    (dict(nodes=[[0, 2]]), "masters.nodes"),
])
def test_bad_masters_are_refused_naming_the_array(bad, match):
    kw = dict(slaves=[0], nodes=[[0, 1]], weights=[[0.5, 0.5]], stiffness=np.eye(4), force0=np.zeros((2, 2)),
              mass=[1.0, 1.0])
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        Masters(**kw).validate(3)
