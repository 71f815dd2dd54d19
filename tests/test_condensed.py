"""The rock condensed onto the zone's interface (fem.condense_rock) against direct solves of the rock.

``FarField.rock_solution`` (the rock alone on its supports, loaded at the interface nodes; its own
solve, tested by the hand-over's round trip) is linear in the load: the difference of two of its
solves is the rock's response to the difference of the forces. The condensed stiffness must map
that response's interface displacement back to the forces, and the condensed rock's displacement
must be the solve's everywhere.
"""
import numpy as np
import pytest

from fem import FarField, tunnel_mesh
from fem.condensed import condense_rock


@pytest.fixture(scope="module", params=[1, 2])
def farfield(request, tmp_path_factory):
    path = tunnel_mesh(tmp_path_factory.mktemp("m") / "t.msh", width=30, height=30, depth=20, radius=1.0,
                       ring=1.0, core="dem", h_fine=0.6, h_coarse=4.0)
    return FarField.from_msh(path, E=10e9, nu=0.2, density=2600.0, load="gravity", dem_group="dem",
                             order=request.param)


def response(ff, ids, forces):
    """The rock's displacement DOFs under ``forces`` at nodes ``ids``, its own weight subtracted."""
    loaded, unloaded = ff.rock_solution(ids, forces), ff.rock_solution(ids, np.zeros_like(forces))
    return loaded.u - unloaded.u


def test_the_condensed_stiffness_maps_the_rocks_response_back_to_the_load(farfield):
    ff = farfield
    ids, _ = ff.interface_nodes()
    c = condense_rock(ff, ids)
    f = np.random.default_rng(0).normal(0.0, 1e5, (len(ids), 2))          # N/m at each node
    du = response(ff, ids, f)
    du_nodes = du[ff.node_dofs(ids, c.basis)]
    free = ~c.held
    back = (c.stiffness @ np.where(c.held, 0.0, du_nodes).ravel()).reshape(-1, 2)
    assert np.abs(back - f)[free].max() <= 1e-9 * np.abs(f).max()
    # the rest of the rock moves as the solve says
    full = c.displacement(du_nodes)
    assert np.abs(full - du).max() <= 1e-9 * np.abs(du).max()
    # symmetric, positive definite on the free DOFs (the rock is held: no rigid motion)
    s = c.stiffness[np.ix_(free.ravel(), free.ravel())]
    assert np.allclose(s, s.T, rtol=0, atol=1e-12 * np.abs(s).max())
    assert np.linalg.eigvalsh(s).min() > 0.0
