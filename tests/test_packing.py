"""dem.packing: quality of the packings (against the issue's bounds), determinism, errors, kernels."""
import numpy as np
import pytest

import geometry as G
from dem import packing as P
from dem.neighbours import pairs_within_gap
from dem.packing import boundary, radii, start
from dem.packing.quality import fabric_anisotropy, packing_statistics

CV = 0.25


def square(side):
    return [np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])]


def arbitrary(scale=1.0, h=0.004):
    """The paper's arbitrary shape (rectangle minus the tunnel circle), scaled; arc as a polyline."""
    th = np.arcsin(0.85)
    t = np.linspace(-th, th, int(np.ceil(2 * th / h)) + 1)
    arc = np.array([-0.4, 0.0]) + np.column_stack([np.cos(t), np.sin(t)])
    return [scale * np.vstack([arc, [[0.95, 0.85], [0.95, -0.85]]])]


@pytest.fixture(scope="module")
def small_square():
    """The paper's square, 1 m x 1 m with the radius scaled alike (the packing is scale-free:
    the same ~4 000 discs as 5 m with 40.6 mm)."""
    loops = square(1.0)
    x, r = P.pack(loops, 0.0406 / 5.0, CV, seed=3)
    return x, r, packing_statistics(x, r, loops)


@pytest.fixture(scope="module")
def small_arbitrary():
    """The paper's arbitrary shape at full size and radius (~8 500 discs, ~2 s)."""
    loops = arbitrary(1.0)
    x, r = P.pack(loops, 0.0051, CV, seed=5)
    return x, r, packing_statistics(x, r, loops)


CASES = ["small_square", "small_arbitrary"]


@pytest.mark.parametrize("case", CASES)
def test_porosity(case, request):
    assert request.getfixturevalue(case)[2]["porosity"] <= 0.10


@pytest.mark.parametrize("case", CASES)
def test_radius_distribution(case, request):
    rad = request.getfixturevalue(case)[2]["radius"]
    assert abs(rad["cv"] - CV) <= 0.03
    assert rad["min"] / rad["mean"] <= 0.45          # paper: 0.32 (no truncated tail)
    assert rad["max"] / rad["mean"] >= 1.8           # paper: 2.2


@pytest.mark.parametrize("case", CASES)
def test_coordination(case, request):
    assert request.getfixturevalue(case)[2]["coordination_number"] >= 5.5


@pytest.mark.parametrize("case", CASES)
def test_overlaps_and_boundary(case, request):
    st = request.getfixturevalue(case)[2]
    assert st["max_overlap_ratio"] <= 0.10
    assert st["centres_outside"] == 0
    assert st["max_protrusion_ratio"] <= 0.05


@pytest.mark.parametrize("case", CASES)
def test_rattlers_and_isotropy(case, request):
    st = request.getfixturevalue(case)[2]
    assert st["rattler_fraction"] <= 0.01
    assert st["fabric_anisotropy"] <= 0.05
    # no preferred bond directions of higher order either (a lattice start gave six peaks, ~2.5)
    assert st["direction_peak_ratio"] <= 1.4


@pytest.mark.parametrize("case", CASES)
def test_boundary_covered(case, request):
    st = request.getfixturevalue(case)[2]
    assert st["boundary_covered"], st["largest_uncovered_stretch"]


def test_mean_radius_close_to_request(small_square):
    assert abs(small_square[2]["radius"]["mean"] / (0.0406 / 5.0) - 1.0) <= 0.05


def test_deterministic():
    loops = square(0.3)
    a = P.pack(loops, 0.006, CV, seed=11)
    b = P.pack(loops, 0.006, CV, seed=11)
    c = P.pack(loops, 0.006, CV, seed=12)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])


def test_domain_with_hole_either_orientation():
    outer = square(0.4)[0]
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    hole = np.column_stack([0.2 + 0.08 * np.cos(t), 0.2 + 0.08 * np.sin(t)])    # counter-clockwise
    loops = [outer[::-1], hole]                                                  # outer clockwise
    x, r = P.pack(loops, 0.006, CV, seed=2)
    st = packing_statistics(x, r, loops)
    assert np.all(np.linalg.norm(x - 0.2, axis=1) > 0.08)
    assert st["centres_outside"] == 0 and st["max_protrusion_ratio"] <= 0.05
    assert st["porosity"] <= 0.12 and st["max_overlap_ratio"] <= 0.10


def test_a_ring_about_a_circular_hole_is_not_crowded_at_the_hole():
    """The wall of a hole bulges into the domain: the rim's gaps there open outward, and pulling the
    disc behind into each of them crowded the hole with rows of overlapping discs (917 pairs overlapping
    by more than 5 % of the mean radius in 2 637 discs; 138 in 4 837 without the hole)."""
    t = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    a = np.linspace(0, 2 * np.pi, 402, endpoint=False)              # the arc as fine as a tunnel outline's
    ring = [np.column_stack([1.6 * np.cos(t), 1.6 * np.sin(t)]), np.column_stack([np.cos(a), np.sin(a)])]
    x, r = P.pack(ring, 0.02, CV, seed=1)
    i, j, gap = pairs_within_gap(x, r, 0.0)
    overlapping = np.count_nonzero(gap < -0.05 * r.mean())
    assert overlapping <= 0.2 * len(r)           # measured: 333 of 2 652
    st = packing_statistics(x, r, ring)
    assert st["boundary_covered"] and st["max_overlap_ratio"] <= 0.10



def _star(n=5, ro=0.5, ri=0.22):
    t = np.arange(2 * n) * np.pi / n
    rr = np.where(np.arange(2 * n) % 2 == 0, ro, ri)
    return np.column_stack([rr * np.cos(t), rr * np.sin(t)])


@pytest.mark.parametrize("loops", [
    [_star()],                                                                     # 36 deg tips, reflex notches
    [np.array([[0, 0], [0.5, 0], [0.5 * np.cos(0.35), 0.5 * np.sin(0.35)]])],       # a 20 deg wedge
    [np.array([[0, 0], [1, 0], [1, .5], [.5, .5], [.5, 1], [0, 1]], float),         # an L, a square hole
     np.array([[.3, .3], [.45, .3], [.45, .45], [.3, .45]])],
    [square(1.0)[0], np.array([[.5, .25], [.75, .5], [.5, .75], [.25, .5]])],       # a diamond hole
    [np.array([[0, 0], [1.5, 0], [1.5, .5], [0, .5]], float),                      # a thin wedge hole
     np.array([[.25, .25], [1.25, .15], [1.25, .35]])],
], ids=["star", "wedge20", "L_hole", "diamond_hole", "wedge_hole"])
def test_no_overlap_above_a_tenth_at_any_corner(loops):
    """Acute and reflex corners of outer loops and holes: no pair overlaps by more than 0.10 of the
    smaller radius, nothing pokes out (measured 0.080-0.090 on these, seeds 1 and 2)."""
    x, r = P.pack(loops, 0.005, CV, seed=1)
    st = packing_statistics(x, r, loops)
    assert st["max_overlap_ratio"] <= 0.10
    assert st["centres_outside"] == 0 and st["max_protrusion_ratio"] <= 0.05

# ------------------------------------------------------------ errors
@pytest.mark.parametrize("loops, word", [
    ([np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)], "self-intersecting"),
    ([np.array([[0, 0], [1, 0], [2, 0]], float)], "open"),
    ([np.array([[0, 0], [1, 0]], float)], "open"),
    ([square(1.0)[0], square(0.2)[0] + 2.0], "outside"),
    ([square(1.0)[0], square(0.5)[0] + 0.7], "intersect"),
    ([square(1.0)[0], np.array([[0, 0], [1, 0], [np.nan, 1]])], "finite"),
    ("not loops", "loops"),
])
def test_bad_loops(loops, word):
    with pytest.raises(ValueError, match="loops") as err:
        P.pack(loops, 0.01, CV)
    assert word in str(err.value)


@pytest.mark.parametrize("radius", [0.3, 0.0, -1.0, np.inf])
def test_bad_mean_radius(radius):
    with pytest.raises(ValueError, match="mean_radius"):
        P.pack(square(1.0), radius, CV)


@pytest.mark.parametrize("cv", [-0.1, 0.61, np.nan])
def test_bad_cv(cv):
    with pytest.raises(ValueError, match="cv"):
        P.pack(square(1.0), 0.01, cv)


def test_too_many_discs():
    with pytest.raises(ValueError, match="mean_radius"):
        P.pack(square(1000.0), 1e-4, CV)                 # ~3e13 discs: no memory holds that
    with pytest.raises(ValueError, match="max_discs"):
        P.pack(square(1.0), 0.005, CV, max_discs=1000)


# ------------------------------------------------- kernels vs numpy
def test_radius_sample_statistics():
    rho = P.radius_sample(20000, 0.25, np.random.default_rng(0))
    assert abs(rho.mean() - 1) < 1e-12
    assert abs(rho.std() / rho.mean() - 0.25) < 0.005
    lo, hi = radii.bounds(0.25)                       # the truncation: 0.32 and 2.2 x mean at cv 0.254
    assert lo <= rho.min() < 0.40 and 2.0 < rho.max() <= hi


def test_inside_kernel_matches_reference():
    loops = G.prepare_loops(arbitrary(1.0, 0.05) + [square(0.1)[0] + [0.7, 0.0]])
    a, b, _ = G.segments(loops)
    p = np.random.default_rng(1).uniform(-0.2, 1.0, (500, 2))
    assert np.array_equal(G.inside_kernel(p, a, b), G.inside_reference(p, a, b))


def test_crossing_kernel_matches_reference():
    rng = np.random.default_rng(2)
    for _ in range(20):
        loops = G.prepare_loops([square(1.0)[0]]) + [rng.uniform(0, 1, (5, 2))]
        a, b, lid = G.segments(loops)
        ends = G.loop_ends(loops)
        assert G.crossing_kernel(a, b, lid, ends) == G.crossing_reference(a, b, lid, ends)


def test_boundary_kernel_matches_reference():
    loops = G.prepare_loops(arbitrary(1.0, 0.05))
    grid = P.BoundaryGrid(loops, 0.05)
    p = np.random.default_rng(3).uniform(-0.1, 1.0, (800, 2))
    s, d = grid.signed_distance(p)
    s_ref, d_ref = boundary.boundary_reference(p, grid)
    ok = np.abs(s_ref) < 0.05
    assert np.all(np.isfinite(s[ok]))
    np.testing.assert_allclose(s[ok], s_ref[ok], atol=1e-12)
    np.testing.assert_allclose(d[ok], d_ref[ok], atol=1e-9)
    assert np.array_equal(s_ref > 0, G.inside_reference(p, grid.a, grid.b))


def _random_discs(n=300, seed=4):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (n, 2))
    r = rng.uniform(0.02, 0.05, n)
    pi, pj, _ = pairs_within_gap(x, r, 0.02)
    return x, r, pi, pj, rng


def test_separate_kernel_matches_reference():
    x, r, pi, pj, _ = _random_discs()
    want, big_ref = start.separate_reference(x, r, pi, pj, 1.2)
    got = x.copy()
    big = start.separate_kernel(got, r, pi, pj, 1.2)
    np.testing.assert_allclose(got, want, atol=1e-14)
    assert big == pytest.approx(big_ref, abs=1e-14)


def test_regular_triangulation_of_a_lattice():
    from dem.lattice import hexagonal_lattice
    x = hexagonal_lattice(12, 12, 0.01) + np.random.default_rng(0).uniform(-1e-5, 1e-5, (144, 2))
    tri = P.regular_triangles(x, np.full(144, 0.01))
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    length = np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1)
    interior = np.count_nonzero(np.abs(length - 0.02) < 1e-4)
    assert interior >= 0.95 * (3 * 144 - 3 * 12 - 3 * 12)


def test_direction_peak_ratio_sees_six_fold_order():
    from dem.packing.quality import direction_peak_ratio
    t = np.linspace(0, np.pi, 3, endpoint=False)
    hexagonal = np.column_stack([np.cos(t), np.sin(t)])
    assert fabric_anisotropy(hexagonal) < 1e-12                # invisible to the fabric tensor
    assert direction_peak_ratio(np.repeat(hexagonal, 100, axis=0)) == pytest.approx(12.0)
    a = np.random.default_rng(0).uniform(0, np.pi, 20000)
    assert direction_peak_ratio(np.column_stack([np.cos(a), np.sin(a)])) < 1.1


def test_fabric_anisotropy():
    t = np.linspace(0, np.pi, 6, endpoint=False)
    assert fabric_anisotropy(np.column_stack([np.cos(t), np.sin(t)])) < 1e-12
    assert fabric_anisotropy(np.array([[1.0, 0.0], [1.0, 0.0]])) == pytest.approx(1.0)


def test_quality_warnings_silent_on_a_good_packing(small_square):
    from coupling.commands.pack import quality_warnings
    assert quality_warnings(small_square[2], 0.25) == []


def test_quality_warnings_name_what_a_near_monodisperse_request_spoils():
    """cv = 0.05 crystallises: the report must say so rather than pass it on silently."""
    from coupling.commands.pack import quality_warnings
    loops = square(0.4)
    x, r = P.pack(loops, 0.005, 0.05, seed=1)
    warnings = " | ".join(quality_warnings(packing_statistics(x, r, loops), 0.05))
    assert "coordination_number" in warnings and "porosity" in warnings


def test_start_lattice_leaves_no_hole_in_a_tall_zone():
    """Voronoi grains larger than their patch once left a hole of ~10 radii at a wall (5 m x 20 m, seed 3):
    the fit then tore a fan of discs off tangency (coordination 2-4 there, 5.75 overall)."""
    from scipy.spatial import cKDTree
    loops = G.prepare_loops([np.array([[-2.5, -40], [2.5, -40], [2.5, -20], [-2.5, -20]], float)])
    grid = P.BoundaryGrid(loops, 3.0 * 0.06 * 2.2)
    n = 7400
    x = start.grain_lattice(loops, grid, n, np.random.default_rng(3))
    h = np.sqrt(2.0 * 100.0 / (np.sqrt(3.0) * n))
    gx, gy = np.meshgrid(np.linspace(-2.5 + h, 2.5 - h, 40), np.linspace(-40 + h, -20 - h, 160))
    gap, _ = cKDTree(x).query(np.column_stack([gx.ravel(), gy.ravel()]))
    assert gap.max() <= 1.3 * h
    loops = [loops[0]]
    xp, rp = P.pack(loops, 0.06, 0.25, seed=3)
    assert packing_statistics(xp, rp, loops)["coordination_number"] >= 5.8
