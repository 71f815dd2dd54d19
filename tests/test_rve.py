"""The RVE sums without stored pairs (dem.rve): the k-d-tree reference, exact areas, any thread count."""
import numba
import numpy as np
import pytest

from dem.lattice import jittered_polydisperse
from dem.rve import rve_sums, rve_sums_reference, rve_transpose_sums, rve_transpose_sums_reference


@pytest.fixture(scope="module")
def discs():
    x, r = jittered_polydisperse(6000, 0.01, seed=5)
    return x, r, 4.0 * r.max()


def test_the_sums_are_the_references_inside_at_the_rim_and_far_outside(discs):
    x, r, big = discs
    rng = np.random.default_rng(1)
    v = rng.normal(size=(len(x), 3))
    lo, hi = x.min(0), x.max(0)
    pts = np.vstack([x[::5], lo - [0.5 * big, 0.0], hi + [0.9 * big, 0.3 * big], [[1e3, -1e3]]])
    s, a = rve_sums(x, r, pts, big, v)
    s_ref, a_ref = rve_sums_reference(x, r, pts, big, v)
    assert np.abs(s - s_ref).max() <= 1e-13 * np.abs(s_ref).max()
    assert np.abs(a - a_ref).max() <= 1e-13 * a_ref.max()
    assert a[-1] == 0.0 and np.all(s[-1] == 0.0) and a[-3] > 0
    u = rng.random(len(x))
    u[::4] = 0.0
    t, t_ref = rve_transpose_sums(x, r, big, u), rve_transpose_sums_reference(x, r, big, u)
    assert np.abs(t - t_ref).max() <= 1e-13 * np.abs(t_ref).max()


def test_an_rve_holding_every_disc_sums_their_areas():
    x, r = jittered_polydisperse(500, 0.01, seed=2)
    centre = x.mean(0)
    reach = np.hypot(*(x - centre).T).max() + r.max()
    _, a = rve_sums(x, r, centre[None], reach, np.zeros((len(x), 0)))
    assert a[0] == pytest.approx(np.pi * np.sum(r ** 2), rel=1e-12)
    # and a disc half in an RVE of the same radius centred on its rim: the lens of two unit circles at d = 1
    _, half = rve_sums(np.zeros((1, 2)), np.ones(1), [[1.0, 0.0]], 1.0, np.zeros((1, 0)))
    assert half[0] == pytest.approx(2 * np.pi / 3 - np.sqrt(3) / 2, rel=1e-12)


def test_the_same_bits_on_one_and_two_threads(discs):
    x, r, big = discs
    v = np.random.default_rng(3).normal(size=(len(x), 3))
    out = []
    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            out.append((*rve_sums(x, r, x, big, v), rve_transpose_sums(x, r, big, v[:, 0])))
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_a_bad_radius_is_refused_by_name(discs):
    x, r, _ = discs
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="r_rve"):
            rve_sums(x, r, x[:3], bad, np.zeros((len(x), 1)))
