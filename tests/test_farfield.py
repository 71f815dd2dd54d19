"""The far-field model against analytic solutions, an independent FE code and conservation laws."""
import numpy as np
import pytest

from _independent_fe import solve_gravity
from _meshes import quarter_plate_with_hole, sloping_model_with_opening
from fem import FarField, PointStress, read_msh, tunnel_mesh, write_msh
from fem.elasticity import solve_elastic, strain_from_stress, stress_from_strain
from fem.locate import Locator, OutsideMeshError
from fem.mesh import FEMesh, MeshError

E, NU, RHO, G = 16.5e9, 0.19, 2600.0, 9.81


@pytest.fixture(scope="module")
def user_msh(tmp_path_factory):
    """A user's own second-order model: sloping ground, an opening, a DEM square around it."""
    return sloping_model_with_opening(tmp_path_factory.mktemp("user") / "model.msh", order=2)


@pytest.fixture(scope="module")
def ring_msh(tmp_path_factory):
    return tunnel_mesh(tmp_path_factory.mktemp("ring") / "tunnel.msh", width=40.0, height=40.0, depth=20.0,
                       radius=3.0, ring=2.0)


def _inside(ff, n, rng, group=None):
    """n random points inside the mesh (or one group): random barycentric points of random triangles."""
    tri = ff.mesh.t if group is None else ff.mesh.t[ff.mesh.surfaces[group]]
    e = rng.integers(0, len(tri), n)
    b = rng.dirichlet(np.ones(3), n)
    return np.einsum("mk,mkd->md", b, ff.mesh.p[tri[e]])


def test_plane_strain_compliance_inverts_stiffness():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(20, 3)) * 1e6
    assert np.allclose(stress_from_strain(strain_from_stress(s, E, NU), E, NU), s, rtol=1e-12, atol=1e-3)


# ------------------------------------------------------------------ analytic: K0 column, Kirsch
def test_laterally_constrained_column_under_gravity(tmp_path):
    """sigma_yy = -rho g depth, sigma_xx = nu/(1-nu) sigma_yy (0.5 %), at Gauss and random points."""
    path = tunnel_mesh(tmp_path / "t.msh", width=30.0, height=40.0, depth=20.0, radius=3.0, ring=2.0)
    ff = FarField.from_msh(path, E, NU, RHO, "gravity")
    # the whole block is a column: rollers on the sides, fixed bottom
    xy, w, s = ff.gauss_points()
    syy = -RHO * G * (0.0 - xy[:, 1])
    scale = np.abs(syy).max()
    assert np.abs(s[:, 1] - syy).max() <= 0.005 * scale
    assert np.abs(s[:, 0] - NU / (1 - NU) * syy).max() <= 0.005 * scale
    assert np.abs(s[:, 2]).max() <= 0.005 * scale
    pts = _inside(ff, 500, np.random.default_rng(1))
    sp_ = ff.stress_at(pts)
    assert np.abs(sp_[:, 1] + RHO * G * (0.0 - pts[:, 1])).max() <= 0.005 * scale
    assert np.isclose(w.sum(), 30.0 * 40.0, rtol=1e-12)


def _kirsch(r, theta, s1, s2, a):
    """Radial and hoop stress around a traction-free hole under far-field sxx = s1, syy = s2."""
    A, B, c2 = 0.5 * (s1 + s2), 0.5 * (s1 - s2), np.cos(2 * theta)
    srr = A * (1 - a**2 / r**2) + B * (1 - 4 * a**2 / r**2 + 3 * a**4 / r**4) * c2
    stt = A * (1 + a**2 / r**2) - B * (1 + 3 * a**4 / r**4) * c2
    return srr, stt


def test_kirsch_circular_hole_biaxial(tmp_path):
    a, s1, s2 = 1.0, -2.0e6, -5.0e6
    # a plate of 40 a: the finite size alone costs 1 % at 20 a (measured)
    mesh = read_msh(quarter_plate_with_hole(tmp_path / "q.msh", a=a, size=40.0, h_min=0.05, h_max=5.0))
    sol = solve_elastic(mesh, E, NU, fixed={"x0": "x", "y0": "y"},
                        traction={"right": (s1, s2, 0.0), "top": (s1, s2, 0.0)})
    loc = Locator(mesh.p, mesh.t)
    r = np.linspace(1.1 * a, 4 * a, 40)
    for theta in (0.0, np.pi / 2):
        c, s = np.cos(theta), np.sin(theta)
        x = np.column_stack([r * c, r * s]) + 1e-9 * np.array([s, c])      # just inside the quarter
        e, b = loc.find(x)
        sig = np.einsum("mk,mkc->mc", b, sol.corner_stress[e])
        srr = sig[:, 0] * c * c + sig[:, 1] * s * s + 2 * sig[:, 2] * c * s
        stt = sig[:, 0] * s * s + sig[:, 1] * c * c - 2 * sig[:, 2] * c * s
        krr, ktt = _kirsch(r, theta, s1, s2, a)
        mag = np.hypot(s1, s2)
        assert np.abs(srr - krr).max() <= 0.02 * mag, theta
        assert np.abs(stt - ktt).max() <= 0.02 * mag, theta


# ------------------------------------------------------------------ a user's own mesh
def test_users_mesh_gravity_matches_an_independent_fe_code(user_msh):
    ff = FarField.from_msh(user_msh, E, NU, RHO, "gravity", dem_group="dem")
    m = ff.mesh
    nodes, t6, u, stress = solve_gravity(m.p, m.t, E, NU, RHO * G, rollers=np.vstack([m.lines["left"],
                                         m.lines["right"]]), fixed=m.lines["bottom"])
    scale = np.abs(stress).max()
    assert np.abs(ff.solution.corner_stress - stress).max() <= 1e-7 * scale
    # displacement anywhere: the P2 field of the element
    rng = np.random.default_rng(2)
    e = rng.integers(0, len(m.t), 300)
    b = rng.dirichlet(np.ones(3), 300)
    pts = np.einsum("mk,mkd->md", b, m.p[m.t[e]])
    l0, l1, l2 = b.T
    shape = np.column_stack([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), 4 * l0 * l1, 4 * l1 * l2,
                             4 * l2 * l0])
    u_ref = np.einsum("mk,mkd->md", shape, u[t6[e]])
    assert np.abs(ff.displacement_at(pts) - u_ref).max() <= 1e-7 * np.abs(u).max()


def test_users_mesh_zone_boundary_and_interfaces(user_msh):
    ff = FarField.from_msh(user_msh, E, NU, RHO, "geostatic", K0=0.6)
    outer, hole = ff.dem_boundary()
    area = lambda xy: 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    assert np.isclose(area(outer), 100.0, rtol=1e-9) and area(hole) < 0
    assert np.isclose(-area(hole), np.pi * 4.0, rtol=0.01)
    names = {r["name"]: r for r in ff.interfaces()}
    assert set(names) == {"ground", "opening"} and names["ground"]["closed"] and names["opening"]["closed"]
    for name, loop in (("ground", outer), ("opening", hole)):
        ids, xy = ff.interface_nodes(name)
        assert len(ids) == 2 * len(loop)                   # P2: a mid-side node between corners
        assert np.allclose(xy[0::2], loop)                 # corners in loop order
        assert np.allclose(xy[1::2], 0.5 * (loop + np.roll(loop, -1, axis=0)))
    ids, xy = ff.interface_nodes()
    assert len(np.unique(ids)) == len(ids) == 2 * (len(outer) + len(hole))


def test_geostatic_nodal_forces_balance_the_zone_weight(user_msh):
    """Sum of the consistent nodal forces on the zone's boundary = its weight, upward (div s + rho g = 0)."""
    ff = FarField.from_msh(user_msh, E, NU, RHO, "geostatic", K0=0.6, surface_y=4.0)
    _, f = ff.nodal_forces()
    area = ff.mesh.areas()[ff.mesh.surfaces["dem"]].sum()
    assert np.isclose(f[:, 1].sum(), RHO * G * area, rtol=1e-10)
    assert abs(f[:, 0].sum()) <= 1e-10 * RHO * G * area


def test_uniform_stress_exact_everywhere_and_self_balanced(ring_msh):
    s0 = np.array([-1.33e6, -6.0e6, 0.4e6])
    ff = FarField.from_msh(ring_msh, E, NU, RHO, "uniform", stress=s0)
    xy, w, s = ff.gauss_points()
    assert np.array_equal(s, np.tile(s0, (len(w), 1)))
    pts = _inside(ff, 1000, np.random.default_rng(3))
    assert np.array_equal(ff.stress_at(pts), np.tile(s0, (1000, 1)))
    ids, f = ff.nodal_forces()
    xy = ff.node_coordinates(ids)
    assert np.abs(f.sum(axis=0)).max() <= 1e-9 * np.abs(f).sum()             # resultant
    moment = np.sum(xy[:, 0] * f[:, 1] - xy[:, 1] * f[:, 0])
    assert abs(moment) <= 1e-9 * np.abs(f).sum() * 5.0                       # and moment vanish


def test_ring_interfaces_are_on_their_circles_and_ordered(ring_msh):
    ff = FarField.from_msh(ring_msh, E, NU, RHO, "geostatic")
    names = {r["name"]: r for r in ff.interfaces()}
    assert set(names) == {"rock", "tunnel"}
    centre = np.array([0.0, -20.0])
    for name, radius in (("rock", 5.0), ("tunnel", 3.0)):
        ids, xy = ff.interface_nodes(name)
        d = np.linalg.norm(xy - centre, axis=1)
        corners, mids = d[0::2], d[1::2]
        assert np.allclose(corners, radius, rtol=1e-6)
        h = np.linalg.norm(xy[0::2] - np.roll(xy[0::2], -1, axis=0), axis=1).max()
        sagitta = radius - np.sqrt(radius**2 - (h / 2) ** 2)    # mid-side nodes sit on the chords
        assert np.all(mids <= radius * (1 + 1e-9)) and np.all(mids >= radius - sagitta * (1 + 1e-6))
        ang = np.unwrap(np.arctan2(xy[:, 1] - centre[1], xy[:, 0] - centre[0]))
        step = np.diff(ang)
        assert np.all(step > 0) if name == "rock" else np.all(step < 0)     # outer CCW, hole CW


# ------------------------------------------------------------------ points from another code
def test_points_reproduce_a_linear_field_and_refuse_outside(tmp_path):
    rng = np.random.default_rng(4)
    xy = rng.uniform(-10, 10, (400, 2))
    xy = np.vstack([xy, [[-10, -10], [10, -10], [10, 10], [-10, 10]]])
    lin = lambda p: np.column_stack([1e5 * p[:, 1] - 1e6, 2.6e4 * p[:, 1] - 3e6, 1e3 * p[:, 0]])
    path = tmp_path / "bem.csv"
    np.savetxt(path, np.column_stack([xy, lin(xy)]), delimiter=",", header="x,y,sxx,syy,sxy", comments="")
    ps = PointStress.from_file(path)
    q = rng.uniform(-9.9, 9.9, (200, 2))
    assert np.allclose(ps.stress_at(q), lin(q), rtol=1e-9, atol=1e-3)
    with pytest.raises(ValueError, match="outside"):
        ps.stress_at([[11.0, 0.0]])
    npz = tmp_path / "bem.npz"
    s = lin(xy)
    np.savez(npz, x=xy[:, 0], y=xy[:, 1], sxx=s[:, 0], syy=s[:, 1], sxy=s[:, 2])
    assert np.allclose(PointStress.from_file(npz).stress_at(q), lin(q), rtol=1e-9, atol=1e-3)
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,sxx,syy\n0,0,1,2\n1,0,1,2\n0,1,1,2\n")
    with pytest.raises(ValueError, match="sxy"):
        PointStress.from_file(bad)


# ------------------------------------------------------------------ files and bad input
def test_msh_round_trip_through_meshio(user_msh, tmp_path):
    m = read_msh(user_msh)
    back = read_msh(write_msh(m, tmp_path / "copy.msh"))
    assert np.array_equal(back.p, m.p)

    def triangles(mesh, idx):
        return set(map(tuple, np.sort(mesh.t[idx], axis=1)))
    assert set(back.surfaces) == set(m.surfaces)
    for k in m.surfaces:
        assert triangles(back, back.surfaces[k]) == triangles(m, m.surfaces[k])
    for k, e in m.lines.items():
        assert set(map(tuple, np.sort(back.lines[k], 1))) == set(map(tuple, np.sort(e, 1)))


def test_locator_refuses_points_outside():
    mesh = FEMesh(np.array([[0, 0], [1, 0], [0, 1], [1, 1.0]]), np.array([[0, 1, 2], [1, 3, 2]]))
    e, b = Locator(mesh.p, mesh.t).find([[0.25, 0.25], [1.0, 1.0], [0.5, 0.5]])
    assert np.allclose(b.sum(axis=1), 1.0) and b.min() >= -1e-12
    with pytest.raises(OutsideMeshError, match=r"1 of 2 .*\(1\.5, 0\.5\)"):
        Locator(mesh.p, mesh.t).find([[0.2, 0.2], [1.5, 0.5]])


def _gmsh_file(path, build):
    import gmsh
    gmsh.initialize(interruptible=False)   # keep Python's Ctrl-C handler (gmsh would set SIG_DFL)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        build(gmsh)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    return path


def test_bad_meshes_are_named(tmp_path, ring_msh):
    def unnamed(g):
        g.model.occ.addRectangle(0, 0, 0, 1, 1)
        g.model.occ.synchronize()
        g.model.mesh.generate(2)

    def volume(g):
        g.model.occ.addBox(0, 0, 0, 1, 1, 1)
        g.model.occ.synchronize()
        g.model.addPhysicalGroup(3, [1], name="rock")
        g.option.setNumber("Mesh.MeshSizeMax", 0.5)
        g.model.mesh.generate(3)

    with pytest.raises(MeshError, match="no named physical surface"):
        read_msh(_gmsh_file(tmp_path / "unnamed.msh", unnamed))
    with pytest.raises(MeshError, match="3D mesh"):
        read_msh(_gmsh_file(tmp_path / "box.msh", volume))
    with pytest.raises(MeshError, match="no such mesh file"):
        read_msh(tmp_path / "missing.msh")
    (tmp_path / "junk.msh").write_text("not a mesh\n")
    with pytest.raises(MeshError, match="junk.msh"):
        read_msh(tmp_path / "junk.msh")
    with pytest.raises(MeshError, match="surface 'zone'"):
        FarField.from_msh(ring_msh, E, NU, RHO, "geostatic", dem_group="zone")


def test_gravity_needs_the_side_groups(user_msh, tmp_path):
    m = read_msh(user_msh)
    del m.lines["left"]
    with pytest.raises(MeshError, match="line 'left'"):
        FarField(m, E, NU, RHO, "gravity")


@pytest.mark.parametrize("kw, word", [({"nu": 0.5}, "nu"), ({"nu": -1.0}, "nu"), ({"density": -1.0}, "density"),
                                      ({"E": 0.0}, "E"), ({"load": "seismic"}, "load")])
def test_bad_material_and_load_are_named(ring_msh, kw, word):
    args = {"E": E, "nu": NU, "density": RHO, "load": "geostatic"} | kw
    with pytest.raises(ValueError, match=rf"^{word}:"):
        FarField.from_msh(ring_msh, **args)


def test_dem_polygon_outside_the_mesh_is_refused(ring_msh):
    ff = FarField.from_msh(ring_msh, E, NU, RHO, "geostatic")
    ff.check_inside([[-5, -25], [5, -25], [5, -15], [-5, -15]])
    with pytest.raises(ValueError, match="domain.polygon: the DEM zone is not inside"):
        ff.check_inside([[15, -25], [25, -25], [25, -15], [15, -15]])


def test_dem_group_apart_from_the_rock_is_refused():
    """Two squares side by side would share an edge; these two do not touch."""
    p = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [3, 0], [4, 0], [4, 1], [3, 1.0]])
    t = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    mesh = FEMesh(p, t, {"rock": np.array([0, 1]), "dem": np.array([2, 3])})
    with pytest.raises(MeshError, match="borders no continuum surface"):
        FarField(mesh, E, NU, RHO, "uniform", stress=(0.0, -1e6, 0.0))


def test_farfield_vtu_holds_the_fields(user_msh, tmp_path):
    import pyvista
    ff = FarField.from_msh(user_msh, E, NU, RHO, "gravity")
    path = ff.write_vtu(tmp_path / "farfield.vtu")
    m = pyvista.read(path)
    assert m.point_data["stress"].shape == (len(ff.mesh.p), 9)
    assert np.allclose(m.point_data["stress"][:, [0, 4, 1]], ff.nodal_stress())
    assert m.point_data.VTKObject.GetArray("stress").GetComponentName(4) == "YY"
    assert np.allclose(m.point_data["displacement"][:, :2], ff.displacement_at(ff.mesh.p), atol=1e-12)
    assert set(np.unique(m.cell_data["group"])) == {0, 1}
    assert "stress: Pa" in list(m.field_data["units"])
    g = pyvista.read(tmp_path / "farfield_gauss.vtu")
    xy, w, s = ff.gauss_points()
    assert np.allclose(g.point_data["weight"], w) and np.allclose(g.point_data["stress"][:, 4], s[:, 1])


def test_polygon_mesh_fills_the_zone_with_its_hole():
    from fem.polygon_mesh import mesh_polygon
    outer = np.array([[0, 0], [4, 0], [4, 3], [0, 3.0]])
    hole = np.array([[1, 1], [1, 2], [2, 2], [2, 1.0]])            # clockwise or not: either works
    m = mesh_polygon([outer, hole], 0.2)
    assert np.isclose(m.areas().sum(), 12.0 - 1.0, rtol=1e-12) and np.all(m.areas() > 0)
    e = np.linalg.norm(m.p[m.t[:, 0]] - m.p[m.t[:, 1]], axis=1)
    assert e.max() <= 0.2 * 1.5
    edge = m.lines["boundary"]
    assert np.isclose(np.linalg.norm(m.p[edge[:, 0]] - m.p[edge[:, 1]], axis=1).sum(), 14.0 + 4.0)


@pytest.mark.parametrize("order", [1, 2])
def test_vector_field_evaluation_matches_scikit_fem_probes(order):
    """fem.elasticity.vector_at against skfem's own interpolation at random points."""
    from skfem import Basis, ElementTriP1, ElementTriP2, ElementVector, MeshTri
    from fem.elasticity import skfem_mesh, vector_at
    m = MeshTri.init_tensor(np.linspace(0, 2, 6), np.linspace(0, 1, 4))
    mesh = FEMesh(m.p.T, m.t.T)
    basis = Basis(skfem_mesh(mesh), ElementVector(ElementTriP2() if order == 2 else ElementTriP1()))
    u = np.random.default_rng(5).normal(size=basis.N)
    rng = np.random.default_rng(6)
    e = rng.integers(0, len(mesh.t), 50)
    b = rng.dirichlet(np.ones(3), 50)
    x = np.einsum("mk,mkd->md", b, mesh.p[mesh.t[e]])
    probes = basis.probes(x.T)                           # (2 m, N): x components, then y
    ref = (probes @ u).reshape(2, -1).T
    assert np.allclose(vector_at(basis, u, e, b), ref, atol=1e-12)


def test_trace_shapes_interpolate_their_nodes():
    """Partition of unity; each shape is 1 at its node and 0 at the others; a quadratic is reproduced."""
    from fem import trace_shapes

    s = np.linspace(0.0, 1.0, 11)
    for order, nodes in ((1, [0.0, 1.0]), (2, [0.0, 0.5, 1.0])):
        n = trace_shapes(s, order)
        assert np.allclose(n.sum(axis=1), 1.0)
        assert np.allclose(trace_shapes(np.array(nodes), order), np.eye(order + 1))
    f = lambda t: 3.0 - 2.0 * t + 5.0 * t**2                        # noqa: E731
    assert np.allclose(trace_shapes(s, 2) @ f(np.array([0.0, 0.5, 1.0])), f(s))


def test_interface_edges_chain_the_zone_boundary(ring_msh):
    """Edges follow the loops end to end; their trace nodes are the interface nodes (P2: mid-side ones)."""
    ff = FarField.from_msh(ring_msh, 10e9, 0.25, 2500.0, "uniform", stress=(-1e6, -2e6, 0.0))
    e = ff.interface_edges()
    ids, xy = ff.interface_nodes()
    assert set(np.unique(e["nodes"])) == set(ids.tolist())
    assert np.allclose(ff.node_coordinates(e["nodes"][:, 0]), e["a"])
    assert np.allclose(ff.node_coordinates(e["nodes"][:, 1]), 0.5 * (e["a"] + e["b"]))   # straight edges
    assert np.allclose(ff.node_coordinates(e["nodes"][:, 2]), e["b"])
    for li in np.unique(e["loop"]):
        k = e["loop"] == li
        assert np.allclose(np.roll(e["a"][k], -1, axis=0), e["b"][k])                     # closed chain
    assert set(e["neighbour"]) == {"rock", "tunnel"}
