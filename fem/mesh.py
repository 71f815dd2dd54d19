"""A 2D triangle mesh with named physical groups, read from gmsh ``.msh`` files.

``FEMesh`` holds plain arrays: node coordinates, corner-node triangles
(counter-clockwise), the element indices of each named surface group and the
node pairs of each named line group. Second-order files (``triangle6``,
``line3``) are read by their corner nodes: the finite element space puts its
own mid-side nodes on the straight edges; the mid-side nodes that lie off
their edge are kept as the geometry's curves (``curved``), so that the DEM
zone can be packed to the curve rather than to its chords. Quadrilaterals
are split into two triangles.
"""
import contextlib
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class MeshError(ValueError):
    """A mesh file that cannot serve: the message names the file and what was expected."""


@dataclass
class FEMesh:
    """Triangle mesh with physical groups.

    Attributes
    ----------
    p : (n, 2) float
        Node coordinates [m].
    t : (k, 3) int
        Corner nodes of each triangle, counter-clockwise.
    surfaces : dict of str -> (j,) int
        Triangles of each named physical surface.
    lines : dict of str -> (e, 2) int
        Node pairs (mesh edges) of each named physical line.
    source : str
        Where the mesh came from (a file name, for messages).
    curved : (c, 2) int
        Edges (corner node pairs, smaller first) whose second-order mid-side
        node lies off the straight edge: the geometry's curves.
    curved_mid : (c, 2) float
        That mid-side node of each curved edge [m].
    """

    p: np.ndarray
    t: np.ndarray
    surfaces: dict = field(default_factory=dict)
    lines: dict = field(default_factory=dict)
    source: str = "<mesh>"
    curved: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    curved_mid: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self):
        self.p = np.ascontiguousarray(self.p, dtype=float)
        self.t = _counter_clockwise(self.p, np.asarray(self.t, np.int64))
        self.surfaces = {k: np.asarray(v, np.int64) for k, v in self.surfaces.items()}
        self.lines = {k: np.asarray(v, np.int64).reshape(-1, 2) for k, v in self.lines.items()}
        self.curved = np.sort(np.asarray(self.curved, np.int64).reshape(-1, 2), axis=1)
        self.curved_mid = np.asarray(self.curved_mid, float).reshape(-1, 2)

    def mid_of(self, a, b):
        """(k, 2) float: the mid-side point of edges (a, b) [m]: a curved edge's node, else the middle."""
        a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
        mid = 0.5 * (self.p[a] + self.p[b])
        if len(self.curved) and len(a):
            n = len(self.p)
            keys = self.curved[:, 0] * n + self.curved[:, 1]
            order = np.argsort(keys)
            want = np.minimum(a, b) * n + np.maximum(a, b)
            pos = np.clip(np.searchsorted(keys[order], want), 0, len(keys) - 1)
            hit = keys[order][pos] == want
            mid[hit] = self.curved_mid[order[pos[hit]]]
        return mid

    def group_of_element(self):
        """(k,) int: the index in ``list(surfaces)`` of each triangle's group (-1 if in none)."""
        g = np.full(len(self.t), -1, np.int64)
        for k, idx in enumerate(self.surfaces.values()):
            g[idx] = k
        return g

    def require(self, surfaces=(), lines=()):
        """Raise :class:`MeshError` naming every missing surface or line group."""
        missing = [f"surface '{s}'" for s in surfaces if s not in self.surfaces]
        missing += [f"line '{s}'" for s in lines if s not in self.lines]
        if missing:
            have = sorted(self.surfaces) + sorted(self.lines)
            raise MeshError(f"{self.source}: missing physical group(s) {', '.join(missing)} "
                            f"(the file has {', '.join(have) or 'no named groups'})")

    def areas(self):
        """(k,) float: triangle areas [m^2]."""
        a, b, c = (self.p[self.t[:, k]] for k in range(3))
        return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def read_msh(path):
    """Read a 2D gmsh mesh with named physical groups.

    Parameters
    ----------
    path : str or Path
        A ``.msh`` file (any version meshio reads).

    Returns
    -------
    FEMesh

    Raises
    ------
    MeshError
        Unreadable file, volume cells or a non-planar mesh, no triangles,
        no named physical surface; the message names the file.
    """
    import meshio

    import stat

    path = Path(path)
    try:
        st = path.stat()
    except OSError:
        raise MeshError(f"{path}: no such mesh file") from None
    if not stat.S_ISREG(st.st_mode):
        raise MeshError(f"{path}: not a regular file (a folder, device or pipe); expected a gmsh .msh file")
    check_node_tags(path)
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said):     # meshio prints its warnings; they go into the message
            m = meshio.gmsh.read(str(path))         # meshio.read() would sys.exit on a bad file
    except (Exception, SystemExit) as e:            # meshio raises many kinds for a bad file
        raise MeshError(f"{path}: not a readable gmsh mesh ({type(e).__name__}: {e})") from None
    unclosed = [ln.strip() for ln in said.getvalue().splitlines() if "not closed" in ln]
    if unclosed:
        raise MeshError(f"{path}: not a complete gmsh mesh (truncated or damaged: {unclosed[0].removeprefix('Warning: ')})")
    return from_meshio(m, str(path))


def check_node_tags(path):
    """Every element of an ASCII msh 2.2 / 4.x file names nodes the file has (MeshError otherwise).

    meshio maps node tags through an index array, so a tag of 0 or below
    would silently wrap round to another node; the file is scanned first.
    Binary files are left to meshio (it refuses tags beyond the nodes).
    """
    with open(path, "rb") as f:
        head = f.read(64)
        if not head.startswith(b"$MeshFormat"):
            return
        try:
            version, binary = head.split(b"\n")[1].split()[:2]
        except (IndexError, ValueError):
            return
        if binary != b"0":
            return
        f.seek(0)
        lines = iter(f.read().decode("utf-8", "replace").splitlines())
    v4 = version.startswith(b"4")
    nodes, elements = None, None
    try:
        for ln in lines:
            if ln.startswith("$Nodes"):
                nodes = _node_tags_v4(lines) if v4 else _node_tags_v2(lines)
            elif ln.startswith("$Elements"):
                elements = _element_nodes_v4(lines) if v4 else _element_nodes_v2(lines)
    except (ValueError, IndexError, StopIteration):
        return                                        # malformed: meshio names what it cannot read
    if nodes is None or elements is None:
        return
    valid = set(nodes.tolist())
    for number, tags in elements:
        bad = [t for t in tags if t not in valid]
        if bad:
            have = (f"its nodes are numbered {int(nodes.min())}..{int(nodes.max())}" if nodes.size
                    else "it has no nodes")
            raise MeshError(f"{path}: element {number} refers to node {bad[0]}, which the file does not have "
                            f"({have})")


def _node_tags_v2(lines):
    n = int(next(lines))
    return np.array([int(next(lines).split()[0]) for _ in range(n)], np.int64)


def _element_nodes_v2(lines):
    out = []
    for _ in range(int(next(lines))):
        d = [int(v) for v in next(lines).split()]
        out.append((d[0], d[3 + d[2]:]))
    return out


def _node_tags_v4(lines):
    blocks = int(next(lines).split()[0])
    tags = []
    for _ in range(blocks):
        k = int(next(lines).split()[3])
        tags += [int(next(lines).split()[0]) for _ in range(k)]
        for _ in range(k):
            next(lines)
    return np.array(tags, np.int64)


def _element_nodes_v4(lines):
    blocks = int(next(lines).split()[0])
    out = []
    for _ in range(blocks):
        k = int(next(lines).split()[3])
        for _ in range(k):
            d = [int(v) for v in next(lines).split()]
            out.append((d[0], d[1:]))
    return out


_TRI = ("triangle", "triangle6", "quad", "quad8", "quad9")
_LINE = ("line", "line3")
_VOLUME = ("tetra", "tetra10", "hexahedron", "hexahedron20", "hexahedron27", "wedge", "pyramid")


def from_meshio(m, source="<mesh>"):
    """:class:`FEMesh` from a ``meshio.Mesh`` with gmsh physical groups (see :func:`read_msh`)."""
    kinds = {c.type for c in m.cells}
    volume = kinds.intersection(_VOLUME)
    if volume:
        raise MeshError(f"{source}: a 3D mesh ({', '.join(sorted(volume))} cells); a 2D (x, y) mesh was expected")
    pts = np.asarray(m.points, float)
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        raise MeshError(f"{source}: node {int(np.argmax(bad)) + 1} has a non-finite coordinate "
                        f"({', '.join(f'{v:g}' for v in pts[np.argmax(bad)])})")
    if pts.shape[1] == 3:
        span = np.ptp(pts, axis=0)
        if span[2] > 1e-9 * max(span[0], span[1], 1e-300):
            raise MeshError(f"{source}: nodes are not in one plane z = const; a 2D (x, y) mesh was expected")
        pts = pts[:, :2]
    _check_indices(m, len(pts), source)
    names = {name: int(dim) for name, (tag, dim) in getattr(m, "field_data", {}).items()}
    tri, tri_owner, lines, mids = _cells(m, names)
    if len(tri) == 0:
        raise MeshError(f"{source}: no triangles or quadrilaterals; a 2D surface mesh was expected")
    surfaces = {name: np.unique(tri_owner[name]) for name in tri_owner}
    if not surfaces:
        raise MeshError(f"{source}: no named physical surface groups; name them in gmsh "
                        "(Physical Surface(\"rock\") = {...};)")
    used = np.unique(np.concatenate([tri.ravel()] + [e.ravel() for e in lines.values()]))
    new = np.full(len(pts), -1, np.int64)
    new[used] = np.arange(len(used))
    p = pts[used]
    t = new[tri]
    lines = {k: new[v] for k, v in lines.items()}
    curved, curved_mid = _curved_edges(pts, mids, new)
    return FEMesh(p, t, surfaces, lines, source, curved, curved_mid)


#: a mid-side node farther than this fraction of its edge's length from the edge's middle: a curve
CURVED = 1e-6


def _curved_edges(pts, mids, new):
    """The curved second-order edges: corner pairs (new numbering, smaller first) and their mid nodes."""
    if len(mids) == 0:
        return np.zeros((0, 2), np.int64), np.zeros((0, 2))
    a, b, m = pts[mids[:, 0]], pts[mids[:, 1]], pts[mids[:, 2]]
    off = np.linalg.norm(m - 0.5 * (a + b), axis=1) > CURVED * np.linalg.norm(b - a, axis=1)
    pairs = np.sort(new[mids[off, :2]], axis=1)
    _, first = np.unique(pairs[:, 0] * len(pts) + pairs[:, 1], return_index=True)
    return pairs[first], m[off][first]


def _check_indices(m, n_points, source):
    """Every cell's node indices lie in [0, n_points): a negative or too large index names its element."""
    for c in m.cells:
        data = np.asarray(c.data)
        if data.size == 0:
            continue
        if not np.issubdtype(data.dtype, np.integer):
            raise MeshError(f"{source}: the {c.type} cells have non-integer node indices")
        bad = (data < 0) | (data >= n_points)
        if bad.any():
            row = int(np.flatnonzero(bad.any(axis=1))[0])
            raise MeshError(f"{source}: a {c.type} element (number {row + 1} of its block) refers to node "
                            f"{int(data[row][bad[row]][0]) + 1}, but the file has nodes 1..{n_points}")


def _cells(m, names):
    """Corner triangles, the triangles of each surface group, the edges of each line group, and the
    (corner, corner, mid-side) node triples of the second-order cells' edges."""
    tri_blocks, offsets, off = [], {}, 0
    line_blocks, line_offsets, loff = [], {}, 0
    mids = [np.zeros((0, 3), np.int64)]
    for b, c in enumerate(m.cells):
        data = np.asarray(c.data, np.int64)
        if c.type in _TRI:
            t = data[:, :3] if c.type.startswith("triangle") else np.vstack([data[:, [0, 1, 2]], data[:, [0, 2, 3]]])
            offsets[b] = (off, c.type.startswith("quad"), len(data))
            tri_blocks.append(t)
            off += len(t)
            mids += [data[:, list(e)] for e in _MID_SIDE.get(c.type, ())]
        elif c.type in _LINE:
            line_offsets[b] = (loff, len(data))
            line_blocks.append(data[:, :2])
            loff += len(data)
            mids += [data[:, list(e)] for e in _MID_SIDE.get(c.type, ())]
    tri = np.vstack(tri_blocks) if tri_blocks else np.zeros((0, 3), np.int64)
    edges = np.vstack(line_blocks) if line_blocks else np.zeros((0, 2), np.int64)
    surf, lines = {}, {}
    cell_sets = dict(getattr(m, "cell_sets", {}) or {})
    physical = m.cell_data.get("gmsh:physical") if hasattr(m, "cell_data") else None
    tags = {name: int(tag) for name, (tag, dim) in getattr(m, "field_data", {}).items()}
    for name, dim in names.items():
        if name in cell_sets:
            per_block = cell_sets[name]
        elif physical is not None:          # msh 2.2: one physical tag per element
            per_block = [np.flatnonzero(np.asarray(ph) == tags[name]) for ph in physical]
        else:
            continue
        if dim == 2:
            idx = []
            for b, sel in enumerate(per_block):
                if b in offsets and sel is not None and len(sel):
                    o, quad, nq = offsets[b]
                    sel = np.asarray(sel, np.int64)
                    idx.append(o + sel)
                    if quad:
                        idx.append(o + nq + sel)
            if idx:
                surf[name] = np.concatenate(idx)
        elif dim == 1:
            idx = [line_offsets[b][0] + np.asarray(sel, np.int64)
                   for b, sel in enumerate(per_block) if b in line_offsets and sel is not None and len(sel)]
            if idx:
                lines[name] = edges[np.concatenate(idx)]
    return tri, surf, lines, np.vstack(mids)


#: (corner, corner, mid-side) columns of each second-order cell's edges (gmsh node order)
_MID_SIDE = {"triangle6": ((0, 1, 3), (1, 2, 4), (2, 0, 5)), "line3": ((0, 1, 2),),
             "quad8": ((0, 1, 4), (1, 2, 5), (2, 3, 6), (3, 0, 7)),
             "quad9": ((0, 1, 4), (1, 2, 5), (2, 3, 6), (3, 0, 7))}


def _counter_clockwise(p, t):
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    t = t.copy()
    flip = det < 0
    t[flip, 1], t[flip, 2] = t[flip, 2], t[flip, 1].copy()
    return t


def write_msh(mesh, path):
    """Write ``mesh`` as a gmsh 2.2 ``.msh`` (what meshio writes) with its physical groups, a block each.

    Triangles in no surface group are not written (gmsh saves physical
    entities only, too).
    """
    import meshio

    cells, phys, geom, field = [], [], [], {}
    tag = 1
    for name, idx in mesh.surfaces.items():
        cells.append(("triangle", mesh.t[idx]))
        phys.append(np.full(len(idx), tag, np.int32))
        geom.append(np.full(len(idx), tag, np.int32))
        field[name] = np.array([tag, 2])
        tag += 1
    for name, e in mesh.lines.items():
        cells.append(("line", e))
        phys.append(np.full(len(e), tag, np.int32))
        geom.append(np.full(len(e), tag, np.int32))
        field[name] = np.array([tag, 1])
        tag += 1
    m = meshio.Mesh(np.column_stack([mesh.p, np.zeros(len(mesh.p))]), cells,
                    cell_data={"gmsh:physical": phys, "gmsh:geometrical": geom}, field_data=field)
    meshio.write(path, m, file_format="gmsh22", binary=False)
    return path
