"""The far-field continuum model: where the DEM zone lies and what stress it carries.

``FarField`` joins a mesh with named groups (:mod:`fem.mesh`), a virgin
stress (assigned: ``geostatic``, ``uniform``; or computed: ``gravity``, a
plane-strain P2 solve under self-weight) and the DEM zone's boundary
(:mod:`fem.zone`). One query serves every kind: :meth:`FarField.stress_at`
at any points in the mesh, :meth:`FarField.gauss_points` at the quadrature
points. Tension positive, components ``(sxx, syy, sxy)`` [Pa].
"""
from pathlib import Path

import numpy as np
from skfem import Basis, ElementTriP1

from .elasticity import boundary_flux, check_material, skfem_mesh, solve_elastic, vector_at, vector_basis
from .locate import Locator
from .mesh import MeshError, read_msh
from .vtkfile import put, save, tensor9
from .zone import loop_dof_nodes, outline, zone_loops

#: gravitational acceleration [m/s^2]
G = 9.81
LOADS = ("gravity", "geostatic", "uniform")


class FarField:
    """Virgin stress of a 2D continuum model with a DEM zone.

    Parameters
    ----------
    mesh : fem.mesh.FEMesh
        With the surface ``dem_group`` and at least one other surface.
    E, nu : float
        Young's modulus [Pa] and Poisson's ratio of the rock mass.
    density : float
        Bulk density [kg/m^3].
    load : {"gravity", "geostatic", "uniform"}
        ``gravity``: elastic solve under self-weight, rollers on the line
        groups ``left`` and ``right``, ``bottom`` fixed. ``geostatic``:
        ``syy = -density g (surface_y - y)``, ``sxx = K0 syy + sxx_tectonic``,
        ``sxy = 0``, assigned without a load case. ``uniform``: ``stress``.
    dem_group : str
        The DEM zone's surface group.
    surface_y : float, optional
        Ground surface level for ``geostatic`` [m] (default: the mesh's top).
    K0 : float
        Lateral stress ratio for ``geostatic``.
    sxx_tectonic : float
        Added horizontal stress for ``geostatic`` [Pa].
    stress : (3,) float
        ``(sxx, syy, sxy)`` for ``uniform`` [Pa].
    order : int
        Lagrange order of the FE space (2: P2, mid-side nodes on interfaces).
    g : float
        Gravitational acceleration [m/s^2].
    solution : fem.elasticity.Solution, optional
        For ``gravity``: a solve done elsewhere (the user's own, see
        :meth:`from_skfem`) instead of insitu's; its ``u`` may be None when
        only the stress is known.
    """

    def __init__(self, mesh, E, nu, density, load="gravity", *, dem_group="dem", surface_y=None, K0=0.5,
                 sxx_tectonic=0.0, stress=None, order=2, g=G, solution=None):
        check_material(E, nu, density)
        if load not in LOADS:
            raise ValueError(f"load: expected one of {', '.join(LOADS)}, got {load!r}")
        if order not in (1, 2):
            raise ValueError(f"order: expected 1 or 2, got {order!r}")
        mesh.require(surfaces=[dem_group])
        if len(mesh.surfaces) < 2:
            raise MeshError(f"{mesh.source}: the DEM surface '{dem_group}' is the only surface group; "
                            "at least one continuum surface (e.g. 'rock') was expected around it")
        if np.any(mesh.areas() <= 0):
            raise MeshError(f"{mesh.source}: {np.count_nonzero(mesh.areas() <= 0)} degenerate triangles")
        self.mesh, self.E, self.nu, self.density, self.load = mesh, float(E), float(nu), float(density), load
        self.dem_group, self.order, self.g = dem_group, order, float(g)
        self.skm = skfem_mesh(mesh)
        self.locator = Locator(mesh.p, mesh.t)
        self.solution = None
        if load == "gravity" and solution is not None:
            self.solution = solution
        elif load == "gravity":
            mesh.require(lines=list(self.SUPPORTS))
            self.solution = solve_elastic(mesh, E, nu, body=(0.0, -density * g),
                                          fixed={"left": "x", "right": "x", "bottom": "xy"}, order=order)
        elif solution is not None:
            raise ValueError(f"solution: a solve stands for load 'gravity', not {load!r}")
        elif load == "geostatic":
            self.surface_y = float(mesh.p[:, 1].max() if surface_y is None else surface_y)
            self.K0, self.sxx_tectonic = float(K0), float(sxx_tectonic)
        else:
            if stress is None or np.shape(stress) != (3,):
                raise ValueError(f"stress: uniform load needs (sxx, syy, sxy) in Pa, got {stress!r}")
            self.uniform = np.asarray(stress, float)
        self._loops = zone_loops(mesh, self.skm, dem_group)
        across = {name for lp in self._loops for name in lp.neighbour}
        if not across.intersection(set(mesh.surfaces) - {dem_group}):
            raise MeshError(f"{mesh.source}: the DEM surface '{dem_group}' borders no continuum surface "
                            f"(only {', '.join(sorted(across))}); it must lie inside the rock")

    @classmethod
    def from_msh(cls, path, E, nu, density, load="gravity", **kw):
        """Read a gmsh ``.msh`` (2D, named physical groups) and build the model (see the class)."""
        return cls(read_msh(path), E, nu, density, load, **kw)

    @classmethod
    def from_skfem(cls, mesh, E, nu, density, load="gravity", dem_group="dem", displacement=None, stress=None,
                   **kw):
        """A user's scikit-fem model in memory.

        Parameters
        ----------
        mesh : skfem.MeshTri
            ``mesh.subdomains`` names the element sets (``dem_group`` is the
            DEM zone, every other one continuum); ``mesh.boundaries`` the
            facet sets (``left``, ``right`` rollers and ``bottom`` fixed are
            the supports of insitu's own gravity solve, its round trip and the
            excavation's far field). Node ``v`` of the mesh is FE node ``v``;
            the mid-side node of facet ``f`` (P2) is ``mesh.p.shape[1] + f``.
        E, nu, density, load, dem_group
            As the class.
        displacement : (skfem.Basis, (N,) ndarray), optional
            The user's own solve (``ElementVector`` of ``ElementTriP1`` or
            ``ElementTriP2`` on ``mesh``), for ``load = "gravity"``: its field is
            taken exactly (the stress reproduced to round-off at any point).
        stress : ((q, 2) ndarray, (q, 3) ndarray), optional
            Or the user's stresses ``(sxx, syy, sxy)`` [Pa] at their own
            quadrature points: fitted linearly in each element (exact for a P2
            solve given three points an element, e.g. ``intorder=2``).

        Raises
        ------
        ValueError
            Naming the argument: not a MeshTri, no subdomains, a basis on
            another mesh or of another element, a stress point outside the
            mesh, an element without stress points.
        """
        from .skfem_model import solution_of, to_femesh

        femesh = to_femesh(mesh)
        if displacement is not None and stress is not None:
            raise ValueError("displacement, stress: give one (the user's solve or its stresses), not both")
        solution = None
        if displacement is not None or stress is not None:
            if load != "gravity":
                raise ValueError(f"load: a user's own solve (displacement= or stress=) is taken as the gravity "
                                 f"solve of the virgin state: load must be 'gravity', got {load!r}")
            solution = solution_of(femesh, E, nu, kw.get("order", 2), displacement, stress)
        return cls(femesh, E, nu, density, load, dem_group=dem_group, solution=solution, **kw)

    @property
    def supported(self):
        """The mesh has the supports of a gravity solve (line groups ``left``, ``right``, ``bottom``)."""
        return all(name in self.mesh.lines for name in self.SUPPORTS)

    @property
    def has_displacement(self):
        """The far field's displacement is known (a gravity solve with its DOFs)."""
        return self.solution is not None and self.solution.u is not None

    # ------------------------------------------------------------- stress
    def _formula(self, x):
        if self.load == "uniform":
            return np.tile(self.uniform, (len(x), 1))
        syy = -self.density * self.g * (self.surface_y - x[:, 1])
        return np.column_stack([self.K0 * syy + self.sxx_tectonic, syy, np.zeros(len(x))])

    def stress_at(self, points):
        """Virgin stress ``(sxx, syy, sxy)`` [Pa] at points (m, 2) [m].

        From the solution of the element holding each point (a point on an
        edge takes one of its elements); points outside the mesh raise
        :class:`fem.locate.OutsideMeshError`.
        """
        x = np.atleast_2d(np.asarray(points, float))
        elem, bary = self.locator.find(x, "stress points")
        if self.solution is None:
            return self._formula(x)
        return np.einsum("mk,mkc->mc", bary, self.solution.corner_stress[elem])

    def displacement_at(self, points):
        """FE displacement [m] at points (m, 2), for ``gravity`` (None for an assigned stress)."""
        if not self.has_displacement:
            return None
        x = np.atleast_2d(np.asarray(points, float))
        elem, bary = self.locator.find(x, "displacement points")
        return vector_at(self.solution.basis, self.solution.u, elem, bary)

    def gauss_points(self, group=None, intorder=2):
        """Quadrature points of the mesh (or of one surface ``group``).

        Returns
        -------
        xy : (q, 2) float
            Coordinates [m].
        weights : (q,) float
            Quadrature weights [m^2] (they sum to the area).
        stress : (q, 3) float
            ``(sxx, syy, sxy)`` [Pa].
        """
        elements = None if group is None else self._group(group)
        basis = Basis(self.skm, ElementTriP1(), intorder=intorder, elements=elements)
        xy = basis.mapping.F(basis.X)                    # (2, k, nq)
        w = np.asarray(basis.dx)                         # (k, nq)
        xy = xy.reshape(2, -1).T
        if self.solution is None:
            s = self._formula(xy)
        else:
            X = basis.X
            bary = np.vstack([1 - X[0] - X[1], X[0], X[1]])          # (3, nq)
            e = basis.tind if elements is not None else np.arange(len(self.mesh.t))
            s = np.einsum("kq,ekc->eqc", bary, self.solution.corner_stress[e]).reshape(-1, 3)
        return xy, w.ravel(), s

    def _group(self, group):
        self.mesh.require(surfaces=[group])
        return self.mesh.surfaces[group]

    # ------------------------------------------------------------- the DEM zone
    def dem_boundary(self):
        """The DEM zone's boundary: outer loop first (counter-clockwise), holes after (clockwise) [m]."""
        return [self.mesh.p[lp.nodes].copy() for lp in self._loops]

    def dem_outline(self):
        """The DEM zone's outline [m]: :meth:`dem_boundary` with the second-order mesh's curved edges
        drawn as curves (:func:`fem.zone.outline`); the corner-node polygon of a first-order mesh."""
        return [outline(self.mesh, lp) for lp in self._loops]

    def n_nodes(self):
        """Number of FE nodes (corners, plus mid-side nodes for P2)."""
        return len(self.mesh.p) + (self.skm.facets.shape[1] if self.order == 2 else 0)

    def node_coordinates(self, ids):
        """Coordinates [m] of FE node ids (corner ``v``, or ``n_vertices + facet`` for a mid-side node)."""
        ids = np.asarray(ids, np.int64)
        nv = len(self.mesh.p)
        xy = np.empty((len(ids), 2))
        corner = ids < nv
        xy[corner] = self.mesh.p[ids[corner]]
        f = self.skm.facets[:, ids[~corner] - nv]
        xy[~corner] = 0.5 * (self.mesh.p[f[0]] + self.mesh.p[f[1]])
        return xy

    def interfaces(self):
        """The DEM zone's boundary as runs named by what lies across.

        Returns
        -------
        list of dict
            One per run of equal neighbour along a loop: ``name`` (``rock``,
            ``tunnel``, a line group, ...), ``loop`` (index into
            :meth:`dem_boundary`), ``ids`` (FE nodes in order, both ends
            included), ``xy`` [m], ``closed`` (the run is the whole loop).
        """
        out = []
        nv = len(self.mesh.p)
        for li, lp in enumerate(self._loops):
            ids = loop_dof_nodes(lp, nv, self.order)
            step = 1 if self.order == 1 else 2
            names = lp.neighbour
            k = len(names)
            cuts = [i for i in range(k) if names[i] != names[i - 1]]
            if not cuts:
                out.append({"name": names[0], "loop": li, "ids": ids, "xy": self.node_coordinates(ids),
                            "closed": True})
                continue
            for a, b in zip(cuts, cuts[1:] + [cuts[0] + k]):
                idx = np.arange(a * step, b * step + 1) % len(ids)
                run = ids[idx]
                out.append({"name": names[a], "loop": li, "ids": run, "xy": self.node_coordinates(run),
                            "closed": False})
        return out

    def interface_nodes(self, neighbour=None):
        """FE nodes on the DEM zone's boundary, loop by loop in order.

        Parameters
        ----------
        neighbour : str, optional
            Only the stretches across which this group lies (e.g. ``"rock"``
            or ``"tunnel"``).

        Returns
        -------
        ids : (k,) int
            FE node ids (see :meth:`node_coordinates`), each once.
        xy : (k, 2) float
            Their coordinates [m].
        """
        if neighbour is None:
            nv = len(self.mesh.p)
            ids = np.concatenate([loop_dof_nodes(lp, nv, self.order) for lp in self._loops])
        else:
            runs = [r for r in self.interfaces() if r["name"] == neighbour]
            if not runs:
                have = sorted({r["name"] for r in self.interfaces()})
                raise ValueError(f"neighbour: the DEM zone borders {', '.join(have)}, not {neighbour!r}")
            ids = np.concatenate([r["ids"] for r in runs])
            _, first = np.unique(ids, return_index=True)
            ids = ids[np.sort(first)]
        return ids, self.node_coordinates(ids)

    def interface_edges(self):
        """The FE edges of the DEM zone's boundary, loop by loop in order, with their trace nodes.

        Returns
        -------
        dict
            ``nodes`` (e, order + 1) int: FE node ids of each edge in trace
            order (start corner, [mid-side node,] end corner), so that the
            trace shape functions of :func:`trace_shapes` at the edge
            coordinate s ∈ [0, 1] belong to these columns; ``a``, ``b``
            (e, 2): the end corners [m]; ``neighbour`` (e,) str: what lies
            across; ``kind`` (e,) str: ``interface`` (a continuum surface
            across: the hand-over), ``support`` (the model's boundary where
            the far field is held: the gravity solve's ``left``, ``right``,
            ``bottom``, or any outside edge of an assigned stress) or ``free``
            (a traction-free outside edge of the gravity solve: the ground
            surface, an opening); ``loop`` (e,) int: index into
            :meth:`dem_boundary`; ``element`` (e,) int: the zone triangle.
        """
        nv = len(self.mesh.p)
        rows, a, b, names, loop, elem = [], [], [], [], [], []
        for li, lp in enumerate(self._loops):
            start, end = lp.nodes, np.roll(lp.nodes, -1)
            cols = [start, nv + lp.facets, end] if self.order == 2 else [start, end]
            rows.append(np.column_stack(cols))
            a.append(self.mesh.p[start])
            b.append(self.mesh.p[end])
            names += list(lp.neighbour)
            loop.append(np.full(len(start), li))
            elem.append(lp.elements)
        names = np.array(names)
        return {"nodes": np.vstack(rows).astype(np.int64), "a": np.vstack(a), "b": np.vstack(b),
                "neighbour": names, "kind": np.array([self._edge_kind(n) for n in names]),
                "loop": np.concatenate(loop), "element": np.concatenate(elem)}

    #: line groups where the gravity solve holds the model (the rest of its outline is traction-free)
    SUPPORTS = ("left", "right", "bottom")

    def _edge_kind(self, neighbour):
        if neighbour in self.mesh.surfaces:
            return "interface"
        if self.load == "gravity" and neighbour not in self.SUPPORTS:
            return "free"
        return "support"

    def nodal_forces(self, stress=None, kinds=None):
        """Consistent nodal forces ``f_n = ∫ N_n sigma n ds`` on the DEM zone's boundary [N/m].

        ``n`` is the zone's outward normal, so ``f`` is the force the
        surrounding material exerts on the zone (what the zone's boundary
        particles must receive as reactions). The virgin stress is evaluated
        by the divergence theorem over the zone's elements,
        ``∫ (B^T sigma - N^T b) dA`` (:func:`fem.elasticity.boundary_flux`):
        variationally consistent, so the forces balance the zone's weight
        exactly and, loaded on the rock, give the virgin solution back
        exactly, even on a coarse mesh whose P2 stress is not in pointwise
        equilibrium. A given ``stress`` field is integrated along the edges
        instead (the FE's own shape functions, quadratic for P2, and 3 Gauss
        points per edge).

        Parameters
        ----------
        stress : callable, optional
            ``stress(points (m, 2)) -> (m, 3)`` to integrate instead of the
            virgin stress (e.g. a DEM-derived field).
        kinds : sequence of str, optional
            Integrate only the edges of these kinds of :meth:`interface_edges`
            (e.g. ``("interface",)`` for the hand-over); the nodes returned are
            then those of these edges. Default: every edge.

        Returns
        -------
        ids : (k,) int
            Node ids, as :meth:`interface_nodes` (or of the chosen edges, in
            the order they first appear).
        forces : (k, 2) float
        """
        e = self.interface_edges()
        keep = np.ones(len(e["a"]), bool) if kinds is None else np.isin(e["kind"], list(kinds))
        if kinds is None:
            ids, _ = self.interface_nodes()
        else:
            flat = e["nodes"][keep].ravel()
            _, first = np.unique(flat, return_index=True)
            ids = flat[np.sort(first)]
        forces = np.zeros((len(ids), 2))
        if not np.any(keep):
            return ids, forces
        if stress is None:
            return ids, self._flux(ids, e, keep)
        s_q, w_q = np.polynomial.legendre.leggauss(3)
        s_q, w_q = 0.5 * (s_q + 1.0), 0.5 * w_q
        shape = trace_shapes(s_q, self.order).T                                 # (order + 1, 3)
        a, b = e["a"][keep], e["b"][keep]
        d = b - a
        normal = np.column_stack([d[:, 1], -d[:, 0]])         # |d| n: outward (the zone is on the left)
        pts = (a[:, None, :] + s_q[None, :, None] * d[:, None, :]).reshape(-1, 2)   # (e * 3, 2)
        sig = np.asarray(stress(pts), float).reshape(len(a), 3, 3)
        tx = sig[..., 0] * normal[:, None, 0] + sig[..., 2] * normal[:, None, 1]
        ty = sig[..., 2] * normal[:, None, 0] + sig[..., 1] * normal[:, None, 1]
        t = np.stack([tx, ty], axis=-1) * w_q[None, :, None]                    # (e, 3, 2), |d| included
        rows = _rows(ids, e["nodes"][keep])                                     # (e, order + 1)
        for k in range(rows.shape[1]):
            np.add.at(forces, rows[:, k], np.einsum("q,eqc->ec", shape[k], t))
        return ids, forces

    def _flux(self, ids, edges, keep):
        """Virgin-stress nodal forces at ``ids`` by the flux of the zone elements along the chosen edges."""
        zone = self.mesh.surfaces[self.dem_group]
        body = (0.0, 0.0) if self.load == "uniform" else (0.0, -self.density * self.g)
        if self.has_displacement:
            basis, f = boundary_flux(self.skm, self.order, zone, self.E, self.nu, body, u=self.solution.u)
        else:
            field = self._formula if self.solution is None else self.stress_at
            basis, f = boundary_flux(self.skm, self.order, zone, self.E, self.nu, body, stress=field)
        forces = f[self.node_dofs(ids, basis)]
        if not np.all(keep):
            # a node shared with an edge left out: only the part its chosen edges carry (the trace share)
            forces = forces * self._edge_share(ids, edges, keep)[:, None]
        return forces

    def _edge_share(self, ids, edges, keep):
        """Fraction of each node's boundary length (trace-weighted) that lies on the chosen edges."""
        length = np.linalg.norm(edges["b"] - edges["a"], axis=1)
        w = np.array([1.0 / 6, 2.0 / 3, 1.0 / 6]) if self.order == 2 else np.array([0.5, 0.5])   # ∫ N ds / length
        part = length[:, None] * w[None, :]                                     # (e, order + 1)
        rows = _rows(ids, edges["nodes"])
        there = rows >= 0
        on, total = np.zeros(len(ids)), np.zeros(len(ids))
        np.add.at(total, rows[there], part[there])
        np.add.at(on, rows[there & keep[:, None]], part[there & keep[:, None]])
        return np.where(total > 0, on / np.maximum(total, 1e-300), 0.0)

    def node_dofs(self, ids, basis=None):
        """(k, 2) displacement DOFs (x, y) of FE node ids in the P1/P2 basis of the solution (or ``basis``)."""
        ids = np.asarray(ids, np.int64)
        b, nv = basis if basis is not None else self.basis(), len(self.mesh.p)
        out = np.empty((len(ids), 2), np.int64)
        corner = ids < nv
        out[corner] = b.nodal_dofs[:, ids[corner]].T
        if not np.all(corner):                      # mid-side nodes (P2; a P1 basis has no facet DOFs)
            out[~corner] = b.facet_dofs[:, ids[~corner] - nv].T
        return out

    def basis(self):
        """The vector P1/P2 basis of the far field (the solution's, or a new one on the mesh)."""
        if self.solution is not None and self.solution.basis is not None:
            return self.solution.basis
        return vector_basis(self.skm, self.order)

    def rock_solution(self, ids, forces):
        """The gravity solve with the DEM zone taken out and ``forces`` on its interface nodes.

        What a later coupling does at each step: the rock alone, under its own
        weight, the side rollers and fixed base of the virgin solve, loaded at
        the FE nodes ``ids`` by ``forces`` (the force the zone exerts on the
        rock [N/m]). With the consistent nodal forces of the virgin stress
        (``-nodal_forces()``) it gives back the virgin displacement.

        Returns
        -------
        fem.elasticity.Solution
            On the rock's elements; ``held`` names the DOFs holding a
            floating part (a tunnel core surrounded by the zone) against
            rigid motion.
        """
        if self.load != "gravity":
            raise ValueError("rock_solution: needs the far field solved under gravity (load = 'gravity')")
        self.mesh.require(lines=list(self.SUPPORTS))
        rock = np.flatnonzero(self.mesh.group_of_element() != list(self.mesh.surfaces).index(self.dem_group))
        dofs = self.node_dofs(ids)
        f = np.asarray(forces, float)
        if f.shape != dofs.shape:
            raise ValueError(f"forces: expected {dofs.shape} for {len(dofs)} nodes, got {f.shape}")
        return solve_elastic(self.mesh, self.E, self.nu, body=(0.0, -self.density * self.g),
                             fixed={"left": "x", "right": "x", "bottom": "xy"}, order=self.order,
                             elements=rock, point_loads=(dofs.ravel(), f.ravel()))

    def check_inside(self, polygon, name="domain.polygon"):
        """Raise ValueError unless every vertex and edge sample of ``polygon`` lies in the mesh."""
        poly = np.asarray(polygon, float)
        seg = np.linspace(0.0, 1.0, 9)[:-1]
        pts = (poly[:, None, :] + seg[None, :, None] * (np.roll(poly, -1, 0) - poly)[:, None, :]).reshape(-1, 2)
        try:
            self.locator.find(pts, f"points of {name}")
        except ValueError as e:
            raise ValueError(f"{name}: the DEM zone is not inside the far-field mesh {self.mesh.source}: {e}") \
                from None

    # ------------------------------------------------------------- output
    def nodal_stress(self):
        """(n_vertices, 3) stress at the mesh nodes [Pa]: area-weighted mean of the elements' corner values."""
        if self.solution is None:
            return self._formula(self.mesh.p)
        area = self.mesh.areas()
        acc = np.zeros((len(self.mesh.p), 3))
        wsum = np.zeros(len(self.mesh.p))
        for k in range(3):
            np.add.at(acc, self.mesh.t[:, k], area[:, None] * self.solution.corner_stress[:, k])
            np.add.at(wsum, self.mesh.t[:, k], area)
        return acc / wsum[:, None]

    def write_vtu(self, path, extra=None, displacement=None, stress=None, gauss=True):
        """Write ``path`` (.vtu) for ParaView, and the Gauss points beside it as ``<stem>_gauss.vtu``.

        Point data: ``displacement`` (3-vector, zeros for an assigned stress)
        [m] and ``stress`` (nodal projection, 3x3 tensor, components ``XX``
        ... ``ZZ``, ``ZZ`` the plane-strain ``nu (sxx + syy)``) [Pa] -- the
        virgin state's, or the given ``displacement`` (n_vertices, 2) and
        ``stress`` (n_vertices, 3) of a later one -- and any
        ``extra`` ``{name: ((n_vertices, k) values, unit)}``; cell data:
        ``group`` (index into the field data ``groups``, -1 for none) and
        ``element_stress`` (element centroid; with ``stress``, its corners' mean). The
        Gauss-point file has ``stress`` and ``weight`` [m^2] at each
        quadrature point (``gauss=False``: not written). Units are in the field
        data ``units``. Each file is written under a temporary name and renamed.
        """
        import pyvista as pv

        path = Path(path)
        n = len(self.mesh.p)
        pts = np.column_stack([self.mesh.p, np.zeros(n)])
        disp = np.zeros((n, 3))
        if self.solution is None:
            centre = self._formula(self.mesh.p[self.mesh.t].mean(axis=1))
        else:
            if self.has_displacement:
                disp[:, :2] = self.solution.displacement_at_nodes()
            centre = self.solution.corner_stress.mean(axis=1)
        if displacement is not None:
            disp[:, :2] = displacement
        if stress is not None:
            centre = np.asarray(stress, float)[self.mesh.t].mean(axis=1)
        grid = pv.UnstructuredGrid({pv.CellType.TRIANGLE: self.mesh.t.astype(np.int64)}, pts)
        put(grid.point_data, "displacement", disp)
        put(grid.point_data, "stress", tensor9(self.nodal_stress() if stress is None else stress, self.nu))
        grid.cell_data["group"] = self.mesh.group_of_element().astype(np.int32)
        put(grid.cell_data, "element_stress", tensor9(centre, self.nu))
        grid.field_data["groups"] = np.array(list(self.mesh.surfaces))
        for name, values in (extra or {}).items():
            put(grid.point_data, name, values[0])
        save(grid, path, {"displacement": "m", "stress": "Pa", "element_stress": "Pa", "group": "-",
                          **{name: unit for name, (_, unit) in (extra or {}).items()}})
        if not gauss:
            return path
        xy, w, st = self.gauss_points()
        cloud = pv.PolyData(np.column_stack([xy, np.zeros(len(w))])).cast_to_unstructured_grid()
        put(cloud.point_data, "stress", tensor9(st, self.nu))
        cloud.point_data["weight"] = w
        save(cloud, path.with_name(path.stem + "_gauss.vtu"), {"stress": "Pa", "weight": "m^2"})
        return path


def _rows(ids, nodes):
    """Rows of ``ids`` holding each FE node id in ``nodes`` (any shape), -1 for a node not in ``ids``."""
    ids, nodes = np.asarray(ids, np.int64), np.asarray(nodes, np.int64)
    lookup = np.full(max(int(ids.max(initial=-1)), int(nodes.max(initial=-1))) + 1, -1, np.int64)
    lookup[ids] = np.arange(len(ids))
    return lookup[nodes]


def trace_shapes(s, order):
    """Shape functions of an edge's trace at edge coordinates ``s`` ∈ [0, 1].

    Parameters
    ----------
    s : (m,) array_like
        Position along the edge from its start corner (0) to its end (1).
    order : int
        1: linear ``[1 - s, s]``; 2: quadratic ``[(1-s)(1-2s), 4s(1-s),
        s(2s-1)]`` (start corner, mid-side node, end corner).

    Returns
    -------
    (m, order + 1) ndarray
        Each row sums to 1.
    """
    s = np.asarray(s, float)
    if order == 1:
        return np.column_stack([1.0 - s, s])
    if order == 2:
        return np.column_stack([(1.0 - s) * (1.0 - 2.0 * s), 4.0 * s * (1.0 - s), s * (2.0 * s - 1.0)])
    raise ValueError(f"order: expected 1 or 2, got {order!r}")


__all__ = ["FarField", "G", "LOADS", "trace_shapes"]
