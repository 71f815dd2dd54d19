"""An independent continuum reference for a staged tunnel excavation (gmsh + scikit-fem, no insitu).

:func:`reference` meshes a rock block holding a circular or horseshoe tunnel
with gmsh's Python API and solves plane-strain linear elasticity under
self-weight with scikit-fem twice: the virgin (intact) block and the excavated
block (opening removed, its wall traction-free). It shares no code with
insitu's ``geometry``, ``fem``, ``dem`` or ``coupling`` packages, so the
acceptance tests can hold the code under test against it.

Conventions: SI units, x horizontal, y up, tension positive. The block is
x in [-width/2, width/2], y in [surface_y - height, surface_y]; rollers
(u_x = 0) on the sides, the bottom fixed (u = 0), the ground surface free;
body force (0, -density g). The tunnel axis is at (0, surface_y - depth).
The outline is that of ``fem/tunnel.py``'s ``tunnel_mesh`` (its
``_horseshoe``): a circle of ``radius``, or a horseshoe -- a semicircular roof
of ``radius`` about the axis, vertical side walls x = +-radius from the
springline (y = axis) down ``wall_height`` (default radius) and a flat invert
of width 2 radius at y = axis - wall_height.

Mesh: gmsh (OCC kernel) meshes the right half (x >= 0) of the block with the
opening as its own surface, conformingly; the left half is its mirror image,
so the mesh -- and the solution, to round-off -- is symmetric about x = 0.
The element size is ``h_wall`` on the tunnel outline and grows linearly with
the distance d from it, h = h_wall + GROWTH d, up to ``h_far``. The excavated
mesh is the virgin mesh minus the opening's triangles: both solves share the
rock's triangles, so u_excavated - u_virgin is a difference of two FE fields
on one mesh. The crown, invert and the convergence points of the side walls
are mesh nodes. Triangles are straight-sided (the arc is a polygon of edge
~h_wall; its sagitta is h_wall^2 / (8 radius) = radius / 3200 by default).

Fields at arbitrary points are evaluated in the triangle holding each point
with the element's own shape functions and their gradients (skfem's
``gbasis``), so the stresses are exactly the FE solution's in that triangle,
not a nodal average; on a shared edge or node any one of the triangles is used
(the displacement is continuous, its gradient is not).

The virgin state of this block is the K0 column exactly (u_x = 0, u_y
quadratic in y, syy = -density g (surface_y - y), sxx = nu/(1-nu) syy), which
P2 elements represent exactly: the virgin solve reproduces it to round-off.
"""
import functools
import math
import time
from dataclasses import dataclass, field

import gmsh
import numpy as np
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, LinearForm, MeshTri, asm,
                   condense)
from skfem.helpers import ddot, sym_grad, trace

#: linear growth rate of the element size with the distance from the tunnel outline [m/m]
GROWTH = 0.15
SHAPES = ("circle", "horseshoe")


@dataclass(eq=False)
class ExcavationReference:
    """The two gravity solves of one geometry; build it with :func:`reference` (cached: do not mutate).

    Attributes
    ----------
    shape, radius, depth, width, height, E, nu, density, g, wall_height, surface_y, order :
        The arguments, with defaults filled in (``wall_height`` 0 for a circle).
    axis : (2,) float
        Tunnel axis (0, surface_y - depth) [m].
    h_wall, h_far : float
        Element size on the tunnel outline and far from it [m].
    n_triangles_virgin, n_triangles_excavated, n_dofs_virgin, n_dofs_excavated : int
        Mesh and system sizes.
    wall_points : dict
        {"crown", "invert", "left", "right"}: (2,) points [m] where :meth:`convergence` samples.
    seconds : float
        Wall time of meshing plus both solves.
    """
    shape: str
    radius: float
    depth: float
    width: float
    height: float
    E: float
    nu: float
    density: float
    g: float
    wall_height: float
    surface_y: float
    order: int
    h_wall: float
    h_far: float
    axis: np.ndarray
    n_triangles_virgin: int
    n_triangles_excavated: int
    n_dofs_virgin: int
    n_dofs_excavated: int
    wall_points: dict
    seconds: float
    _virgin: "_Solution" = field(repr=False)
    _excavated: "_Solution" = field(repr=False)

    def stress_virgin(self, points):
        """(n, 3) sxx, syy, sxy [Pa] of the intact block's gravity solve at (n, 2) points [m] in the block."""
        return self._virgin.stress(points)

    def stress_excavated(self, points):
        """(n, 3) sxx, syy, sxy [Pa] of the excavated block's gravity solve at (n, 2) points [m] in the rock
        (outside the opening or on its wall); ValueError for a point in the opening or outside the block."""
        return self._excavated.stress(points)

    def displacement_virgin(self, points):
        """(n, 2) u [m] of the intact block's gravity solve."""
        return self._virgin.displacement(points)

    def displacement_excavated(self, points):
        """(n, 2) u [m] of the excavated block's gravity solve (points in the rock)."""
        return self._excavated.displacement(points)

    def excavation_displacement(self, points):
        """(n, 2) u_excavated - u_virgin [m]: the displacement the excavation causes, at points in the rock."""
        pts = _as_points(points)
        return self._excavated.displacement(pts) - self._virgin.displacement(pts)

    def convergence(self, direction="radial"):
        """Inward displacement [m] of the excavation (u_excavated - u_virgin) at the opening's wall.

        Returns ``{"crown", "invert", "left", "right"}``, positive inward. The points
        (:attr:`wall_points`, all mesh nodes): crown (0, axis + radius); invert (0, axis - radius) for a
        circle, (0, axis - wall_height) for a horseshoe; left/right (-+radius, axis) for a circle, and
        for a horseshoe the mid-heights of the side walls (-+radius, axis - wall_height/2).

        direction : "radial" (default) -- the component towards the tunnel axis point (0, axis). For a
            circle, and a horseshoe's crown and invert, this is the wall's inward normal; at a
            horseshoe's side-wall mid-height it points at the axis, atan(wall_height / (2 radius))
            above the horizontal (26.6 deg for wall_height = radius). "normal" -- the component along
            the wall's inward normal (horizontal on a horseshoe's side walls; else as "radial").
        """
        if direction not in ("radial", "normal"):
            raise ValueError(f"direction must be 'radial' or 'normal', got {direction!r}")
        names = ("crown", "invert", "left", "right")
        pts = np.array([self.wall_points[k] for k in names])
        du = self.excavation_displacement(pts)
        inward = self.axis - pts
        if direction == "normal" and self.shape == "horseshoe":
            inward[2:, 1] = 0.0                 # side walls: horizontal
        inward /= np.hypot(inward[:, 0], inward[:, 1])[:, None]
        return {k: float(v) for k, v in zip(names, np.sum(du * inward, axis=1))}


def reference(shape, radius, depth, width, height, E, nu, density, g=9.81, wall_height=None, h_wall=None,
              h_far=None, surface_y=0.0, order=2):
    """The continuum reference of a tunnel excavated in a rock block under gravity (cached per arguments).

    Parameters
    ----------
    shape : {"circle", "horseshoe"}
    radius : float
        Circle radius, or the horseshoe's roof radius (half its width) [m].
    depth : float
        Depth of the tunnel axis below the ground surface [m].
    width, height : float
        Block size [m].
    E, nu : float
        Young's modulus [Pa] and Poisson's ratio (plane strain).
    density : float
        [kg/m^3]; the body force is (0, -density g).
    g : float
        [m/s^2].
    wall_height : float, optional
        Horseshoe side wall height [m], default ``radius``; ignored for a circle.
    h_wall : float, optional
        Element size on the tunnel outline [m], default radius / 20.
    h_far : float, optional
        Largest element size [m], default max(width, height) / 15 (at least h_wall).
    surface_y : float
        Height of the ground surface [m].
    order : {1, 2}
        Lagrange order of the displacement (P2 default).

    Returns
    -------
    ExcavationReference
        The same object for the same arguments (module-level cache): treat it as read-only.
    """
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")
    radius, depth, width, height = (float(v) for v in (radius, depth, width, height))
    wall = 0.0 if shape == "circle" else float(radius if wall_height is None else wall_height)
    hw = radius / 20.0 if h_wall is None else float(h_wall)
    hf = max(width, height) / 15.0 if h_far is None else float(h_far)
    hf = max(hf, hw)
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    if min(radius, width, height, hw, float(E), float(density), float(g)) <= 0.0 or (shape == "horseshoe"
                                                                                      and wall <= 0.0):
        raise ValueError("radius, width, height, h_wall, E, density, g and wall_height must be positive")
    if not -1.0 < float(nu) < 0.5:
        raise ValueError(f"nu must lie in (-1, 0.5), got {nu!r}")
    below = radius if shape == "circle" else wall
    if not (radius < width / 2.0 and depth > radius and depth + below < height):
        raise ValueError("the tunnel must lie strictly inside the block: need radius < width/2, "
                         "depth > radius and depth + (radius or wall_height) < height")
    key = (shape, radius, depth, width, height, float(E), float(nu), float(density), float(g), wall, hw, hf,
           float(surface_y), int(order))
    return _cached(key)


@functools.lru_cache(maxsize=None)
def _cached(key):
    shape, radius, depth, width, height, E, nu, density, g, wall, hw, hf, surface_y, order = key
    t0 = time.perf_counter()
    yc = surface_y - depth
    geo = dict(shape=shape, r=radius, wall=wall, yc=yc, x1=width / 2.0, y0=surface_y - height, y1=surface_y)
    p, t, core, marks = _mesh(geo, hw, hf)
    lam, mu = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))
    rock_g = density * g
    virgin = _solve(p, t, lam, mu, rock_g, geo, order)
    keep = ~core
    used = np.unique(t[keep])
    renum = np.full(len(p), -1, np.int64)
    renum[used] = np.arange(len(used))
    excavated = _solve(p[used], renum[t[keep]], lam, mu, rock_g, geo, order)
    return ExcavationReference(
        shape=shape, radius=radius, depth=depth, width=width, height=height, E=E, nu=nu, density=density, g=g,
        wall_height=wall, surface_y=surface_y, order=order, h_wall=hw, h_far=hf, axis=np.array([0.0, yc]),
        n_triangles_virgin=len(t), n_triangles_excavated=int(keep.sum()), n_dofs_virgin=int(virgin.basis.N),
        n_dofs_excavated=int(excavated.basis.N), wall_points=marks, seconds=time.perf_counter() - t0,
        _virgin=virgin, _excavated=excavated)


# --------------------------------------------------------------------------- mesh

def _half_outline(geo):
    """Right half of the tunnel outline from the crown down to the invert's point on x = 0.

    Returns (vertices, centres, marks): consecutive vertices, for each edge the arc centre or None, and
    the convergence points {"crown", "invert", "right"}.
    """
    r, yc = geo["r"], geo["yc"]
    axis = (0.0, yc)
    if geo["shape"] == "circle":
        v = [(0.0, yc + r), (r, yc), (0.0, yc - r)]
        return v, [axis, axis], {"crown": v[0], "right": v[1], "invert": v[2]}
    w = geo["wall"]
    v = [(0.0, yc + r), (r, yc), (r, yc - w / 2.0), (r, yc - w), (0.0, yc - w)]
    return v, [axis, None, None, None], {"crown": v[0], "right": v[2], "invert": v[4]}


def _mesh(geo, hw, hf):
    """The whole block's triangles, mirrored from a gmsh mesh of its right half.

    Returns p (n, 2), t (k, 3) counter-clockwise, core (k,) bool -- the opening's triangles -- and the
    convergence points {"crown", "invert", "left", "right"}.
    """
    verts, centres, marks = _half_outline(geo)
    x1, y0, y1 = geo["x1"], geo["y0"], geo["y1"]
    gmsh.initialize(readConfigFiles=False, interruptible=False)    # keep Python's Ctrl-C handler
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("excavation_reference")
        occ = gmsh.model.occ
        arc_pts = [occ.addPoint(x, y, 0.0) for x, y in verts]
        outline = []
        for i, c in enumerate(centres):
            if c is None:
                outline.append(occ.addLine(arc_pts[i], arc_pts[i + 1]))
            else:
                cp = occ.addPoint(c[0], c[1], 0.0)
                outline.append(occ.addCircleArc(arc_pts[i], cp, arc_pts[i + 1]))
        corners = [occ.addPoint(x, y, 0.0) for x, y in ((0.0, y0), (x1, y0), (x1, y1), (0.0, y1))]
        sym_top = occ.addLine(corners[3], arc_pts[0])        # x = 0 from the surface down to the crown
        sym_core = occ.addLine(arc_pts[-1], arc_pts[0])      # x = 0 through the opening
        sym_bottom = occ.addLine(arc_pts[-1], corners[0])    # x = 0 from the invert down to the bottom
        box = [occ.addLine(corners[i], corners[i + 1]) for i in range(3)]
        occ.addPlaneSurface([occ.addCurveLoop(outline + [-sym_core])])
        occ.addPlaneSurface([occ.addCurveLoop(box + [sym_top] + outline + [sym_bottom])])
        occ.removeAllDuplicates()
        occ.synchronize()
        surfaces = [tag for _, tag in gmsh.model.getEntities(2)]
        core_tag = _surface_holding(surfaces, (0.5 * verts[1][0], geo["yc"] - 1e-3 * geo["r"]))
        rock_tag = [s for s in surfaces if s != core_tag]
        if len(rock_tag) != 1:
            raise RuntimeError(f"gmsh made {len(surfaces)} surfaces, expected 2")
        wall_curves = sorted({abs(c) for _, c in gmsh.model.getBoundary([(2, core_tag)], oriented=False)}
                             & {abs(c) for _, c in gmsh.model.getBoundary([(2, rock_tag[0])], oriented=False)})
        _size_field(wall_curves, hw, hf)
        gmsh.model.mesh.generate(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        index = np.zeros(int(tags.max()) + 1, np.int64)
        index[tags.astype(np.int64)] = np.arange(len(tags))
        p = xyz.reshape(-1, 3)[:, :2].copy()
        tri, is_core = [], []
        for s in (rock_tag[0], core_tag):
            types, _, nodes = gmsh.model.mesh.getElements(2, s)
            for typ, nd in zip(types, nodes):
                if typ != 2:
                    raise RuntimeError(f"gmsh made elements of type {typ}, expected 3-node triangles")
                tri.append(index[nd.astype(np.int64)].reshape(-1, 3))
                is_core.append(np.full(len(tri[-1]), s == core_tag))
    finally:
        gmsh.finalize()
    t = np.concatenate(tri)
    is_core = np.concatenate(is_core)
    p, t = _mirrored(p, t, tol=1e-9 * max(x1, y1 - y0))
    marks = {k: np.array(v, float) for k, v in marks.items()}
    marks["left"] = marks["right"] * [-1.0, 1.0]
    return p, t, np.concatenate([is_core, is_core]), marks


def _surface_holding(surfaces, xy):
    """The surface whose bounding box holds ``xy`` and is the smallest (the opening's)."""
    best, area = None, math.inf
    for s in surfaces:
        x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(2, s)
        if x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1 and (x1 - x0) * (y1 - y0) < area:
            best, area = s, (x1 - x0) * (y1 - y0)
    return best


def _size_field(wall_curves, hw, hf):
    """h = hw on the wall curves, growing at GROWTH per metre of distance, capped at hf."""
    fld = gmsh.model.mesh.field
    longest = max(gmsh.model.occ.getMass(1, c) for c in wall_curves)
    dist = fld.add("Distance")
    fld.setNumbers(dist, "CurvesList", wall_curves)
    fld.setNumber(dist, "Sampling", max(20, math.ceil(4.0 * longest / hw) + 1))
    thr = fld.add("Threshold")
    for name, value in (("InField", dist), ("SizeMin", hw), ("SizeMax", hf), ("DistMin", 0.0),
                        ("DistMax", max((hf - hw) / GROWTH, 1e-12))):
        fld.setNumber(thr, name, value)
    fld.setAsBackgroundMesh(thr)
    for name, value in (("Mesh.MeshSizeExtendFromBoundary", 0), ("Mesh.MeshSizeFromPoints", 0),
                        ("Mesh.MeshSizeFromCurvature", 0), ("Mesh.Algorithm", 6), ("Mesh.ElementOrder", 1),
                        ("Mesh.MeshSizeMax", hf), ("Mesh.MeshSizeMin", 0.0)):
        gmsh.option.setNumber(name, value)


def _mirrored(p, t, tol):
    """The right half's mesh (x >= 0) plus its mirror image about x = 0, sharing the nodes on x = 0."""
    used = np.unique(t)                                  # drop nodes no triangle uses (arc centres)
    renum = np.full(len(p), -1, np.int64)
    renum[used] = np.arange(len(used))
    p, t = p[used], renum[t]
    on_axis = np.abs(p[:, 0]) <= tol
    p[on_axis, 0] = 0.0
    off = np.flatnonzero(~on_axis)
    image = np.arange(len(p))
    image[off] = len(p) + np.arange(len(off))
    q = np.vstack([p, p[off] * [-1.0, 1.0]])
    t = _counter_clockwise(p, t)
    mirror = image[t][:, [0, 2, 1]]                      # reflection flips orientation: swap two corners
    return q, np.vstack([t, mirror])


def _counter_clockwise(p, t):
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    t = t.copy()
    t[cross < 0] = t[cross < 0][:, [0, 2, 1]]
    return t


# --------------------------------------------------------------------------- solve

class _Solution:
    """A displacement field on one mesh with point evaluation in the element holding each point."""

    def __init__(self, basis, u, lam, mu):
        self.basis, self.u, self.lam, self.mu = basis, u, lam, mu
        m = basis.mesh
        self._corners = m.p[:, m.t]                      # (2, 3, k)
        self._tree = cKDTree(self._corners.mean(axis=1).T)

    def _locate(self, pts):
        """Triangle holding each point (the most interior of the near candidates), ValueError if none."""
        nel = self._corners.shape[2]
        cells = np.full(len(pts), -1, np.int64)
        worst = np.full(len(pts), -np.inf)
        _, cand = self._tree.query(pts, min(16, nel))
        cand = cand.reshape(len(pts), -1)
        for j in range(cand.shape[1]):
            score = self._barycentric(pts, cand[:, j]).min(axis=1)
            better = score > worst
            cells[better], worst[better] = cand[better, j], score[better]
        tol = 1e-9
        for i in np.flatnonzero(worst < -tol):           # rare: a long sliver; search every triangle
            score = self._barycentric(np.repeat(pts[i:i + 1], nel, axis=0), np.arange(nel)).min(axis=1)
            cells[i], worst[i] = int(np.argmax(score)), float(score.max())
        if np.any(worst < -tol):
            bad = pts[worst < -tol][0]
            raise ValueError(f"point ({bad[0]:g}, {bad[1]:g}) m is outside this mesh (in the opening, or "
                             f"outside the block)")
        return cells

    def _barycentric(self, pts, cells):
        a, b, c = (self._corners[:, i, cells].T for i in range(3))
        d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        l1 = ((pts[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (pts[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])) / d
        l2 = ((b[:, 0] - a[:, 0]) * (pts[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (pts[:, 0] - a[:, 0])) / d
        return np.column_stack([1.0 - l1 - l2, l1, l2])

    def _fields(self, points):
        """Displacement (n, 2) and its gradient (2, 2, n), G[i, j] = du_i/dx_j, at the points."""
        pts = _as_points(points)
        cells = self._locate(pts)
        b = self.basis
        X = b.mapping.invF(pts.T[:, :, None], tind=cells)
        val = np.zeros((2, len(pts)))
        grad = np.zeros((2, 2, len(pts)))
        for k in range(b.Nbfun):
            phi = b.elem.gbasis(b.mapping, X, k, tind=cells)[0]
            coef = self.u[b.element_dofs[k, cells]]
            val += np.asarray(phi)[..., 0] * coef
            grad += phi.grad[..., 0] * coef
        return val.T, grad

    def displacement(self, points):
        return self._fields(points)[0]

    def stress(self, points):
        _, G = self._fields(points)
        exx, eyy, exy = G[0, 0], G[1, 1], 0.5 * (G[0, 1] + G[1, 0])
        tr = self.lam * (exx + eyy)
        return np.column_stack([tr + 2 * self.mu * exx, tr + 2 * self.mu * eyy, 2 * self.mu * exy])


def _as_points(points):
    pts = np.asarray(points, float)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be (n, 2) [m], got shape {np.shape(points)}")
    return pts


def _solve(p, t, lam, mu, rho_g, geo, order):
    """Plane-strain gravity solve on the triangles: rollers on x = +-x1, the bottom fixed."""
    mesh = MeshTri(np.ascontiguousarray(p.T), np.ascontiguousarray(t.T))
    basis = Basis(mesh, ElementVector(ElementTriP2() if order == 2 else ElementTriP1()))

    @BilinearForm
    def stiffness(u, v, _):
        eu, ev = sym_grad(u), sym_grad(v)
        return 2.0 * mu * ddot(eu, ev) + lam * trace(eu) * trace(ev)

    @LinearForm
    def weight(v, _):
        return -rho_g * v[1]

    K = asm(stiffness, basis)
    f = asm(weight, basis)
    x1, y0 = geo["x1"], geo["y0"]
    tol = 1e-9 * max(x1, geo["y1"] - y0)
    sides = basis.get_dofs(lambda x: np.abs(np.abs(x[0]) - x1) <= tol).all("u^1")
    bottom = basis.get_dofs(lambda x: np.abs(x[1] - y0) <= tol).all()
    fixed = np.unique(np.concatenate([sides, bottom]))
    A, b, _, interior = condense(K, f, D=fixed)
    u = np.zeros(basis.N)
    # symmetric positive definite: SuperLU in symmetric mode (no pivoting, an A + A^T ordering), 5-20x
    # faster than spsolve's defaults on these meshes
    lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    u[interior] = lu.solve(b)
    return _Solution(basis, u, lam, mu)
