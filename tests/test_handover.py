"""The hand-over: maps both ways, the force balance against the consistent nodal forces, the round trip,
the files and their loader."""
import json

import numpy as np
import pytest

from coupling import run_scene
from coupling.physics import handover
from coupling.physics.handover import FORCE_BALANCE_BOUNDS
from _scenes import small_tunnel


@pytest.fixture(scope="module")
def tunnel_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tunnel") / "out"
    report = run_scene(small_tunnel("dem"), out=out, progress=False).report
    return out, report


def test_maps_are_transposes_and_keep_resultants(tunnel_run):
    """to_nodes = N^T and to_particles = N: the work of particle forces on nodal displacements is the same
    both ways; forces keep their resultant (partition of unity); a linear nodal field reaches the
    particles' projections exactly."""
    h = handover.load(tunnel_run[0])
    rng = np.random.default_rng(0)
    f = rng.normal(size=(len(h.particle_ids), 2))
    u = rng.normal(size=(len(h.node_ids), 2))
    assert np.sum(h.to_nodes(f) * u) == pytest.approx(np.sum(f * h.to_particles(u)), rel=1e-12)
    assert np.allclose(h.to_nodes(f).sum(axis=0), f.sum(axis=0), rtol=1e-12, atol=1e-12)
    a = np.array([[2.0, -1.0], [0.5, 3.0]])
    lin = h.node_xy @ a.T + [0.1, -0.2]
    ends = h.node_xy[h.particle_nodes[:, [0, -1]]]                  # (m, 2 ends, 2)
    proj = ends[:, 0] + h.particle_s[:, None] * (ends[:, 1] - ends[:, 0])
    assert np.allclose(h.to_particles(lin), proj @ a.T + [0.1, -0.2], atol=1e-12)


def test_force_balance_and_round_trip_within_the_bounds(tunnel_run):
    out, report = tunnel_run
    ho = report["handover"]
    assert ho["interfaces"] == ["rock"]
    assert ho["force_balance_error"]["resultant"] <= FORCE_BALANCE_BOUNDS["resultant"]
    assert ho["force_balance_error"]["nodal_rms"] <= FORCE_BALANCE_BOUNDS["nodal_rms"]
    assert ho["round_trip"]["max"] <= 0.01
    h = handover.load(out)
    # the figures follow from the files, by the definitions of docs/formats.md
    d = h.node_force_dem - h.node_force_fe
    size = np.linalg.norm(h.node_force_fe, axis=1)
    assert ho["force_balance_error"]["resultant"] == pytest.approx(np.linalg.norm(d.sum(0)) / size.sum())
    assert ho["force_balance_error"]["nodal_rms"] == pytest.approx(
        np.sqrt(np.mean(np.sum(d**2, axis=1))) / size.mean())
    # the zone's weight: the rock holds it up (sum of sigma n over the boundary = +rho g A), and so does the
    # DEM's support
    corners = h.node_xy[0::2]                                       # P2, one loop: corner, mid, corner, ...
    area = 0.5 * abs(np.dot(corners[:, 0], np.roll(corners[:, 1], -1)) - np.dot(np.roll(corners[:, 0], -1),
                                                                               corners[:, 1]))
    assert h.node_force_fe[:, 1].sum() == pytest.approx(2600.0 * 9.81 * area, rel=1e-9)
    assert h.reaction[:, 1].sum() == pytest.approx(h.node_force_fe[:, 1].sum(), rel=0.005)


def test_consistent_forces_give_the_virgin_field_back(tunnel_run):
    """Round trip with the FE's own consistent nodal forces: the far field does not move (exact)."""
    from coupling.physics.target import build_target
    from coupling.scene import load_scene
    ff = build_target(load_scene(small_tunnel("dem"))).farfield
    h = handover.load(tunnel_run[0])
    h.node_force_dem = h.node_force_fe.copy()
    assert handover.round_trip(ff, h)["max"] < 1e-10


def test_handover_files_read_with_numpy_and_json_alone(tunnel_run):
    out = tunnel_run[0]
    meta = json.loads((out / "handover.json").read_text())
    assert meta["schema"] == handover.SCHEMA and set(meta["arrays"]) == set(handover.ARRAYS)
    with np.load(out / "handover.npz") as z:
        assert set(z.files) == set(handover.ARRAYS)
        assert np.allclose(z["weights"].sum(axis=1), 1.0)


def test_loader_names_the_file_and_key(tunnel_run, tmp_path):
    out = tunnel_run[0]
    with pytest.raises(ValueError, match="handover.json"):
        handover.load(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "handover.json").write_text((out / "handover.json").read_text())
    with np.load(out / "handover.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["weights"] = arrays["weights"][:, :2]
    np.savez(bad / "handover.npz", **arrays)
    with pytest.raises(ValueError, match="weights"):
        handover.load(bad)
    del arrays["reaction"]
    np.savez(bad / "handover.npz", **arrays)
    with pytest.raises(ValueError, match="reaction"):
        handover.load(bad)


@pytest.mark.slow
def test_a_ring_around_a_continuum_core_hands_over_both_interfaces(tmp_path):
    """The zone as a ring (30 mean radii thick) about a tunnel core left in the FE model: interfaces
    rock and tunnel; the core floats once the zone is out, its rigid motion removed."""
    s = small_tunnel("continuum")
    s["farfield"]["tunnel"].update(ring=1.2, radius=1.5, h_fine=1.2)
    report = run_scene(s, out=tmp_path / "ring", progress=False).report
    ho = report["handover"]
    assert ho["interfaces"] == ["rock", "tunnel"]
    assert ho["force_balance_error"]["resultant"] <= FORCE_BALANCE_BOUNDS["resultant"]
    assert ho["force_balance_error"]["nodal_rms"] <= FORCE_BALANCE_BOUNDS["nodal_rms"]
    assert ho["round_trip"]["floating"] == 1 and ho["round_trip"]["max"] <= 0.01


@pytest.mark.slow
def test_a_users_mesh_with_an_opening_hands_over_the_rock_side_only(tmp_path):
    """A user's second-order model whose DEM zone holds an opening (a traction-free edge of the gravity
    solve): the particles there are not held (no reaction), and only the edges bordering the continuum
    are handed over, within the bounds."""
    from _meshes import sloping_model_with_opening
    from coupling.physics.zone import prepare_zone
    from coupling.scene.plan import plan_scene
    from coupling.scene import load_scene
    from coupling.physics.target import build_target
    msh = sloping_model_with_opening(tmp_path / "model.msh", order=2, h_min=3.0, h_max=5.0)
    scene = {"material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0}, "virgin_stress": {"kind": "farfield"},
             "farfield": {"mesh": str(msh), "load": "gravity", "dem_group": "dem"},
             "domain": {"fixed_point": [0.0, -12.0]}, "particles": {"mean_radius": 0.05},
             "damping": {"alpha": 0.7, "xi": 0.1}, "install": {"accuracy": 0.01}}
    sc = load_scene(scene)
    zone = prepare_zone(plan_scene(sc))
    near = np.hypot(zone.x_target[:, 0], zone.x_target[:, 1] + 12.0) < 2.6     # the square's sides: 5 m off
    rim = zone.boundary | zone.free_surface
    assert rim[near].sum() > 50 and zone.free_surface[near & rim].all() and not zone.boundary[near].any()
    assert not zone.free_surface[~near].any()
    report = run_scene(scene, out=tmp_path / "out", progress=False).report
    ho = report["handover"]
    assert ho["interfaces"] == ["ground"]
    assert ho["force_balance_error"]["resultant"] <= FORCE_BALANCE_BOUNDS["resultant"]
    assert ho["force_balance_error"]["nodal_rms"] <= FORCE_BALANCE_BOUNDS["nodal_rms"]
    h = handover.load(tmp_path / "out")
    assert np.all(np.hypot(h.node_xy[:, 0], h.node_xy[:, 1] + 12.0) > 4.9)             # no opening node
