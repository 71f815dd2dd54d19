"""The hand-over: the interface between the installed DEM zone and the far-field FE model.

After installation the zone's boundary particles are held at their places by
reactions, which stand in for the surrounding rock. A later excavation
coupling replaces that support by the FE model; what it needs is fixed here:

* the FE nodes on the zone's boundary (every DOF-carrying node: corners, and
  mid-side nodes for P2), by interface (``rock``, ``tunnel``, ...);
* for every boundary particle the FE edge it lies on, its edge coordinate
  ``s`` and the weights ``N(s)`` of that edge's trace shape functions
  (:func:`fem.trace_shapes`: linear for P1, quadratic for P2);
* the maps both ways, transposes of each other: particle forces to nodal
  forces ``f_n = sum_p N_n(s_p) F_p`` (:meth:`Handover.to_nodes`), nodal
  displacements to particle displacements ``u_p = sum_n N_n(s_p) u_n``
  (:meth:`Handover.to_particles`);
* the check: the reactions mapped to the nodes against the consistent nodal
  forces of the virgin stress ``f_FE = ∫ N^T sigma n ds``
  (:func:`force_balance`, docs/formats.md's definitions).

Both the particle reactions and ``f_FE`` are the force the surrounding
material exerts on the zone [N per metre of thickness].

Files (:func:`write`, :func:`load`): ``handover.npz`` (arrays, readable with
``numpy.load``) and ``handover.json`` (schema, units, names, the check, and
what each array holds).
"""
import json
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from fem import trace_shapes

SCHEMA = "insitu.handover/1"
#: bounds of the hand-over check: resultant and nodal rms error of the mapped reactions
FORCE_BALANCE_BOUNDS = {"resultant": 0.005, "nodal_rms": 0.05}
#: what each array of handover.npz holds (also written into handover.json)
ARRAYS = {
    "node_ids": "(k,) int: FE node ids in the far-field mesh (corner v < n_vertices; mid-side node "
                "n_vertices + skfem facet), interface by interface, loop order",
    "node_xy": "(k, 2) float [m]: their coordinates",
    "node_interface": "(k,) int: index into interfaces (a node where two interfaces meet: the first)",
    "node_force_fe": "(k, 2) float [N/m]: consistent nodal forces of the virgin stress, ∫ N^T sigma n ds, "
                     "n the zone's outward normal (the force of the surrounding rock on the zone)",
    "node_force_dem": "(k, 2) float [N/m]: the boundary particles' reactions mapped to the nodes",
    "particle_ids": "(m,) int: ids of the boundary particles in particles.pvd / report order",
    "particle_xy": "(m, 2) float [m]: their centres (current configuration)",
    "particle_radius": "(m,) float [m]",
    "reaction": "(m, 2) float [N/m]: the force the support exerts on each boundary particle",
    "edge_nodes": "(e, order + 1) int: the interface's FE edges, loop by loop, as rows of node_ids in trace "
                  "order (start corner, [mid-side,] end corner)",
    "particle_interface": "(m,) int: index into interfaces",
    "particle_edge": "(m,) int: the edge (row of edge_nodes) each boundary particle maps to",
    "particle_nodes": "(m, order + 1) int: edge_nodes[particle_edge], the nodes each particle's weights "
                      "belong to",
    "particle_s": "(m,) float: edge coordinate of the particle's projection, 0 at the start corner",
    "weights": "(m, order + 1) float: trace shape functions at particle_s (each row sums to 1); "
               "f_node = sum_p weights[p] F_p, u_p = sum weights[p] u_node",
}


@dataclass
class Handover:
    """The interface of an installed zone (arrays as :data:`ARRAYS` describes)."""

    order: int
    interfaces: list
    node_ids: np.ndarray
    node_xy: np.ndarray
    node_interface: np.ndarray
    node_force_fe: np.ndarray
    node_force_dem: np.ndarray
    particle_ids: np.ndarray
    particle_xy: np.ndarray
    particle_radius: np.ndarray
    reaction: np.ndarray
    edge_nodes: np.ndarray
    particle_interface: np.ndarray
    particle_edge: np.ndarray
    particle_nodes: np.ndarray
    particle_s: np.ndarray
    weights: np.ndarray

    def to_nodes(self, particle_forces):
        """Particle forces (m, 2) [N/m] -> nodal forces (k, 2) [N/m]: ``f_n = sum_p N_n(s_p) F_p``."""
        f = np.asarray(particle_forces, float)
        if f.shape != (len(self.particle_ids), 2):
            raise ValueError(f"particle_forces: expected ({len(self.particle_ids)}, 2), got {f.shape}")
        out = np.zeros((len(self.node_ids), 2))
        for c in range(self.weights.shape[1]):
            np.add.at(out, self.particle_nodes[:, c], self.weights[:, c, None] * f)
        return out

    def to_particles(self, nodal_displacements):
        """Nodal displacements (k, 2) [m] -> particle displacements (m, 2): ``u_p = sum_n N_n(s_p) u_n``."""
        u = np.asarray(nodal_displacements, float)
        if u.shape != (len(self.node_ids), 2):
            raise ValueError(f"nodal_displacements: expected ({len(self.node_ids)}, 2), got {u.shape}")
        return np.einsum("pc,pcd->pd", self.weights, u[self.particle_nodes])

    def force_balance(self):
        """``{"resultant", "nodal_rms"}`` of the mapped reactions against the consistent nodal forces."""
        return force_balance(self.node_force_dem, self.node_force_fe)

    def gathered(self):
        """(k,) number of particles with a non-zero weight at each node."""
        return np.bincount(self.particle_nodes[np.abs(self.weights) > 1e-12], minlength=len(self.node_ids))


def force_balance(f_dem, f_fe):
    """The force-balance errors of nodal forces (report.json's ``handover.force_balance_error``).

    ``resultant = |sum_n (f_DEM,n - f_FE,n)| / sum_n |f_FE,n|`` and
    ``nodal_rms = rms_n |f_DEM,n - f_FE,n| / mean_n |f_FE,n|``.

    Parameters
    ----------
    f_dem, f_fe : (k, 2) array_like
        Nodal forces [N/m].

    Returns
    -------
    dict
        ``{"resultant": float, "nodal_rms": float}``.
    """
    f_dem, f_fe = np.asarray(f_dem, float), np.asarray(f_fe, float)
    d = f_dem - f_fe
    size = np.linalg.norm(f_fe, axis=1)
    return {"resultant": float(np.linalg.norm(d.sum(axis=0)) / size.sum()),
            "nodal_rms": float(np.sqrt(np.mean(np.sum(d**2, axis=1))) / size.mean())}


def project_on_edges(x, a, b, chunk=512):
    """The nearest of the segments ``a[e]``–``b[e]`` to each point, and the point's coordinate on it.

    Parameters
    ----------
    x : (m, 2) array_like
        Points [m].
    a, b : (e, 2) array_like
        Segment ends [m].
    chunk : int
        Points per vectorised block (memory ``chunk * e``).

    Returns
    -------
    edge : (m,) int
    s : (m,) float in [0, 1]
    distance : (m,) float [m]
    """
    x, a, b = (np.asarray(v, float) for v in (x, a, b))
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    edge, s_out, dist = np.empty(len(x), np.int64), np.empty(len(x)), np.empty(len(x))
    for k in range(0, len(x), chunk):
        p = x[k:k + chunk, None, :] - a[None, :, :]
        s = np.clip(np.einsum("pej,ej->pe", p, d) / dd, 0.0, 1.0)
        q = p - s[..., None] * d[None, :, :]
        r2 = np.einsum("pej,pej->pe", q, q)
        e = np.argmin(r2, axis=1)
        rows = np.arange(len(e))
        edge[k:k + chunk], s_out[k:k + chunk], dist[k:k + chunk] = e, s[rows, e], np.sqrt(r2[rows, e])
    return edge, s_out, dist


def build(farfield, x, r, ids, reaction):
    """The hand-over of boundary particles ``ids`` (centres ``x[ids]``) to ``farfield``'s interface.

    Only the zone's interfaces (edges with a continuum surface across, kind
    ``interface`` of :meth:`fem.FarField.interface_edges`) are handed over;
    a held particle nearest to an edge on the model's supports is left out.

    Parameters
    ----------
    farfield : fem.FarField
        The continuum model holding the DEM zone.
    x : (n, 2) array_like
        Particle centres, current configuration [m].
    r : (n,) array_like
        Radii [m].
    ids : (m,) int
        The boundary (supported) particles.
    reaction : (m, 2) array_like
        The force the support exerts on each of them [N/m].

    Returns
    -------
    Handover
    """
    ids = np.asarray(ids, np.int64)
    x, r, reaction = np.asarray(x, float), np.asarray(r, float), np.asarray(reaction, float)
    edges = farfield.interface_edges()
    e_all, s_all, _ = project_on_edges(x[ids], edges["a"], edges["b"])   # nearest of all the zone's edges
    iface = edges["kind"] == "interface"
    take = iface[e_all]
    ids, reaction, s = ids[take], reaction[take], s_all[take]
    node_ids, f_fe = farfield.nodal_forces(kinds=("interface",))
    sel = np.flatnonzero(iface)
    e = (np.cumsum(iface) - 1)[e_all[take]]                  # the same edge, numbered among the interface edges
    lookup = np.full(int(edges["nodes"].max()) + 1, -1, np.int64)
    lookup[node_ids] = np.arange(len(node_ids))
    edge_rows = lookup[edges["nodes"][sel]]
    names = list(dict.fromkeys(edges["neighbour"][sel].tolist()))
    edge_iface = np.array([names.index(n) for n in edges["neighbour"][sel]], np.int64)
    node_iface = np.full(len(node_ids), -1, np.int64)
    for c in range(edge_rows.shape[1]):
        unset = node_iface[edge_rows[:, c]] < 0
        node_iface[edge_rows[unset, c]] = edge_iface[unset]
    h = Handover(farfield.order, names, node_ids, farfield.node_coordinates(node_ids), node_iface, f_fe,
                 np.zeros_like(f_fe), ids, x[ids].copy(), r[ids].copy(), reaction.copy(), edge_rows,
                 edge_iface[e], e, edge_rows[e], s, trace_shapes(s, farfield.order))
    h.node_force_dem = h.to_nodes(h.reaction)
    return h


def free_surface(farfield, x, ids):
    """Which of the particles ``ids`` lie nearest to a traction-free edge of the zone (kind ``free``)."""
    edges = farfield.interface_edges()
    e, _, _ = project_on_edges(np.asarray(x, float)[np.asarray(ids, np.int64)], edges["a"], edges["b"])
    return edges["kind"][e] == "free"


def summary(h):
    """report.json's ``handover`` block."""
    g = h.gathered()
    return {"n_interface_nodes": int(len(h.node_ids)), "n_boundary_particles": int(len(h.particle_ids)),
            "interfaces": h.interfaces, "order": int(h.order),
            "particles_per_node": {"min": int(g.min()), "mean": float(g.mean())},
            "force_balance_error": h.force_balance()}


def write(h, folder):
    """Write ``handover.npz`` and ``handover.json`` into ``folder`` (each under a temporary name first)."""
    folder = Path(folder)
    arrays = {f.name: getattr(h, f.name) for f in fields(h) if f.name not in ("order", "interfaces")}
    tmp = folder / "handover.npz.part"
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, folder / "handover.npz")
    meta = {"schema": SCHEMA, "order": int(h.order), "interfaces": h.interfaces,
            "units": {"length": "m", "force": "N per metre of thickness"},
            "n_interface_nodes": int(len(h.node_ids)), "n_boundary_particles": int(len(h.particle_ids)),
            "force_balance_error": h.force_balance(), "arrays": ARRAYS}
    tmp = folder / "handover.json.part"
    tmp.write_text(json.dumps(meta, indent=1) + "\n")
    os.replace(tmp, folder / "handover.json")


def load(folder):
    """Read and validate ``handover.npz`` + ``handover.json`` of an ``insitu run`` output folder.

    Raises
    ------
    ValueError
        Naming the file and the key: a missing file or array, another schema,
        inconsistent shapes, weights not summing to 1, node rows out of range.
    """
    folder = Path(folder)
    jpath, npath = folder / "handover.json", folder / "handover.npz"
    for p in (jpath, npath):
        if not p.is_file():
            raise ValueError(f"{p}: no such file (expected the hand-over of an insitu run)")
    try:
        meta = json.loads(jpath.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{jpath}: not JSON ({e})") from None
    if meta.get("schema") != SCHEMA:
        raise ValueError(f"{jpath}: schema: expected {SCHEMA!r}, got {meta.get('schema')!r}")
    for key in ("order", "interfaces"):
        if key not in meta:
            raise ValueError(f"{jpath}: {key}: missing")
    with np.load(npath) as z:
        missing = [k for k in ARRAYS if k not in z.files]
        if missing:
            raise ValueError(f"{npath}: {missing[0]}: missing array")
        arr = {k: z[k] for k in ARRAYS}
    h = Handover(int(meta["order"]), list(meta["interfaces"]), **arr)
    _validate(h, npath)
    return h


def _validate(h, path):
    k, m, w = len(h.node_ids), len(h.particle_ids), h.order + 1
    shapes = {"node_xy": (k, 2), "node_interface": (k,), "node_force_fe": (k, 2), "node_force_dem": (k, 2),
              "particle_xy": (m, 2), "particle_radius": (m,), "reaction": (m, 2), "particle_interface": (m,),
              "particle_edge": (m,), "particle_nodes": (m, w), "particle_s": (m,), "weights": (m, w)}
    if h.edge_nodes.ndim != 2 or h.edge_nodes.shape[1] != w:
        raise ValueError(f"{path}: edge_nodes: expected shape (e, {w}), got {h.edge_nodes.shape}")
    for name, shape in shapes.items():
        if getattr(h, name).shape != shape:
            raise ValueError(f"{path}: {name}: expected shape {shape}, got {getattr(h, name).shape}")
    if len(h.edge_nodes) and (h.edge_nodes.min() < 0 or h.edge_nodes.max() >= k):
        raise ValueError(f"{path}: edge_nodes: rows of node_ids must lie in [0, {k})")
    if m and (h.particle_edge.min() < 0 or h.particle_edge.max() >= len(h.edge_nodes)):
        raise ValueError(f"{path}: particle_edge: expected indices into the {len(h.edge_nodes)} edges")
    if m and not np.array_equal(h.particle_nodes, h.edge_nodes[h.particle_edge]):
        raise ValueError(f"{path}: particle_nodes: must equal edge_nodes[particle_edge]")
    if m and not np.allclose(h.weights.sum(axis=1), 1.0, atol=1e-9):
        raise ValueError(f"{path}: weights: each row must sum to 1")
    n_if = len(h.interfaces)
    for name in ("node_interface", "particle_interface"):
        v = getattr(h, name)
        if len(v) and (v.min() < 0 or v.max() >= n_if):
            raise ValueError(f"{path}: {name}: expected indices into the {n_if} interfaces")


def round_trip(farfield, h):
    """Take the zone out, load its interface with the mapped DEM reactions, solve: how far the rock moves.

    The rock receives from the zone the opposite of what the zone's particles
    receive from their support, ``-node_force_dem``. The change of the corner
    displacements against the virgin solve is measured on the rock's nodes,
    with the rigid motion of each floating part (a tunnel core surrounded by
    the zone) removed, relative to the virgin solve's largest displacement.

    Returns
    -------
    dict
        ``{"max", "rms"}`` relative changes, ``scale`` [m] (the largest virgin
        displacement on the rock), ``floating`` (number of floating parts).
    """
    ref = farfield.solution.displacement_at_nodes()
    new_sol = farfield.rock_solution(h.node_ids, -h.node_force_dem)
    d = new_sol.displacement_at_nodes() - ref
    rock = farfield.mesh.group_of_element() != list(farfield.mesh.surfaces).index(farfield.dem_group)
    nodes = np.unique(farfield.mesh.t[rock])
    for part in new_sol.floating:
        d[part] -= _rigid_fit(farfield.mesh.p[part], d[part])
    scale = float(np.linalg.norm(ref[nodes], axis=1).max())
    change = np.linalg.norm(d[nodes], axis=1) / scale
    return {"max": float(change.max()), "rms": float(np.sqrt(np.mean(change**2))), "scale": scale,
            "floating": len(new_sol.floating)}


def _rigid_fit(xy, d):
    """The rigid motion (translation + small rotation) nearest to displacements ``d`` at ``xy``."""
    c = xy - xy.mean(axis=0)
    a = np.zeros((2 * len(xy), 3))
    a[0::2, 0], a[1::2, 1] = 1.0, 1.0
    a[0::2, 2], a[1::2, 2] = -c[:, 1], c[:, 0]
    coef, *_ = np.linalg.lstsq(a, d.ravel(), rcond=None)
    return (a @ coef).reshape(-1, 2)
