"""Micro stress, reaction correction, RVE averages and statistics (dem.stress)."""
import json

import numba
import numpy as np
import pytest

from _quadrature import circle_rectangle_quadrature
from dem import geometry, stress

PHI_HEX = np.pi / (2 * np.sqrt(3))   # area fraction of a dense hexagonal disc lattice


# ------------------------------------------------------------- fixtures
def random_pairs(n=60, p=200, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n, 2))
    r = rng.uniform(0.02, 0.05, n)
    pi = rng.integers(0, n, p)
    pj = (pi + rng.integers(1, n, p)) % n
    cp = 0.5 * (x[pi] + x[pj]) + rng.normal(0, 0.01, (p, 2))
    f = rng.normal(0, 1e3, (p, 2))
    return x, r, pi, pj, cp, f


def random_discs(n, box, rmin, rmax, seed):
    """Non-overlapping discs inside a box by random sequential addition."""
    rng = np.random.default_rng(seed)
    x, r = [], []
    while len(r) < n:
        rad = rng.uniform(rmin, rmax)
        c = rng.uniform([rad, rad], [box[0] - rad, box[1] - rad])
        if not r or np.all(np.hypot(*(np.array(x) - c).T) >= np.array(r) + rad):
            x.append(c)
            r.append(rad)
    return np.array(x), np.array(r)


def hex_lattice(nx, ny, r):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    x = np.column_stack([((2 * i + (j % 2)) * r).ravel(), (j * np.sqrt(3) * r).ravel()])
    return x, np.full(len(x), r)


def box_loop(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)




def brute_force_solid(x, r, points, R):
    """sum_p |disc_p ∩ RVE| for every point, all pairs, no tree."""
    d = np.hypot(points[:, None, 0] - x[None, :, 0], points[:, None, 1] - x[None, :, 1])
    return geometry.lens_area(d, R, r[None, :]).sum(axis=1)


# --------------------------------------------------------- micro stress
def test_single_disc_diametral_loads():
    # disc 0 of radius a at the origin, squeezed by discs 1 (right) and 2 (left)
    a, F = 0.05, 2.0e4
    x = np.array([[0.0, 0.0], [2 * a, 0.0], [-2 * a, 0.0]])
    r = np.full(3, a)
    pi, pj = np.array([0, 0]), np.array([1, 2])
    cp = np.array([[a, 0.0], [-a, 0.0]])
    push = np.array([[-F, 0.0], [F, 0.0]])   # forces on disc 0: towards its centre
    s = stress.micro_stress(x, r, pi, pj, cp, push)
    # sum s ⊗ F = (a)(-F) + (-a)(F) = -2 a F over pi a^2
    expected = -2 * F / (np.pi * a)
    np.testing.assert_allclose(s[0], [[expected, 0.0], [0.0, 0.0]], rtol=1e-14, atol=1e-9)
    # each neighbour gets the reaction: one contact at s = -a (disc 1), F = +F
    assert s[1, 0, 0] == pytest.approx(-F / (np.pi * a), rel=1e-14)
    assert s[2, 0, 0] == pytest.approx(-F / (np.pi * a), rel=1e-14)
    # pulling instead of pushing: tension positive
    pull = stress.micro_stress(x, r, pi, pj, cp, -push)
    assert pull[0, 0, 0] == pytest.approx(-expected, rel=1e-14)


def test_radial_forces_give_a_symmetric_tensor():
    # forces through the centre are torque-free: sigma = (a/V) sum f n ⊗ n
    rng = np.random.default_rng(1)
    a, m = 0.04, 7
    ang = rng.uniform(0, 2 * np.pi, m)
    nrm = np.column_stack([np.cos(ang), np.sin(ang)])
    centre = np.array([0.3, 0.2])
    x = np.vstack([centre, centre + 2 * a * nrm])
    r = np.full(m + 1, a)
    cp = centre + a * nrm
    mag = rng.normal(0, 1.0, m)
    f = mag[:, None] * nrm
    s = stress.micro_stress(x, r, np.zeros(m, int), np.arange(1, m + 1), cp, f)[0]
    assert s[0, 1] == pytest.approx(s[1, 0], rel=1e-12)
    expected = a * np.einsum("c,ca,cb->ab", mag, nrm, nrm) / (np.pi * a * a)
    np.testing.assert_allclose(s, expected, rtol=1e-12)
    # a tangential force breaks the symmetry by exactly torque / V
    t = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    q = rng.normal(0, 1.0, m)
    s2 = stress.micro_stress(x, r, np.zeros(m, int), np.arange(1, m + 1), cp,
                             f + q[:, None] * t)[0]
    torque = a * q.sum()
    assert s2[0, 1] - s2[1, 0] == pytest.approx(torque / (np.pi * a * a), rel=1e-12)
    assert abs(s2[0, 1] - s2[1, 0]) > 1e-3 * np.abs(s2).max()


def test_branch_vector_identity():
    # sum_p V_p sigma_p = sum_c (x_j - x_i) ⊗ F_c, whatever the contact points
    x, r, pi, pj, cp, f = random_pairs()
    s = stress.micro_stress(x, r, pi, pj, cp, f)
    lhs = np.einsum("p,pab->ab", np.pi * r**2, s)
    rhs = np.einsum("ca,cb->ab", x[pj] - x[pi], f)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12 * np.abs(rhs).max())


def test_equilibrated_particle_is_independent_of_its_centre():
    # sum F = 0 on a particle: moving the reference centre does not change sigma
    rng = np.random.default_rng(2)
    m = 6
    x = np.vstack([[0.0, 0.0], rng.uniform(-1, 1, (m, 2))])
    r = np.full(m + 1, 0.1)
    cp = rng.uniform(-0.1, 0.1, (m, 2))
    f = rng.normal(0, 1, (m, 2))
    f -= f.mean(axis=0)
    pi, pj = np.zeros(m, int), np.arange(1, m + 1)
    s = stress.micro_stress(x, r, pi, pj, cp, f)[0]
    x2 = x.copy()
    x2[0] = [0.03, -0.02]
    np.testing.assert_allclose(stress.micro_stress(x2, r, pi, pj, cp, f)[0], s,
                               rtol=1e-12, atol=1e-12 * np.abs(s).max())


def test_rotation_covariance():
    x, r, pi, pj, cp, f = random_pairs(seed=3)
    th = 0.7
    Q = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    s = stress.micro_stress(x, r, pi, pj, cp, f)
    s_rot = stress.micro_stress(x @ Q.T, r, pi, pj, cp @ Q.T, f @ Q.T)
    np.testing.assert_allclose(s_rot, Q @ s @ Q.T, rtol=1e-10, atol=1e-10 * np.abs(s).max())


def test_micro_stress_kernel_matches_reference():
    x, r, pi, pj, cp, f = random_pairs(n=500, p=3000, seed=4)
    got = stress.micro_stress(x, r, pi, pj, cp, f)
    ref = stress.micro_stress_reference(x, r, pi, pj, cp, f)
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(got - ref) <= 1e-12 * scale)
    # a particle without pairs has zero stress
    x = np.vstack([x, [[5.0, 5.0]]])
    r = np.append(r, 0.03)
    np.testing.assert_array_equal(stress.micro_stress(x, r, pi, pj, cp, f)[-1], 0.0)


def test_micro_stress_identical_for_any_thread_count():
    x, r, pi, pj, cp, f = random_pairs(n=3000, p=20000, seed=5)
    nthreads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = stress.micro_stress(x, r, pi, pj, cp, f)
    finally:
        numba.set_num_threads(nthreads)
    np.testing.assert_array_equal(one, stress.micro_stress(x, r, pi, pj, cp, f))


def test_pair_csr_order():
    pi, pj = np.array([2, 0, 1, 0]), np.array([3, 2, 2, 1])
    indptr, entries = stress.pair_csr(pi, pj, 4)
    np.testing.assert_array_equal(indptr, [0, 2, 4, 7, 8])
    # particle 2: pair 0 as pi (0), pair 1 as pj (3), pair 2 as pj (5)
    np.testing.assert_array_equal(entries[4:7], [0, 3, 5])
    with pytest.raises(ValueError, match="pi/pj"):
        stress.pair_csr([0], [4], 4)


def test_voigt_and_tensor():
    s = np.array([[[1.0, 2.0], [4.0, 3.0]]])
    np.testing.assert_array_equal(stress.voigt(s), [[1.0, 3.0, 3.0]])
    np.testing.assert_array_equal(stress.tensor([[1.0, 3.0, 3.0]]), [[[1.0, 3.0], [3.0, 3.0]]])
    rng = np.random.default_rng(6)
    v = rng.normal(size=(10, 3))
    np.testing.assert_array_equal(stress.voigt(stress.tensor(v)), v)


# ------------------------------------------------- reaction correction
def test_reaction_correction_equals_the_missing_contact():
    # disc pushed from the right by a neighbour and held on the left by a
    # support; the support's reaction acts like a contact at (-a, 0) / (0, -a)
    a, F, W = 0.05, 3.0e3, 1.0e3
    x = np.array([[0.0, 0.0], [2 * a, 0.0], [0.0, 2 * a]])
    r = np.full(3, a)
    pi, pj = np.array([0, 0]), np.array([1, 2])
    cp = np.array([[a, 0.0], [0.0, a]])
    f = np.array([[-F, 0.0], [0.0, -W]])   # pushed from the right and from above
    partial = stress.micro_stress(x, r, pi, pj, cp, f)
    reaction = np.array([[F, W], [0.0, 0.0], [0.0, 0.0]])
    corrected = stress.reaction_correction(partial, r, reaction, np.zeros(3),
                                           np.array([True, False, False]))
    # the full stress: the support as two extra contacts at (-a, 0) and (0, -a)
    cp_full = np.vstack([cp, [[-a, 0.0], [0.0, -a]]])
    f_full = np.vstack([f, [[F, 0.0], [0.0, W]]])
    x_full = np.vstack([x, [[-2 * a, 0.0], [0.0, -2 * a]]])
    full = stress.micro_stress(x_full, np.full(5, a), np.array([0, 0, 0, 0]),
                               np.array([1, 2, 3, 4]), cp_full, f_full)
    np.testing.assert_allclose(corrected[0, [0, 1], [0, 1]], full[0, [0, 1], [0, 1]], rtol=1e-14)


def test_reaction_correction_signs_and_rows():
    rng = np.random.default_rng(7)
    n = 40
    s = rng.normal(0, 1e6, (n, 2, 2))
    r = rng.uniform(0.01, 0.05, n)
    R = rng.normal(0, 1e4, (n, 2))
    M = rng.normal(0, 1e2, n)
    mask = rng.random(n) < 0.5
    before = s.copy()
    out = stress.reaction_correction(s, r, R, M, mask)
    np.testing.assert_array_equal(s, before)                 # input untouched
    np.testing.assert_array_equal(out[~mask], s[~mask])      # free rows unchanged
    V = np.pi * r[mask] ** 2
    inc = np.empty((mask.sum(), 2, 2))
    inc[:, 0, 0] = r[mask] * np.abs(R[mask, 0]) / V
    inc[:, 1, 1] = r[mask] * np.abs(R[mask, 1]) / V
    inc[:, 0, 1] = inc[:, 1, 0] = np.abs(M[mask]) / V
    np.testing.assert_array_equal(np.sign(out[mask]), np.sign(s[mask]))   # sign kept
    np.testing.assert_allclose(np.abs(out[mask]), np.abs(s[mask]) + inc, rtol=1e-14)


def test_reaction_correction_sign_at_zero():
    # a fixed particle without contacts, carrying its weight: s22 = 0 before
    r = np.array([0.02])
    R = np.array([[0.0, 5.0]])
    M = np.array([0.7])
    V = np.pi * r[0] ** 2
    out = stress.reaction_correction(np.zeros((1, 2, 2)), r, R, M, [True])
    np.testing.assert_allclose(out[0], [[0.0, -0.7 / V], [-0.7 / V, -r[0] * 5.0 / V]], rtol=1e-14)
    out = stress.reaction_correction(np.zeros((1, 2, 2)), r, R, M, [True], sign_at_zero=1.0)
    assert out[0, 1, 1] == pytest.approx(r[0] * 5.0 / V, rel=1e-14)


def test_reaction_correction_voigt_layout():
    rng = np.random.default_rng(8)
    v = rng.normal(0, 1e6, (20, 3))
    r = rng.uniform(0.01, 0.05, 20)
    R = rng.normal(0, 1e4, (20, 2))
    M = rng.normal(0, 1e2, 20)
    mask = rng.random(20) < 0.5
    np.testing.assert_allclose(stress.reaction_correction(v, r, R, M, mask),
                               stress.voigt(stress.reaction_correction(stress.tensor(v), r, R, M,
                                                                       mask)), rtol=1e-14)


# --------------------------------------------------------- RVE average
@pytest.fixture(scope="module")
def disc_set():
    x, r = random_discs(110, (1.0, 0.8), 0.02, 0.05, seed=9)
    return x, r, [box_loop(0.0, 0.0, 1.0, 0.8)]


def test_uniform_micro_stress_averages_to_solid_fraction(disc_set):
    x, r, loops = disc_set
    R = 0.12
    s0 = np.array([[-3.0e6, 1.0e5], [1.0e5, -5.0e6]])
    avg = stress.rve_average(x, r, np.broadcast_to(s0, (len(x), 2, 2)), loops, R)
    solid = brute_force_solid(x, r, x, R)
    area = np.array([circle_rectangle_quadrature(c, R, 0.0, 1.0, 0.0, 0.8) for c in x])
    np.testing.assert_allclose(avg, s0 * (solid / area)[:, None, None], rtol=1e-9)
    # some of these RVEs do stick out of the domain, so |RVE ∩ Ω| was really used
    assert np.sum(area < np.pi * R**2 * (1 - 1e-9)) > 20
    np.testing.assert_allclose(stress.rve_solid_fraction(x, r, loops, R), solid / area, rtol=1e-9)


def test_rve_at_corners_and_edges_uses_the_clipped_area(disc_set):
    x, r, loops = disc_set
    R = 0.15
    pts = np.array([[0.0, 0.0], [1.0, 0.8], [0.5, 0.0], [0.0, 0.4], [0.5, 0.4]])
    share = np.array([0.25, 0.25, 0.5, 0.5, 1.0])
    v = np.broadcast_to([1.0, 2.0, -1.0], (len(x), 3))
    avg = stress.rve_average(x, r, v, loops, R, points=pts)
    ratio = brute_force_solid(x, r, pts, R) / (share * np.pi * R**2)
    np.testing.assert_allclose(avg, ratio[:, None] * [1.0, 2.0, -1.0], rtol=1e-12)
    assert avg.shape == (5, 3)


def test_rve_average_of_a_field_weights_by_lens_area(disc_set):
    x, r, loops = disc_set
    R = 0.1
    rng = np.random.default_rng(10)
    v = rng.normal(size=(len(x), 3))
    pts = rng.uniform([0.1, 0.1], [0.9, 0.7], (30, 2))
    d = np.hypot(pts[:, None, 0] - x[None, :, 0], pts[:, None, 1] - x[None, :, 1])
    w = geometry.lens_area(d, R, r[None, :])
    expected = w @ v / (np.pi * R**2)
    np.testing.assert_allclose(stress.rve_average(x, r, v, loops, R, points=pts), expected,
                               rtol=1e-12, atol=1e-14)
    # tensor and Voigt layouts agree
    t = stress.rve_average(x, r, stress.tensor(v), loops, R, points=pts)
    assert t.shape == (30, 2, 2)
    np.testing.assert_allclose(stress.voigt(t), expected, rtol=1e-12, atol=1e-14)


def test_rve_outside_the_domain_is_nan(disc_set):
    x, r, loops = disc_set
    avg = stress.rve_average(x, r, np.ones((len(x), 3)), loops, 0.1, points=[[3.0, 3.0]])
    assert np.all(np.isnan(avg))


def test_hexagonal_lattice_solid_fraction():
    a = 1.0
    x, r = hex_lattice(40, 46, a)
    loops = [box_loop(-a, -a, x[:, 0].max() + a, x[:, 1].max() + a)]
    # RVEs at lattice sites, clear of the boundary
    for k in (5.0, 6.0, 8.0):
        inner = stress.interior_mask(x, loops, (k + 2) * a)
        f = stress.rve_solid_fraction(x, r, loops, k * a, points=x[inner])
        assert inner.sum() > 100
        np.testing.assert_allclose(f, PHI_HEX, rtol=1e-2)
    # at r_RVE = 4 a and the sites, the 4a shell sits on the RVE rim: 1.2 % high.
    # Averaged over all RVE positions in a unit cell (2a x 2 sqrt(3) a) the
    # solid fraction is the lattice's exactly (Fubini); a midpoint grid gets it
    g = (np.arange(24) + 0.5) / 24
    gx, gy = np.meshgrid(40 * a + 2 * a * g, 40 * a + 2 * np.sqrt(3) * a * g)
    f = stress.rve_solid_fraction(x, r, loops, 4 * a,
                                  points=np.column_stack([gx.ravel(), gy.ravel()]))
    assert f.mean() == pytest.approx(PHI_HEX, rel=1e-3)
    # an RVE centred on the bottom edge: ≈ the lattice fraction, not half of it
    edge = stress.rve_solid_fraction(x, r, loops, 6 * a, points=[[40 * a, -a]])
    assert edge[0] == pytest.approx(PHI_HEX, rel=0.05)


def test_hexagonal_lattice_linear_field_is_recovered():
    # the lattice is centrosymmetric about each site: a linear field averages
    # to (solid fraction) x (its value at the site)
    a = 1.0
    x, r = hex_lattice(30, 34, a)
    loops = [box_loop(-a, -a, x[:, 0].max() + a, x[:, 1].max() + a)]
    field = np.column_stack([1.0 + 0.3 * x[:, 0], -2.0 + 0.1 * x[:, 1], 0.2 * x[:, 0] - 0.5 * x[:, 1]])
    inner = stress.interior_mask(x, loops, 7 * a)
    avg = stress.rve_average(x, r, field, loops, 4 * a)[inner]
    frac = stress.rve_solid_fraction(x, r, loops, 4 * a)[inner]
    np.testing.assert_allclose(avg, frac[:, None] * field[inner], rtol=1e-12)


def test_rve_bad_input_raises(disc_set):
    x, r, loops = disc_set
    with pytest.raises(ValueError, match="sigma"):
        stress.rve_average(x, r, np.ones((len(x), 4)), loops, 0.1)
    with pytest.raises(ValueError, match="r_rve"):
        stress.rve_average(x, r, np.ones((len(x), 3)), loops, 0.0)


# ---------------------------------------------------------- statistics
def test_statistics_against_numpy():
    v = np.array([[1.0, -4.0, 0.5], [3.0, -6.0, -0.5], [2.0, -5.0, 0.0], [6.0, -9.0, 0.0]])
    st = stress.statistics(v)
    assert set(st) == {"sxx", "syy", "sxy"}
    for j, name in enumerate(("sxx", "syy", "sxy")):
        assert st[name]["mean"] == pytest.approx(np.mean(v[:, j]))
        assert st[name]["std"] == pytest.approx(np.std(v[:, j]))
        assert st[name]["min"] == v[:, j].min() and st[name]["max"] == v[:, j].max()
    assert st["sxx"]["cv"] == pytest.approx(np.std([1, 3, 2, 6]) / 3.0)
    assert st["syy"]["cv"] == pytest.approx(np.std([4, 6, 5, 9]) / 6.0)   # |mean|
    assert st["sxy"]["cv"] is None                                         # mean 0
    assert all(type(val) is float for val in st["sxx"].values())
    json.dumps(st)
    one = stress.statistics(v[:, 0])
    assert one["mean"] == pytest.approx(3.0) and set(one) == {"mean", "std", "cv", "min", "max"}
    assert stress.statistics(stress.tensor(v)) == st


def test_interior_mask():
    hole = box_loop(0.4, 0.4, 0.6, 0.6)
    loops = [box_loop(0.0, 0.0, 1.0, 1.0), hole]
    pts = np.array([[0.5, 0.5], [0.2, 0.2], [0.05, 0.5], [0.5, 0.67], [0.5, 0.75], [1.5, 0.5]])
    np.testing.assert_array_equal(stress.interior_mask(pts, loops, 0.1),
                                  [False, True, False, False, True, False])


def test_rve_mean_weights_give_the_mean_of_the_rve_averages():
    """W @ sigma equals the mean of rve_average over the RVEs that meet the domain, for any sigma; the
    weights of a uniform field sum to the mean solid fraction (voids count)."""
    x, r = random_discs(200, (1.0, 0.7), 0.01, 0.03, seed=4)
    loop = [np.array([[0.1, 0.05], [0.95, 0.1], [0.8, 0.65], [0.3, 0.6], [0.45, 0.35]])]   # non-convex
    w = stress.rve_mean_weights(x, r, loop, 0.08)
    sigma = np.random.default_rng(1).normal(size=(len(r), 3)) * 1e6
    avg = stress.rve_average(x, r, sigma, loop, 0.08)
    ok = ~np.isnan(avg[:, 0])
    assert 0 < ok.sum() < len(r)
    np.testing.assert_allclose(w @ sigma, avg[ok].mean(axis=0), rtol=1e-12, atol=1e-6)
    fraction = stress.rve_solid_fraction(x, r, loop, 0.08)
    assert w.sum() == pytest.approx(np.nanmean(fraction), rel=1e-12)
    assert not np.any(stress.rve_mean_weights(x, r, [loop[0] + 10.0], 0.08))
