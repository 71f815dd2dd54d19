"""dem.packing.repair: Apollonius circles against closed forms; holes refilled; loose discs re-seated."""
import numpy as np
import pytest

from dem.packing.boundary import BoundaryGrid
from dem.packing.repair import contact_counts, fill_holes, reseat, tangent_circles
from geometry import prepare_loops

BOX = [np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [-1.0, 1.0]])]


def grid():
    return BoundaryGrid(prepare_loops(BOX), 0.3)


def test_circle_inscribed_between_three_equal_discs():
    R, g = 0.05, 0.004
    side = 2 * R + g
    x = np.array([[0.0, 0.3], [side, 0.3], [0.5 * side, 0.3 + side * np.sqrt(3) / 2]])
    r = np.full(3, R)
    c, rho, ok = tangent_circles(x, r, grid(), np.array([[0, 1, 2]]), x.mean(axis=0)[None] + 0.003, [0.01])
    assert ok[0]
    assert rho[0] == pytest.approx(side / np.sqrt(3) - R, rel=1e-9)
    assert np.allclose(c[0], x.mean(axis=0), atol=1e-9)


def test_circle_tangent_to_wall_and_two_discs():
    R, d = 0.05, 0.07                         # discs on the wall y = 0 at x = +-d
    x = np.array([[-d, R], [d, R]])
    c, rho, ok = tangent_circles(x, np.full(2, R), grid(), np.array([[-1, 0, 1]]), [[0.001, 0.01]], [0.01])
    assert ok[0]
    assert rho[0] == pytest.approx(d**2 / (4 * R), rel=1e-9)       # |c - x_k| = R + rho with c = (0, rho)
    assert np.allclose(c[0], [0.0, rho[0]], atol=1e-9)


def hexagonal(n=9, R=0.04):
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    x = np.column_stack([(i + 0.5 * (j % 2)).ravel() * 2 * R - 0.4, j.ravel() * np.sqrt(3) * R + 0.2])
    return x, np.full(len(x), R)


def inner(x, y, margin):
    """Points deeper than ``margin`` inside the bounding box of ``y`` (the patch's notched rim excluded)."""
    return np.all((x > y.min(0) + margin) & (x < y.max(0) - margin), axis=1)


def test_a_missing_disc_is_put_back_where_it_was():
    x, r = hexagonal()
    k = 40                                    # an interior disc
    lo, hi = 0.3 * r[0], 2.2 * r[0]
    x2, r2 = fill_holes(np.delete(x, k, 0), np.delete(r, k), grid(), lo, hi, 0.2 * lo)
    new = np.arange(len(r) - 1, len(r2))
    new = new[inner(x2[new], x, 2.5 * r[0])]
    assert len(new) == 1                      # the notches of the patch's rim may take discs; inside, one
    assert np.allclose(x2[new[0]], x[k], atol=1e-9) and r2[new[0]] == pytest.approx(r[k], rel=1e-9)


def test_an_ordinary_interstice_is_left_empty():
    x, r = hexagonal()
    x2, r2 = fill_holes(x, r, grid(), 0.3 * r[0], 2.2 * r[0], 0.06 * r[0])
    assert not np.any(inner(x2[len(r):], x, 2.5 * r[0]))


def test_a_shrunk_disc_is_reseated_onto_three_supports():
    x, r = hexagonal()
    k = 40
    x, r = x.copy(), r.copy()
    r[k] *= 0.6                               # loose in its cage: no neighbour within tolerance
    x[k] += [0.004, -0.002]
    lo, hi = 0.3 * 0.04, 2.2 * 0.04
    tol = 0.2 * lo
    assert contact_counts(x, r, grid(), tol)[k] < 3
    moved = reseat(x, r, grid(), lo, hi, tol)
    assert moved >= 1
    assert contact_counts(x, r, grid(), tol)[k] >= 3
    gap = np.linalg.norm(np.delete(x, k, 0) - x[k], axis=1) - np.delete(r, k) - r[k]
    assert gap.min() >= -0.02 * lo - 1e-12             # touches, does not overlap
