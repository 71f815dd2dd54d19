"""The compiled LSQR against scipy's and against the damped normal equations."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import lsqr as scipy_lsqr

from dem.packing.lsqr import lsqr


def _system(m=240, n=160, seed=0):
    rng = np.random.default_rng(seed)
    a = sp.random(m, n, density=0.04, random_state=seed, format="csr") + sp.eye(m, n)
    return a.tocsr(), rng.normal(size=m)


@pytest.mark.parametrize("iterations", [1, 5, 10])
def test_iterates_match_scipy(iterations):
    """Same recurrences: the same iterate after the same number of steps.

    (Compared over the first steps only: later, both drift apart from the
    exact Krylov iterate at the ~1e-5 level as the Lanczos vectors lose
    orthogonality in floating point, each in its own rounding.)
    """
    a, b = _system()
    ref = scipy_lsqr(a, b, damp=0.3, atol=1e-12, btol=1e-12, iter_lim=iterations)[0]
    x, its, stop = lsqr(a, b, damp=0.3, atol=1e-12, btol=1e-12, iter_lim=iterations)
    assert its == iterations and stop == 7
    assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max()      # rounding only


@pytest.mark.parametrize("damp", [0.0, 0.5])
def test_converges_to_damped_least_squares(damp):
    """min |Ax - b|^2 + damp^2 |x|^2 solved exactly by the augmented dense system."""
    a, b = _system(seed=3)
    n = a.shape[1]
    dense = np.vstack([a.toarray(), damp * np.eye(n)])
    exact = np.linalg.lstsq(dense, np.concatenate([b, np.zeros(n)]), rcond=None)[0]
    x, its, stop = lsqr(a, b, damp=damp, atol=1e-12, btol=1e-12, iter_lim=2000)
    assert stop in (1, 2) and its < 2000
    assert np.allclose(x, exact, atol=1e-8 * np.abs(exact).max())


def test_compatible_system_stops_on_small_residual():
    a = sp.diags(np.linspace(1.0, 3.0, 50)).tocsr()
    b = np.ones(50)
    x, _, stop = lsqr(a, b, atol=1e-10, btol=1e-10)
    assert stop == 1
    assert np.allclose(a @ x, b, atol=1e-9)


def test_zero_rhs_and_bad_shape():
    a, _ = _system()
    x, its, stop = lsqr(a, np.zeros(a.shape[0]))
    assert stop == 0 and its == 0 and not x.any()
    with pytest.raises(ValueError, match="b has shape"):
        lsqr(a, np.ones(3))
