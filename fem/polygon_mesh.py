"""A triangle mesh of a polygonal region (outer loop and holes) with gmsh."""
import gmsh
import numpy as np

from .mesh import FEMesh


def mesh_polygon(loops, size, name="zone"):
    """First-order triangles filling ``loops`` = [outer, hole1, ...] (vertices [m], either orientation).

    Parameters
    ----------
    loops : list of (m, 2) array_like
    size : float
        Target edge length [m].
    name : str
        The surface group's name.

    Returns
    -------
    FEMesh
        One surface group ``name`` and one line group ``boundary``.
    """
    if not (np.isfinite(size) and size > 0):
        raise ValueError(f"size: expected a positive length in metres, got {size!r}")
    started = not gmsh.isInitialized()
    if started:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    previous = gmsh.model.getCurrent() if not started else None
    gmsh.model.add("insitu_polygon")
    try:
        geo = gmsh.model.geo
        curve_loops, boundary = [], []
        for poly in loops:
            poly = np.asarray(poly, float)
            pts = [geo.addPoint(px, py, 0.0, size) for px, py in poly]
            lines = [geo.addLine(pts[k], pts[(k + 1) % len(pts)]) for k in range(len(pts))]
            boundary += lines
            curve_loops.append(geo.addCurveLoop(lines))
        surf = geo.addPlaneSurface(curve_loops)
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surf], name=name)
        gmsh.model.addPhysicalGroup(1, boundary, name="boundary")
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        xy = coords.reshape(-1, 3)[:, :2]
        index = {int(t): k for k, t in enumerate(tags)}
        _, _, tri_nodes = gmsh.model.mesh.getElements(2, surf)
        t = np.array([index[int(q)] for q in tri_nodes[0]], np.int64).reshape(-1, 3)
        edges = []
        for c in boundary:
            _, _, en = gmsh.model.mesh.getElements(1, c)
            edges.append(np.array([index[int(q)] for q in en[0]], np.int64).reshape(-1, 2))
    finally:
        gmsh.model.remove()
        if started:
            gmsh.finalize()
        elif previous:
            gmsh.model.setCurrent(previous)
    used = np.unique(t)
    new = np.full(len(xy), -1, np.int64)
    new[used] = np.arange(len(used))
    return FEMesh(xy[used], new[t], {name: np.arange(len(t))}, {"boundary": new[np.vstack(edges)]},
                  source=f"<mesh of {name}>")
