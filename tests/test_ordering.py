"""The nested-dissection order of a network and the factorisation in it (dem.static.ordering, .factor):
a permutation, the same solution as SuperLU's own COLAMD order, less fill, and the separator property."""
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

import dem
from dem.lattice import jittered_polydisperse
from dem.static import StaticSystem
from dem.static.factor import SuperLU
from dem.static.ordering import dof_order, nested_dissection


def network(n, seed=0):
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    a = dem.Assembly.from_discs(x, r, 2700.0)
    dem.bond(a, 0.2 * r.min())
    lo, hi = x.min(0), x.max(0)
    a.fix(np.any((x < lo + 1.5 * r.max()) | (x > hi - 1.5 * r.max()), axis=1))
    return a


def test_the_order_is_a_permutation_and_the_same_for_the_same_network():
    a = network(3000)
    b = a.state == dem.BONDED
    po = nested_dissection(a.x, a.pi[b], a.pj[b])
    assert np.array_equal(np.sort(po), np.arange(a.n))
    assert np.array_equal(po, nested_dissection(a.x.copy(), a.pi[b], a.pj[b]))


def test_the_top_separator_cuts_the_network_in_two():
    """Without the last particles of the order (the top level's separator), no bond joins the two halves."""
    a = network(3000)
    b = a.state == dem.BONDED
    pi, pj = a.pi[b], a.pj[b]
    po = nested_dissection(a.x, pi, pj, leaf=48)
    axis = int(np.argmax(np.ptp(a.x, axis=0)))
    median = np.sort(a.x[:, axis])[a.n // 2]
    left = a.x[:, axis] < median
    # the separator: the trailing run of the order, all of them on the left side, bonded across
    sep = np.zeros(a.n, bool)
    for p in po[::-1]:
        if not left[p] or not np.any(((pi == p) & ~left[pj]) | ((pj == p) & ~left[pi])):
            break
        sep[p] = True
    assert 10 < sep.sum() < 0.1 * a.n
    crossing = (left[pi] != left[pj]) & ~sep[pi] & ~sep[pj]
    assert not np.any(crossing)


def test_the_factorisation_solves_as_superlus_colamd_with_less_fill():
    a = network(4000)
    system = StaticSystem(a, dem.ContactLaw(1e10, 2.5e9))
    k = (system._ks + 1e-12 * sp.identity(system._ks.shape[0])).tocsc()
    rhs = np.random.default_rng(1).standard_normal(k.shape[0])
    colamd = sla.splu(k, permc_spec="COLAMD")
    b = a.state == dem.BONDED
    ours = SuperLU(k, dof_order(nested_dissection(a.x, a.pi[b], a.pj[b]), ~system.known))
    np.testing.assert_allclose(ours.solve(rhs), colamd.solve(rhs), rtol=1e-9, atol=1e-9 * np.abs(rhs).max())
    assert ours.nnz < 0.9 * (colamd.L.nnz + colamd.U.nnz)      # 0.84 here; 0.68 at 2e4, 0.59 at 1e5 discs
