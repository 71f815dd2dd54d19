"""fem.tunnel.tunnel_mesh: geometric facts of the written .msh, read back with meshio."""
import math

import gmsh
import meshio
import numpy as np
import pytest

from fem.tunnel import tunnel_mesh

W, H, DEPTH, R, T = 60.0, 60.0, 30.0, 3.0, 2.0
H_FINE = min(T / 4, R / 8)        # documented default: 0.375 m
H_COARSE = max(W, H) / 15         # documented default: 4 m
HS = {"shape": "horseshoe", "wall_height": 2.0, "depth": 25.0, "surface_y": 5.0}   # axis at y = -20

GROUPS = {"rock": 2, "dem": 2, "tunnel": 2, "left": 1, "right": 1, "bottom": 1, "top": 1,
          "interface": 1, "tunnel_boundary": 1}


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    return read(tunnel_mesh(tmp_path_factory.mktemp("circle") / "circle.msh"))


@pytest.fixture(scope="module")
def horseshoe(tmp_path_factory):
    return read(tunnel_mesh(tmp_path_factory.mktemp("horseshoe") / "hs.msh", **HS))


def read(path):
    """The mesh of a gmsh file (file_format given: meshio would first try .msh as ANSYS)."""
    return meshio.read(path, file_format="gmsh")


def cells(mesh, name, kind):
    """(m, k) node indices of the ``kind`` cells of physical group ``name``."""
    every = np.concatenate([b.data for b in mesh.cells if b.type == kind])   # cell_sets_dict indexes this
    return every[mesh.cell_sets_dict[name][kind]]


def nodes(mesh, name, kind="line"):
    """(n, 2) coordinates of the nodes of group ``name``."""
    return mesh.points[np.unique(cells(mesh, name, kind))][:, :2]


def area(mesh, name):
    """Sum of the triangle areas of group ``name`` [m^2]."""
    p = mesh.points[cells(mesh, name, "triangle")][:, :, :2]
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()


def edges(tri):
    """(3m, 2) sorted node pairs of the triangles' edges."""
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    return np.sort(e, axis=1)


def edge_lengths(mesh, tri):
    e = edges(tri)
    return np.linalg.norm(mesh.points[e[:, 0]] - mesh.points[e[:, 1]], axis=1)


def edge_counts(tri):
    """{(i, j): number of triangles having edge ij}."""
    keys, counts = np.unique(edges(tri), axis=0, return_counts=True)
    return {tuple(k): c for k, c in zip(keys.tolist(), counts.tolist())}


# ------------------------------------------------------------------ groups and areas

def test_all_groups_present_with_their_dimension(circle, horseshoe):
    for mesh in (circle, horseshoe):
        assert {name: int(v[1]) for name, v in mesh.field_data.items()} == GROUPS
        tags = [int(v[0]) for v in mesh.field_data.values()]
        assert len(set(tags)) == len(tags)
        for name, dim in GROUPS.items():
            kind = "triangle" if dim == 2 else "line"
            assert len(cells(mesh, name, kind)) > 0, name


def test_circle_areas(circle):
    assert area(circle, "rock") + area(circle, "dem") + area(circle, "tunnel") == pytest.approx(W * H, rel=1e-9)
    assert area(circle, "tunnel") == pytest.approx(math.pi * R**2, rel=5e-3)
    assert area(circle, "dem") == pytest.approx(math.pi * ((R + T) ** 2 - R**2), rel=5e-3)


def test_horseshoe_areas(horseshoe):
    wh = HS["wall_height"]
    total = sum(area(horseshoe, k) for k in ("rock", "dem", "tunnel"))
    assert total == pytest.approx(W * H, rel=1e-9)
    assert area(horseshoe, "tunnel") == pytest.approx(math.pi * R**2 / 2 + 2 * R * wh, rel=5e-3)
    # the zone is the tunnel's outward offset by T: Steiner's formula for a convex shape, P T + pi T^2
    perimeter = math.pi * R + 2 * wh + 2 * R
    assert area(horseshoe, "dem") == pytest.approx(perimeter * T + math.pi * T**2, rel=5e-3)


# ------------------------------------------------------------------ boundaries

def test_circle_curves_lie_on_their_circles(circle):
    yc = -DEPTH
    r_out = np.hypot(*(nodes(circle, "interface") - [0.0, yc]).T)
    r_in = np.hypot(*(nodes(circle, "tunnel_boundary") - [0.0, yc]).T)
    np.testing.assert_allclose(r_out, R + T, rtol=1e-6)
    np.testing.assert_allclose(r_in, R, rtol=1e-6)
    assert len(r_out) > 2 * math.pi * (R + T) / (1.5 * H_FINE)


@pytest.mark.parametrize("which", ["circle", "horseshoe"])
def test_block_sides(which, circle, horseshoe):
    mesh, top = (circle, 0.0) if which == "circle" else (horseshoe, HS["surface_y"])
    expect = {"left": (0, -W / 2), "right": (0, W / 2), "bottom": (1, top - H), "top": (1, top)}
    for name, (axis, value) in expect.items():
        xy = nodes(mesh, name)
        np.testing.assert_allclose(xy[:, axis], value, atol=1e-9 * W)
        span = xy[:, 1 - axis]
        assert span.min() == pytest.approx(-W / 2 if axis else top - H)
        assert span.max() == pytest.approx(W / 2 if axis else top)
    assert mesh.points[:, 0].min() == pytest.approx(-W / 2) and mesh.points[:, 0].max() == pytest.approx(W / 2)
    assert mesh.points[:, 1].min() == pytest.approx(top - H) and mesh.points[:, 1].max() == pytest.approx(top)


def on_horseshoe(xy, r, wall, drop, yc, tol=1e-6):
    """Per point: on the horseshoe outline of roof radius r, walls to yc - wall - drop."""
    x, y = xy[:, 0], xy[:, 1] - yc
    arch = (y >= -tol) & (np.abs(np.hypot(x, y) - r) <= tol * r)
    walls = (np.abs(np.abs(x) - r) <= tol * r) & (y <= tol) & (y >= -wall - drop - tol)
    invert = (np.abs(y + wall + drop) <= tol * r) & (np.abs(x) <= r + tol)
    return arch | walls | invert


def horseshoe_distance(xy, r, wall, yc):
    """Distance of each point outside the horseshoe (roof radius r about (0, yc), walls to yc - wall) to it."""
    x, y = np.abs(xy[:, 0]), xy[:, 1] - yc
    roof = np.where(y >= 0, np.maximum(np.hypot(x, y) - r, 0.0), np.inf)
    box = np.hypot(np.maximum(x - r, 0.0), np.maximum(np.maximum(y, -wall - y), 0.0))
    return np.minimum(roof, box)


def test_horseshoe_curves_lie_on_their_outlines(horseshoe):
    yc, wh = HS["surface_y"] - HS["depth"], HS["wall_height"]
    tb, itf = nodes(horseshoe, "tunnel_boundary"), nodes(horseshoe, "interface")
    assert on_horseshoe(tb, R, wh, 0.0, yc).all()
    # the zone's outline is the true offset: every node exactly `ring` from the tunnel (rounded invert corners)
    assert np.allclose(horseshoe_distance(itf, R, wh, yc), T, rtol=1e-6)
    assert not on_horseshoe(itf, R, wh, 0.0, yc).any()
    # the outline's corners are mesh nodes
    for corner in ([R, yc - wh], [-R, yc - wh], [0, yc + R]):
        assert np.min(np.linalg.norm(tb - corner, axis=1)) < 1e-9
    for corner in ([R + T, yc - wh], [-R, yc - wh - T], [R, yc - wh - T], [0, yc + R + T]):
        assert np.min(np.linalg.norm(itf - corner, axis=1)) < 1e-9


# ------------------------------------------------------------------ mesh size and conformity

def test_grading_fine_in_dem_coarse_at_corners(circle):
    assert edge_lengths(circle, cells(circle, "dem", "triangle")).mean() <= 1.5 * H_FINE
    rock = cells(circle, "rock", "triangle")
    assert edge_lengths(circle, rock).max() >= 0.5 * H_COARSE
    for corner in ([-W / 2, -H], [W / 2, -H], [-W / 2, 0.0], [W / 2, 0.0]):
        node = np.flatnonzero(np.linalg.norm(circle.points[:, :2] - corner, axis=1) < 1e-9)
        assert len(node) == 1
        at_corner = rock[(rock == node[0]).any(axis=1)]
        assert edge_lengths(circle, at_corner).mean() >= 0.5 * H_COARSE


@pytest.mark.parametrize("which", ["circle", "horseshoe"])
def test_interface_is_conforming(which, circle, horseshoe):
    mesh = circle if which == "circle" else horseshoe
    assert len(np.unique(mesh.points[:, :2].round(12), axis=0)) == len(mesh.points)   # no duplicate nodes
    dem, rock = edge_counts(cells(mesh, "dem", "triangle")), edge_counts(cells(mesh, "rock", "triangle"))
    lines = {tuple(e) for e in np.sort(cells(mesh, "interface", "line"), axis=1).tolist()}
    on_interface = set(np.unique(cells(mesh, "interface", "line")).tolist())
    # dem boundary edges whose both nodes are interface nodes
    outer = {e for e, c in dem.items() if c == 1 and e[0] in on_interface and e[1] in on_interface}
    assert outer == lines
    for e in outer:
        assert rock.get(e) == 1, f"dem edge {e} on the interface is not one rock edge"
    # the rock side of the interface: its boundary edges there are the same edges
    rock_outer = {e for e, c in rock.items() if c == 1 and e[0] in on_interface and e[1] in on_interface}
    assert rock_outer == lines


# ------------------------------------------------------------------ dem_polygon

def test_dem_polygon_square(tmp_path):
    a = 6.0   # half side
    square = [[-a, -DEPTH - a], [a, -DEPTH - a], [a, -DEPTH + a], [-a, -DEPTH + a]]
    mesh = read(tunnel_mesh(tmp_path / "sq.msh", dem_polygon=square[::-1], h_fine=0.5))
    assert area(mesh, "dem") == pytest.approx((2 * a) ** 2 - math.pi * R**2, rel=5e-3)
    assert area(mesh, "tunnel") == pytest.approx(math.pi * R**2, rel=5e-3)
    xy = nodes(mesh, "interface") - [0.0, -DEPTH]
    np.testing.assert_allclose(np.max(np.abs(xy), axis=1), a, atol=1e-9)
    r_in = np.hypot(*(nodes(mesh, "tunnel_boundary") - [0.0, -DEPTH]).T)
    np.testing.assert_allclose(r_in, R, rtol=1e-6)


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("kwargs, names", [
    ({"radius": -1.0}, "radius"),
    ({"ring": 40.0}, "ring"),
    ({"depth": 4.0}, "ring"),                                             # ring pokes above the surface
    ({"shape": "oval"}, "shape"),
    ({"dem_polygon": [[5, -35], [15, -35], [15, -25], [5, -25]]}, "dem_polygon"),   # beside the tunnel
    ({"dem_polygon": [[-2, -35], [8, -35], [8, -25], [-2, -25]]}, "dem_polygon"),   # cuts the tunnel
    ({"dem_polygon": [[-8, -35], [40, -35], [8, -25], [-8, -25]]}, "dem_polygon"),  # out of the block
    ({"dem_polygon": [[-8, -38], [8, -22], [8, -38], [-8, -22]]}, "dem_polygon"),   # self-intersecting
    ({"shape": "horseshoe", "wall_height": 0.0}, "wall_height"),
    ({"h_fine": 5.0, "h_coarse": 1.0}, "h_fine"),
])
def test_bad_input_names_the_parameter(tmp_path, kwargs, names):
    with pytest.raises(ValueError, match=names):
        tunnel_mesh(tmp_path / "bad.msh", **kwargs)
    assert not (tmp_path / "bad.msh").exists()
    assert not gmsh.isInitialized()


# ------------------------------------------------------------------ determinism and gmsh state

def test_same_arguments_same_bytes(tmp_path):
    kw = dict(shape="horseshoe", h_fine=0.6)
    a = tunnel_mesh(tmp_path / "a.msh", **kw).read_bytes()
    b = tunnel_mesh(tmp_path / "b.msh", **kw).read_bytes()
    assert a == b
    assert tunnel_mesh(tmp_path / "c.msh", shape="horseshoe", h_fine=0.5).read_bytes() != a
    assert not gmsh.isInitialized()


def test_caller_gmsh_session_is_left_alone(tmp_path):
    alone = tunnel_mesh(tmp_path / "alone.msh", h_fine=0.6).read_bytes()
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("mine")
        gmsh.model.occ.addPoint(1.0, 2.0, 0.0)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.Algorithm", 5)
        inside = tunnel_mesh(tmp_path / "inside.msh", h_fine=0.6).read_bytes()
        assert gmsh.isInitialized()
        assert gmsh.model.getCurrent() == "mine"
        assert gmsh.model.getEntities() == [(0, 1)]
        assert gmsh.option.getNumber("Mesh.Algorithm") == 5
    finally:
        gmsh.finalize()
    assert inside == alone


def test_core_in_the_dem_zone(tmp_path):
    """core="dem": the zone is the whole disc of radius R + ring; the tunnel outline stays as a line group."""
    m = read(tunnel_mesh(tmp_path / "core.msh", core="dem"))
    assert "tunnel" not in m.cell_sets_dict
    assert area(m, "dem") == pytest.approx(math.pi * (R + T) ** 2, rel=5e-3)
    assert area(m, "rock") + area(m, "dem") == pytest.approx(W * H, rel=1e-9)
    r_in = np.hypot(*(nodes(m, "tunnel_boundary") - [0.0, -DEPTH]).T)
    assert np.allclose(r_in, R, rtol=1e-6)
    with pytest.raises(ValueError, match="core"):
        tunnel_mesh(tmp_path / "bad.msh", core="fe")
