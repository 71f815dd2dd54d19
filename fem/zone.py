"""The DEM zone of a mesh: its boundary loops, their FE nodes and what lies across them.

A zone is a named physical surface. Its boundary is made of the mesh edges
with a zone triangle on one side only; they chain into closed loops oriented
with the zone on the left (the outer loop counter-clockwise, holes
clockwise). Each edge is named by what lies across it: the neighbouring
surface group (``rock``, ``tunnel``, ...), or, on the outside of the mesh,
the line group holding the edge (``boundary`` if none does).
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class Loop:
    """One closed boundary loop of the zone, the zone on its left.

    Attributes
    ----------
    nodes : (k,) int
        Corner nodes in order (the first not repeated at the end).
    facets : (k,) int
        ``facets[i]`` is the skfem facet from ``nodes[i]`` to ``nodes[i+1]``.
    elements : (k,) int
        The zone triangle on each facet.
    neighbour : list of str
        What lies across each facet.
    area : float
        Signed area enclosed [m^2] (> 0: counter-clockwise).
    """

    nodes: np.ndarray
    facets: np.ndarray
    elements: np.ndarray
    neighbour: list
    area: float


def zone_loops(mesh, skm, group):
    """Boundary loops of the surface ``group``: outer (largest, counter-clockwise) first, then holes.

    Parameters
    ----------
    mesh : fem.mesh.FEMesh
    skm : skfem.MeshTri
        The same mesh as scikit-fem sees it (for facet numbering).
    group : str
        The zone's surface group.

    Returns
    -------
    list of Loop
    """
    mesh.require(surfaces=[group])
    inside = np.zeros(len(mesh.t), bool)
    inside[mesh.surfaces[group]] = True
    f2t = skm.f2t
    a_in = (f2t[0] >= 0) & inside[np.maximum(f2t[0], 0)]
    b_in = (f2t[1] >= 0) & inside[np.maximum(f2t[1], 0)]
    edge = np.flatnonzero(a_in ^ b_in)
    elem = np.where(a_in[edge], f2t[0, edge], f2t[1, edge])
    other = np.where(a_in[edge], f2t[1, edge], f2t[0, edge])
    start, end = _oriented(mesh.t, skm.facets[:, edge], elem)
    names = _neighbour_names(mesh, skm, edge, other)
    succ = {}
    for k, s in enumerate(start):
        if s in succ:
            raise ValueError(f"{mesh.source}: the surface '{group}' touches itself at node {s} "
                             f"({mesh.p[s, 0]:.6g}, {mesh.p[s, 1]:.6g}); a zone with a manifold boundary was expected")
        succ[s] = k
    loops, used = [], np.zeros(len(edge), bool)
    for k0 in range(len(edge)):
        if used[k0]:
            continue
        ks = []
        k = k0
        while not used[k]:
            used[k] = True
            ks.append(k)
            k = succ[end[k]]
        ks = np.array(ks)
        nodes = start[ks]
        xy = mesh.p[nodes]
        area = 0.5 * float(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1]))
        loops.append(Loop(nodes, edge[ks], elem[ks], [names[k] for k in ks], area))
    loops.sort(key=lambda lp: -lp.area)          # the outer loop has the largest (positive) area
    if not loops or loops[0].area <= 0 or any(lp.area > 0 for lp in loops[1:]):
        raise ValueError(f"{mesh.source}: the surface '{group}' is not one connected region "
                         f"({sum(lp.area > 0 for lp in loops)} outer loops)")
    return loops


def _oriented(t, facet_nodes, elem):
    """Facet ends ordered so that the element ``elem`` lies on the left."""
    a, b = facet_nodes
    tri = t[elem]
    # the facet a-b runs counter-clockwise in its triangle iff b follows a in (t0, t1, t2)
    pos_a = np.argmax(tri == a[:, None], axis=1)
    forward = tri[np.arange(len(a)), (pos_a + 1) % 3] == b
    return np.where(forward, a, b), np.where(forward, b, a)


def _neighbour_names(mesh, skm, edge, other):
    group = mesh.group_of_element()
    names_of_surface = list(mesh.surfaces)
    n = len(mesh.p)
    line_of = {}
    for name, e in mesh.lines.items():
        e = np.sort(e, axis=1)
        for key in e[:, 0] * n + e[:, 1]:
            line_of.setdefault(int(key), name)
    out = []
    for k, f in enumerate(edge):
        o = other[k]
        if o >= 0 and group[o] >= 0:
            out.append(names_of_surface[group[o]])
        elif o >= 0:
            out.append("unnamed")
        else:
            a, b = sorted(skm.facets[:, f])
            out.append(line_of.get(int(a * n + b), "boundary"))
    return out


def loop_dof_nodes(loop, n_vertices, order):
    """FE node ids along a loop: corners, and with ``order`` 2 the mid-side nodes between them.

    Node id ``v < n_vertices`` is mesh node ``v``; id ``n_vertices + f`` is
    the mid-side node of skfem facet ``f``.
    """
    if order == 1:
        return loop.nodes.copy()
    ids = np.empty(2 * len(loop.nodes), np.int64)
    ids[0::2] = loop.nodes
    ids[1::2] = n_vertices + loop.facets
    return ids
