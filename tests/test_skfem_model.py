"""A user's scikit-fem model in memory: their mesh and solve (or stresses) as insitu's far field.

Checked against scikit-fem's own evaluation of the user's solve (the stress
reproduced to round-off), against the same model read from a .msh file
(the same installation, the same hand-over), and the hand-over's node ids
against the user's mesh.
"""
import numpy as np
import pytest
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, LinearForm, MeshTri, asm,
                   condense, solve)
from skfem.helpers import ddot, eye, sym_grad, trace

from fem import FarField, read_msh, tunnel_mesh, write_msh
from fem.elasticity import facets_of_edges

E, NU, RHO = 1.0e10, 0.2, 2600.0


@pytest.fixture(scope="module")
def user(tmp_path_factory):
    """A user's model: their MeshTri with subdomains and boundaries, their own P2 gravity solve."""
    folder = tmp_path_factory.mktemp("user")
    m0 = read_msh(tunnel_mesh(folder / "t.msh", width=30, height=30, depth=20, radius=1.0, ring=0.6, h_fine=1.2,
                              h_coarse=4.0, core="dem"))
    plain = MeshTri(m0.p.T, m0.t.T)
    mesh = plain.with_subdomains(dict(m0.surfaces)).with_boundaries(
        {k: facets_of_edges(plain, e) for k, e in m0.lines.items()})
    lam, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
    basis = Basis(mesh, ElementVector(ElementTriP2()))

    @BilinearForm
    def stiffness(u, v, w):
        e = sym_grad(u)
        return ddot(2 * mu * e + lam * eye(trace(e), 2), sym_grad(v))

    @LinearForm
    def weight(v, w):
        return -RHO * 9.81 * v[1]

    K, f = asm(stiffness, basis), asm(weight, basis)
    held = np.concatenate([basis.get_dofs("left").all("u^1"), basis.get_dofs("right").all("u^1"),
                           basis.get_dofs("bottom").all()])
    u = solve(*condense(K, f, D=held))
    return {"mesh": mesh, "basis": basis, "u": u, "lam": lam, "mu": mu, "femesh": m0, "folder": folder}


def _their_stress(user, basis):
    """The user's stress at the quadrature points of ``basis``, as scikit-fem evaluates it."""
    g = basis.interpolate(user["u"]).grad
    exx, eyy, exy = g[0, 0], g[1, 1], 0.5 * (g[0, 1] + g[1, 0])
    lam, mu = user["lam"], user["mu"]
    s = np.stack([lam * (exx + eyy) + 2 * mu * exx, lam * (exx + eyy) + 2 * mu * eyy, 2 * mu * exy], axis=-1)
    return basis.mapping.F(basis.X).reshape(2, -1).T, s.reshape(-1, 3)


def test_the_user_s_solve_is_taken_exactly(user):
    ff = FarField.from_skfem(user["mesh"], E, NU, RHO, displacement=(user["basis"], user["u"]))
    probe = Basis(user["mesh"], ElementVector(ElementTriP2()), intorder=5)       # other points than theirs
    xy, s = _their_stress(user, probe)
    got = ff.stress_at(xy)
    assert np.abs(got - s).max() <= 1e-11 * np.abs(s).max()
    np.testing.assert_allclose(ff.displacement_at(xy[:50]), np.asarray(user["basis"].interpolator(user["u"])(xy[:50].T)).T,
                               rtol=0, atol=1e-12 * np.abs(user["u"]).max())


def test_the_user_s_stresses_at_their_points_are_fitted_exactly(user):
    quad = Basis(user["mesh"], ElementVector(ElementTriP2()), intorder=2)
    ff = FarField.from_skfem(user["mesh"], E, NU, RHO, stress=_their_stress(user, quad))
    xy, s = _their_stress(user, Basis(user["mesh"], ElementVector(ElementTriP2()), intorder=4))
    assert np.abs(ff.stress_at(xy) - s).max() <= 1e-9 * np.abs(s).max()
    assert ff.displacement_at(xy) is None and ff.load == "gravity"


def test_a_run_from_memory_is_the_run_from_the_msh_file(user, tmp_path):
    """The same model in memory and as a .msh scene: the same installation and hand-over, the user's node ids."""
    from coupling import load_state, run_scene
    msh = write_msh(user["femesh"], tmp_path / "user.msh")
    common = {"material": {"E": E, "nu": NU, "density": RHO}, "virgin_stress": {"kind": "farfield"},
              "domain": {"fixed_point": [0.0, -20.0]}, "particles": {"mean_radius": 0.03},
              "install": {"strategy": "static", "calibrate": False}, "contact": {"kn": 8.0e9, "kt_kn": 0.2}}
    ff = FarField.from_skfem(user["mesh"], E, NU, RHO, displacement=(user["basis"], user["u"]))
    memory = run_scene(dict(common, name="memory"), out=tmp_path / "m", progress=False, farfield=ff).report
    file = run_scene(dict(common, name="file", farfield={"mesh": str(msh)}), out=tmp_path / "f",
                     progress=False).report
    assert memory["n_particles"] == file["n_particles"]
    for key in ("relative_error", "field_error"):
        for k in memory[key]:
            assert memory[key][k] == pytest.approx(file[key][k], rel=1e-6, abs=1e-12), (key, k)
    fb_m, fb_f = memory["handover"]["force_balance_error"], file["handover"]["force_balance_error"]
    assert fb_m["nodal_rms"] == pytest.approx(fb_f["nodal_rms"], rel=1e-6)
    st = load_state(tmp_path / "m")
    assert st.assembly.gravity[1] == pytest.approx(-9.81)            # the particles carry their weight
    h = st.handover
    m = user["mesh"]
    nv = m.p.shape[1]
    corner = h.node_ids < nv
    np.testing.assert_array_equal(h.node_xy[corner], m.p[:, h.node_ids[corner]].T)
    f = m.facets[:, h.node_ids[~corner] - nv]
    np.testing.assert_allclose(h.node_xy[~corner], 0.5 * (m.p[:, f[0]] + m.p[:, f[1]]).T, rtol=0, atol=1e-12)


def test_what_cannot_serve_is_refused_naming_the_argument(user, tmp_path):
    from coupling import run_scene
    from coupling.scene import SceneError
    mesh = user["mesh"]
    with pytest.raises(ValueError, match="subdomains"):
        FarField.from_skfem(MeshTri(mesh.p, mesh.t), E, NU, RHO)
    with pytest.raises(ValueError, match="mesh: expected a skfem.MeshTri"):
        FarField.from_skfem(user["femesh"], E, NU, RHO)
    other = Basis(MeshTri().refined(2), ElementVector(ElementTriP2()))
    with pytest.raises(ValueError, match="another mesh"):
        FarField.from_skfem(mesh, E, NU, RHO, displacement=(other, np.zeros(other.N)))
    scalar = Basis(mesh, ElementTriP1())
    with pytest.raises(ValueError, match="ElementVector"):
        FarField.from_skfem(mesh, E, NU, RHO, displacement=(scalar, np.zeros(scalar.N)))
    with pytest.raises(ValueError, match="hold no stress point"):
        FarField.from_skfem(mesh, E, NU, RHO, stress=(np.array([[0.0, -10.0]] * 3), np.ones((3, 3))))
    with pytest.raises(ValueError, match="not both"):
        FarField.from_skfem(mesh, E, NU, RHO, displacement=(user["basis"], user["u"]), stress=([[0, 0]], [[0, 0, 0]]))
    with pytest.raises(ValueError, match="load"):
        FarField.from_skfem(mesh, E, NU, RHO, load="uniform", displacement=(user["basis"], user["u"]))
    ff = FarField.from_skfem(mesh, E, NU, RHO, displacement=(user["basis"], user["u"]))
    scene = {"material": {"E": E, "nu": NU, "density": RHO}, "virgin_stress": {"kind": "farfield"},
             "farfield": {"mesh": "other.msh"}, "particles": {"mean_radius": 0.03}}
    with pytest.raises(SceneError, match="farfield.mesh"):
        run_scene(scene, out=tmp_path / "x", progress=False, farfield=ff)
    assert not (tmp_path / "x").exists()
