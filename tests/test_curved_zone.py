"""A far-field zone whose FE boundary approximates a curve is packed to the curve (second-order meshes,
``[farfield] zone_outline = "curve"``).

The geometry is a disc of radius 1 m in a rock block, its circle meshed coarsely
(13 edges, sagitta 29 mm); the reference is the circle itself.
"""
import numpy as np
import pytest

from _meshes import disc_zone
from coupling import load_state, run_scene
from coupling.scene import load_scene
from fem import FarField
from fem.mesh import read_msh

MATERIAL = {"E": 16.5e9, "nu": 0.19, "density": 2600.0}
SAGITTA = 1.0 - np.cos(np.pi / 13)          # of a 1 m circle in 13 chords (29 mm)


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("curved")
    return {order: disc_zone(d / f"disc{order}.msh", order=order) for order in (1, 2)}


def _farfield(path):
    return FarField(read_msh(path), MATERIAL["E"], MATERIAL["nu"], MATERIAL["density"], load="uniform",
                    stress=(-3e6, -5e6, 0.0))


def test_second_order_mesh_keeps_its_curved_edges(meshes):
    p1, p2 = read_msh(meshes[1]), read_msh(meshes[2])
    assert len(p1.curved) == 0
    assert len(p2.curved) == 13                 # the circle's edges (the block's are straight)
    mid = p2.curved_mid
    on_circle = np.abs(np.linalg.norm(mid, axis=1) - 1.0) < 1e-6
    assert on_circle.all()
    # the corner nodes are the same as the first-order mesh's: the finite elements do not change
    assert np.allclose(np.sort(p1.p, axis=0), np.sort(p2.p, axis=0))


def test_outline_follows_the_curve_and_the_boundary_its_chords(meshes):
    ff1, ff2 = _farfield(meshes[1]), _farfield(meshes[2])
    chords = ff2.dem_boundary()[0]
    mids = 0.5 * (chords + np.roll(chords, -1, axis=0))
    assert np.max(1.0 - np.linalg.norm(mids, axis=1)) == pytest.approx(SAGITTA, rel=0.05)
    curve = ff2.dem_outline()[0]
    assert len(curve) == 8 * len(chords)
    assert np.max(np.abs(np.linalg.norm(curve, axis=1) - 1.0)) < SAGITTA / 50
    assert np.array_equal(ff1.dem_outline()[0], ff1.dem_boundary()[0])      # first order: the polygon


def _scene(path, seed=1, outline="curve"):
    return load_scene({"name": "curved", "material": dict(MATERIAL),
                       "virgin_stress": {"kind": "uniform", "sxx": -3e6, "syy": -5e6, "sxy": 0.0},
                       "farfield": {"mesh": str(path), "load": "uniform", "zone_outline": outline},
                       "particles": {"mean_radius": 0.01, "cv": 0.25, "seed": seed},
                       "install": {"strategy": "static"}, "output": {"vtk": False}})


def test_a_second_order_zone_is_packed_to_the_circle(meshes, tmp_path):
    """The boundary discs touch the circle (not the chords, 2.9 r away at mid-edge), the zone meets its
    target and the hand-over balances."""
    rep = run_scene(_scene(meshes[2]), out=tmp_path / "p2", progress=False).report
    assert rep["converged"] and rep["field_error"]["rms"] <= 0.04    # seeds 1-3: 1.2-3.1 %
    assert rep["handover"]["force_balance_error"]["resultant"] < 1e-6
    st = load_state(tmp_path / "p2")
    a, b = st.assembly, st.boundary
    outer = np.linalg.norm(a.x[b], axis=1) + a.r[b]
    assert np.max(np.abs(outer - 1.0)) < 0.1 * 0.01                     # tangent to the circle
    # the same zone as the finite elements see it (the default, and all a first-order mesh has) follows
    # the chords
    for order, outline in ((2, "mesh"), (1, "curve")):
        rep1 = run_scene(_scene(meshes[order], outline=outline), out=tmp_path / f"{order}{outline}",
                         progress=False).report
        st1 = load_state(tmp_path / f"{order}{outline}")
        outer1 = np.linalg.norm(st1.assembly.x[st1.boundary], axis=1) + st1.assembly.r[st1.boundary]
        assert rep1["converged"] and np.max(1.0 - outer1) > 0.8 * SAGITTA


def test_zone_outline_is_refused_where_it_means_nothing(tmp_path):
    from coupling.scene import SceneError
    base = {"name": "t", "material": dict(MATERIAL), "particles": {"mean_radius": 0.05},
            "virgin_stress": {"kind": "uniform", "sxx": -1e6, "syy": -1e6}}
    with pytest.raises(SceneError, match="farfield.zone_outline"):
        load_scene({**base, "domain": {"polygon": [[0, 0], [1, 0], [1, 1], [0, 1]]},
                    "farfield": {"mesh": "m.msh", "zone_outline": "curve"}})
    with pytest.raises(SceneError, match="farfield.zone_outline"):
        load_scene({**base, "farfield": {"mesh": "m.msh", "zone_outline": "spline"}})
