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


#: segments each curved edge of a zone's outline is drawn with (the quadratic's error: sagitta / 64)
CURVE_SEGMENTS = 8


def outline(mesh, loop, segments=CURVE_SEGMENTS):
    """A zone loop's outline [m]: its corner nodes, each curved edge drawn as the quadratic through its
    second-order mid-side node (:attr:`fem.mesh.FEMesh.curved`) with ``segments`` straight pieces.

    An edge on the mesh's outside whose curve bulges out of the zone's triangle
    (and so out of the mesh, where no stress is defined) keeps its chord.

    Returns
    -------
    (q, 2) ndarray
        The outline in the loop's order (the first point not repeated).
    """
    a, b = loop.nodes, np.roll(loop.nodes, -1)
    pa, pb = mesh.p[a], mesh.p[b]
    mid = mesh.mid_of(a, b)
    bulge = np.linalg.norm(mid - 0.5 * (pa + pb), axis=1) > 0.0
    if not bulge.any():
        return pa.copy()
    across = np.array([name in mesh.surfaces for name in loop.neighbour])
    inward = _inside_triangle(mesh, loop.elements, mid)
    curve = bulge & (across | inward)
    s = np.arange(segments) / segments
    pieces = []
    for k in range(len(a)):
        if curve[k]:
            # the quadratic x(s) = a (1-s)(1-2s) + 4 m s (1-s) + b s (2s-1), s in [0, 1)
            w = np.column_stack([(1 - s) * (1 - 2 * s), 4 * s * (1 - s), s * (2 * s - 1)])
            pieces.append(w @ np.vstack([pa[k], mid[k], pb[k]]))
        else:
            pieces.append(pa[k:k + 1])
    return np.vstack(pieces)


def _inside_triangle(mesh, elements, x, tol=1e-12):
    """Whether each point ``x[i]`` lies in (or on) triangle ``elements[i]``."""
    tri = mesh.p[mesh.t[elements]]                          # (k, 3, 2)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    l1 = ((x[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (x[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])) / det
    l2 = ((b[:, 0] - a[:, 0]) * (x[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (x[:, 0] - a[:, 0])) / det
    return (l1 >= -tol) & (l2 >= -tol) & (l1 + l2 <= 1 + tol)
