"""Exact areas in dem.geometry and the polygons of geometry against closed forms, quadrature and identities."""
import numba
import numpy as np
import pytest
from scipy.integrate import quad

from _quadrature import circle_rectangle_quadrature
import geometry as polygons
from dem import geometry

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def star(m=23, seed=3):
    """A non-convex star-shaped polygon around (0.5, 0.5), counter-clockwise."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * np.pi, m))
    rho = np.where(np.arange(m) % 2 == 0, 0.45, 0.18) * rng.uniform(0.8, 1.0, m)
    return np.column_stack([0.5 + rho * np.cos(t), 0.5 + rho * np.sin(t)])


def chord_quadrature(cx, cy, R, lo, hi):
    """Area of disc(c, R) ∩ the band lo(x) <= y <= hi(x) by 1-D quadrature.

    ``lo``, ``hi`` are callables; the integrand is the clipped chord length.
    """
    def length(x):
        h = np.sqrt(max(R * R - (x - cx) ** 2, 0.0))
        return max(0.0, min(hi(x), cy + h) - max(lo(x), cy - h))
    return quad(length, cx - R, cx + R, limit=400, epsabs=1e-14, epsrel=1e-12)[0]




# ------------------------------------------------------------- polygons
def test_polygon_area_sign_and_value():
    assert polygons.polygon_area(SQUARE) == pytest.approx(1.0)
    assert polygons.polygon_area(SQUARE[::-1]) == pytest.approx(-1.0)
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    assert polygons.polygon_area(ell) == pytest.approx(3.0)
    # a regular 1000-gon inscribed in the unit circle: (m/2) sin(2 pi/m)
    t = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    poly = np.column_stack([np.cos(t), np.sin(t)])
    assert polygons.polygon_area(poly) == pytest.approx(500 * np.sin(2 * np.pi / 1000), rel=1e-13)


# --------------------------------------------------------------- lenses
def test_lens_one_inside_the_other():
    assert geometry.lens_area(0.3, 1.0, 0.5) == pytest.approx(np.pi * 0.25, rel=1e-14)
    assert geometry.lens_area(0.3, 0.5, 1.0) == pytest.approx(np.pi * 0.25, rel=1e-14)
    assert geometry.lens_area(0.0, 0.7, 0.7) == pytest.approx(np.pi * 0.49, rel=1e-14)
    # internally touching
    assert geometry.lens_area(0.5, 1.0, 0.5) == pytest.approx(np.pi * 0.25, rel=1e-14)


def test_lens_disjoint_and_touching():
    np.testing.assert_array_equal(geometry.lens_area([1.5, 1.5000001, 7.0], 1.0, 0.5), 0.0)
    # continuity just inside touching: tiny but positive
    a = geometry.lens_area(1.5 - 1e-6, 1.0, 0.5)
    assert 0.0 < a < 1e-8


def test_lens_equal_circles_at_d_equals_r():
    # two segments of height r/2: each r^2 acos(1/2) - (r/2) sqrt(r^2 - r^2/4)
    r = 1.7
    segment = r**2 * np.arccos(0.5) - 0.5 * r * np.sqrt(r**2 - r**2 / 4)
    expected = 2 * segment  # = (2 pi/3 - sqrt(3)/2) r^2
    assert expected == pytest.approx((2 * np.pi / 3 - np.sqrt(3) / 2) * r**2, rel=1e-14)
    assert geometry.lens_area(r, r, r) == pytest.approx(expected, rel=1e-13)


def test_lens_symmetry_and_broadcasting():
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 3, (50, 1))
    r1 = rng.uniform(0.1, 1.5, (1, 40))
    r2 = rng.uniform(0.1, 1.5, (50, 40))
    a = geometry.lens_area(d, r1, r2)
    assert a.shape == (50, 40)
    np.testing.assert_allclose(a, geometry.lens_area(d, r2, r1), rtol=1e-12, atol=1e-14)
    assert np.all(a >= 0) and np.all(a <= np.pi * np.minimum(r1, r2) ** 2 * (1 + 1e-14))


@pytest.mark.parametrize("d, r1, r2", [(0.9, 1.0, 0.4), (1.2, 1.0, 0.6), (0.3, 0.5, 0.45),
                                       (1.99, 1.0, 1.0)])
def test_lens_against_quadrature(d, r1, r2):
    # disc 2 centred at (d, 0): clip its chords to disc 1's chord at each x
    def lo(x):
        return -np.sqrt(max(r1 * r1 - x * x, 0.0))

    def hi(x):
        return np.sqrt(max(r1 * r1 - x * x, 0.0)) if abs(x) <= r1 else -1.0
    expected = chord_quadrature(d, 0.0, r2, lo, hi)
    assert geometry.lens_area(d, r1, r2) == pytest.approx(expected, rel=1e-9)


# ------------------------------------------------------ circle ∩ polygon
def test_circle_well_inside_square():
    a = geometry.circle_polygon_area([[0.5, 0.5], [0.3, 0.6]], 0.2, SQUARE)
    np.testing.assert_allclose(a, np.pi * 0.04, rtol=1e-13)


def test_circle_at_corner_and_edge_midpoint():
    R = 0.3
    a = geometry.circle_polygon_area([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0], [1.0, 0.5]], R, SQUARE)
    np.testing.assert_allclose(a, np.pi * R**2 * np.array([0.25, 0.25, 0.5, 0.5]), rtol=1e-13)


def test_circle_containing_the_square():
    a = geometry.circle_polygon_area([[0.5, 0.5], [0.2, 0.9]], [0.75, 3.0], SQUARE)
    np.testing.assert_allclose(a, 1.0, rtol=1e-13)


def test_circular_segment_cut_by_one_edge():
    R, h = 0.3, 0.2   # centre 0.2 below the top edge; no other edge within reach
    segment = R**2 * np.arccos(h / R) - h * np.sqrt(R**2 - h**2)
    a = geometry.circle_polygon_area([[0.5, 1.0 - h], [0.5, 1.0 + h]], R, SQUARE)
    np.testing.assert_allclose(a, [np.pi * R**2 - segment, segment], rtol=1e-13)


def test_circle_outside_polygon_is_zero():
    a = geometry.circle_polygon_area([[2.0, 2.0], [1.5, 0.5]], [0.5, 0.5], SQUARE)
    np.testing.assert_allclose(a, 0.0, atol=1e-15)


def test_orientation_independence():
    rng = np.random.default_rng(1)
    c = rng.uniform(-0.2, 1.2, (40, 2))
    R = rng.uniform(0.05, 0.8, 40)
    poly = star()
    np.testing.assert_allclose(geometry.circle_polygon_area(c, R, poly),
                               geometry.circle_polygon_area(c, R, poly[::-1]),
                               rtol=1e-12, atol=1e-15)


def test_circle_rectangle_against_quadrature():
    rng = np.random.default_rng(2)
    x0, x1, y0, y1 = -0.3, 1.1, 0.2, 0.9
    rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c = rng.uniform(-0.6, 1.4, (25, 2))
    R = rng.uniform(0.05, 1.0, 25)
    expected = [circle_rectangle_quadrature(ci, Ri, x0, x1, y0, y1) for ci, Ri in zip(c, R)]
    np.testing.assert_allclose(geometry.circle_polygon_area(c, R, rect), expected,
                               rtol=1e-9, atol=1e-13)


def test_area_is_additive_over_a_split_polygon():
    # an L shape is two rectangles sharing an edge: the areas must add up
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    low = np.array([[0, 0], [2, 0], [2, 1], [0, 1]], dtype=float)
    up = np.array([[0, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    rng = np.random.default_rng(4)
    c = rng.uniform(-0.5, 2.5, (60, 2))
    R = rng.uniform(0.1, 1.5, 60)
    np.testing.assert_allclose(geometry.circle_polygon_area(c, R, ell),
                               geometry.circle_polygon_area(c, R, low)
                               + geometry.circle_polygon_area(c, R, up),
                               rtol=1e-12, atol=1e-14)


def test_large_circle_recovers_polygon_area():
    poly = star()
    a = geometry.circle_polygon_area([0.5, 0.5], 10.0, poly)
    assert a[0] == pytest.approx(abs(polygons.polygon_area(poly)), rel=1e-13)


def test_domain_with_hole():
    hole = np.array([[0.4, 0.4], [0.4, 0.6], [0.6, 0.6], [0.6, 0.4]])   # clockwise, on purpose
    loops = [SQUARE, hole]
    c = np.array([[0.5, 0.5], [0.5, 0.5], [0.1, 0.1], [0.4, 0.5]])
    R = np.array([0.35, 0.05, 0.05, 0.08])
    a = geometry.circle_domain_area(c, R, loops)
    expected = [np.pi * 0.35**2 - 0.04,     # contains the hole, inside the square
                0.0,                         # inside the hole
                np.pi * 0.05**2,             # away from the hole
                0.5 * np.pi * 0.08**2]       # centred on the hole's edge
    np.testing.assert_allclose(a, expected, rtol=1e-13, atol=1e-16)
    assert polygons.domain_area(loops) == pytest.approx(0.96)


def test_kernel_matches_reference():
    rng = np.random.default_rng(5)
    poly = star(41, seed=7)
    c = rng.uniform(-0.2, 1.2, (300, 2))
    R = rng.uniform(0.0, 0.7, 300)
    R[:3] = 0.0
    got = geometry.circle_polygon_area_kernel(c, R, poly)
    ref = geometry.circle_polygon_area_reference(c, R, poly)
    scale = np.pi * R**2
    assert np.all(np.abs(got - ref) <= 1e-12 * scale + 1e-300)
    assert np.all(got <= scale * (1 + 1e-13))


def test_kernel_identical_for_any_thread_count():
    rng = np.random.default_rng(6)
    c = rng.uniform(-0.2, 1.2, (2000, 2))
    R = rng.uniform(0.01, 0.7, 2000)
    poly = star(61)
    nthreads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = geometry.circle_polygon_area_kernel(c, R, poly)
    finally:
        numba.set_num_threads(nthreads)
    np.testing.assert_array_equal(one, geometry.circle_polygon_area_kernel(c, R, poly))


def test_bad_input_raises():
    with pytest.raises(ValueError, match="poly"):
        geometry.circle_polygon_area([[0, 0]], 1.0, SQUARE[:2])
    with pytest.raises(ValueError, match="radius"):
        geometry.circle_polygon_area([[0, 0], [1, 1]], [1.0, 2.0, 3.0], SQUARE)


# ---------------------------------------------------- points, distances
def test_point_in_domain_with_hole():
    hole = np.array([[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]])
    pts = np.array([[0.5, 0.5], [0.2, 0.5], [0.9, 0.95], [1.2, 0.5], [-0.1, 0.5], [0.5, 0.7]])
    np.testing.assert_array_equal(polygons.points_in_domain(pts, [SQUARE, hole]),
                                  [False, True, True, False, False, True])
    # non-convex: inside the star versus a Monte-Carlo-free check via its area
    poly = star()
    g = (np.arange(400) + 0.5) / 400
    X, Y = np.meshgrid(g, g)
    inside = polygons.points_in_domain(np.column_stack([X.ravel(), Y.ravel()]), [poly])
    assert inside.mean() == pytest.approx(polygons.polygon_area(poly), rel=5e-3)


def test_boundary_distance():
    hole = np.array([[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]])
    pts = np.array([[0.5, 0.5], [0.1, 0.5], [0.5, 0.3], [1.3, 1.4]])
    np.testing.assert_allclose(polygons.boundary_distance(pts, [SQUARE, hole]),
                               [0.1, 0.1, 0.1, 0.5], rtol=1e-14)
