"""Thin zones: wall rows (dem.packing.rows) and rings 15-30 mean radii thick against their target.

A ring under a uniform virgin stress has the target everywhere (no reference
solve needed): the installed zone's RVE stresses must meet it, and its bonds
must have no preferred orientation relative to the ring (the fit once left
a thin ring with bonds along it closed and across it open).
"""
import numpy as np
import pytest

from coupling import load_state, run_scene
from coupling.scene import load_scene
from dem.packing import pack, prepare_loops
from dem.packing.rows import MIN_SPACING, offset_path, pick_along, row_depth, thin_out, wall_rows

MATERIAL = {"E": 16.5e9, "nu": 0.19, "density": 2600.0}


def ring(outer, inner, m=400):
    t = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    c = np.column_stack([np.cos(t), np.sin(t)])
    return [outer * c, inner * c[::-1]]


# ------------------------------------------------------------------ the rows
def test_offset_path_of_a_square_lies_at_its_depth():
    """Every offset point of a square is d from the edge it came from; only the convex corners overshoot."""
    sq = prepare_loops([np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])])[0]
    p, n = offset_path(sq, 0.1, 0.01)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    wall = p - 0.1 * n                              # back onto the boundary
    on_edge = np.min(np.abs(np.column_stack([wall, 1.0 - wall])), axis=1)
    assert np.max(on_edge) < 1e-12
    inside = np.all((p > 0.1 - 1e-12) & (p < 0.9 + 1e-12), axis=1)
    assert inside.mean() > 0.7                      # the rest crosses the other wall's offset at a corner


def test_offset_path_round_a_reflex_vertex_is_an_arc():
    """A hole's vertices are reflex seen from the zone: the offset turns round them at radius d."""
    hole = prepare_loops([np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]),
                          np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])])[1]
    p, _ = offset_path(hole, 0.2, 0.005)
    dist = np.min(np.linalg.norm(p[:, None, :] - hole[None], axis=2), axis=1)
    edge = np.maximum(np.maximum(-p[:, 0], p[:, 0] - 1.0), np.maximum(-p[:, 1], p[:, 1] - 1.0))
    # distance to the square hole: along an edge the outward offset, round a corner the vertex distance
    d_true = np.where(np.sum((p < 0) | (p > 1), axis=1) == 2, dist, edge)
    assert np.allclose(d_true, 0.2, atol=1e-9)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert steps.max() < 0.0051                     # no jump at the corners


def test_pick_along_a_closed_row_spaces_it_evenly():
    t = np.linspace(0.0, 2.0 * np.pi, 5000, endpoint=False)
    path = np.column_stack([np.cos(t), np.sin(t)])
    idx = pick_along(path, np.ones(len(path), bool), 0.1, 0.0)
    assert len(idx) == int(2 * np.pi / 0.1)
    gaps = np.linalg.norm(np.diff(path[np.append(idx, idx[0])], axis=0), axis=1)
    assert np.ptp(gaps) < 2.5e-3 and gaps.min() >= 0.1 * (1 - 2e-3)


def test_pick_along_restarts_on_each_kept_stretch():
    x = np.linspace(0.0, 10.0, 1001)
    path = np.column_stack([x, np.zeros_like(x)])
    ok = (x < 3.05) | (x > 6.95)
    idx = pick_along(path, ok, 1.0, 0.5)
    second = x[ok & (x > 5.0)][0]                 # the second stretch's first point (6.96)
    assert np.allclose(x[idx], [0.5, 1.5, 2.5, second + 0.5, second + 1.5, second + 2.5], atol=0.011)


def test_wall_rows_fill_a_thin_strip_and_leave_a_wide_square_to_the_lattice():
    h = 0.02
    strip = prepare_loops([np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 0.15], [0.0, 0.15]])])
    pts = thin_out(wall_rows(strip, h), MIN_SPACING * h)
    inner = pts[(pts[:, 0] > 0.2) & (pts[:, 0] < 1.8)]
    # rows at the lattice's depths from both walls, a hexagonal density across the whole strip
    assert len(inner) == pytest.approx(1.6 * 0.15 / (np.sqrt(3) / 2 * h * h), rel=0.12)
    ys = np.sort(np.unique(np.round(inner[:, 1], 6)))
    assert ys[0] == pytest.approx(row_depth(1, h)) and ys[-1] == pytest.approx(0.15 - row_depth(1, h))
    d, _ = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(pts).query(pts, k=2)
    assert d[:, 1].min() >= MIN_SPACING * h * (1 - 1e-9)
    square = prepare_loops([np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])])
    assert sum(len(b) for b in wall_rows(square, h)) == 0            # no wall faces another: the lattice
    # a 20 degree wedge: its two walls face each other near the tip, and only there
    wedge = prepare_loops([np.array([[0.0, 0.0], [1.0, 0.0], [np.cos(0.35), np.sin(0.35)]])])
    tip = np.vstack(wall_rows(wedge, h))
    width = 2.0 * np.linalg.norm(tip, axis=1) * np.tan(0.175)          # the wedge's width there
    assert len(tip) > 50 and width.max() < 2.0 * (row_depth(8, h) + h) * 1.05


# ------------------------------------------------------------ rings installed
def _ring_scene(outer, inner, seed, stress, rve_factor=4.0):
    polygon, hole = (lp.tolist() for lp in ring(outer, inner))
    return load_scene({"name": "ring", "material": dict(MATERIAL), "virgin_stress": stress,
                       "domain": {"polygon": polygon, "holes": [hole], "fixed_point": [0.0, 0.0]},
                       "particles": {"mean_radius": 0.01, "cv": 0.25, "seed": seed},
                       "install": {"strategy": "static", "rve_factor": rve_factor}, "output": {"vtk": False}})


def _radial_fabric(folder):
    """<n_r n_r> of the bonds' directions in the ring's polar frame (isotropic: 0.5)."""
    a = load_state(folder).assembly
    b = a.state == 1
    d = a.x[a.pj[b]] - a.x[a.pi[b]]
    mid = 0.5 * (a.x[a.pj[b]] + a.x[a.pi[b]])
    cos = np.sum(d * mid, axis=1) / (np.linalg.norm(d, axis=1) * np.linalg.norm(mid, axis=1))
    return float(np.mean(cos ** 2))


UNIFORM = {"kind": "uniform", "sxx": -3e6, "syy": -5e6, "sxy": 0.0}


@pytest.mark.parametrize("inner, stress, rve_factor, bound", [
    (0.85, UNIFORM, 2.0, 0.05),                    # 15 r thick (seeds 1-6: 3.2-5.1 %, this seed 3.2 %)
    (0.85, {"kind": "geostatic", "surface_y": 30.0, "K0": 0.6}, 2.0, 0.05),   # in a gradient
    (0.70, UNIFORM, 4.0, 0.05),                    # 30 r thick, the default RVE (seeds 1-6: 1.4-3.6 %)
])
def test_a_thin_ring_meets_its_target(tmp_path, inner, stress, rve_factor, bound):
    """Rings 15 and 30 mean radii thick: the field error of the RVE stresses against the target, and
    bonds with no preferred direction relative to the ring (15 r thick: 0.44 before the wall rows)."""
    rep = run_scene(_ring_scene(1.0, inner, 1, stress, rve_factor), out=tmp_path / "ring", progress=False).report
    assert rep["converged"]
    assert rep["field_error"]["n_interior"] > 500
    assert rep["field_error"]["rms"] <= bound
    assert abs(_radial_fabric(tmp_path / "ring") - 0.5) <= 0.03


def test_wall_rows_keep_the_requested_radii():
    """A 15 r ring packed from rows has the requested mean radius and CV (rows set the count, not the fit)."""
    x, r = pack(ring(1.0, 0.85), 0.01, 0.25, seed=2)
    assert r.mean() == pytest.approx(0.01, rel=0.04)
    assert r.std() / r.mean() == pytest.approx(0.25, abs=0.03)
