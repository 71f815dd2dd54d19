"""VTK files for ParaView: the particle time series, a packing, the bonds, the interface.

Conventions (README, "Opening the results in ParaView"): points in the plane
z = 0; tensors as 9 components (3x3, row-major) named ``XX`` ... ``ZZ``;
vectors as 3 components ``X Y Z``; the units of every array in the field
data string array ``units`` (``"name: unit"`` lines). Each file is written
under a temporary name and renamed, so a file that exists is complete.
"""
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from fem.vtkfile import put, save, tensor9, vector3


def _attach(data, arrays):
    """Add ``{name: (values, unit)}`` to a pyvista data block (components named by :func:`fem.vtkfile.put`)."""
    for name, (values, _) in arrays.items():
        put(data, name, values)


def _save(dataset, path, arrays):
    """Write with the units of ``{name: (values, unit)}`` (:func:`fem.vtkfile.save`)."""
    return save(dataset, path, {k: u for k, (_, u) in arrays.items()})


def particles(path, x, r, *, velocity=None, micro=None, averaged=None, boundary=None, stage="", nu=None,
              ids=None, displacement=None):
    """One particle state as ``.vtp``: ``id``, ``radius``, ``velocity``, ``micro_stress``,
    ``averaged_stress`` (3x3; with ``nu``, ZZ is the plane-strain ``nu (sxx + syy)`` of the rock mass),
    ``boundary`` (1 for supported particles), and ``displacement`` [m] when given. ``ids``: the
    particles' ids (default 0 .. n-1; an excavation keeps the installed state's)."""
    import pyvista as pv

    n = len(r)
    poly = pv.PolyData(vector3(x))
    arrays = {"id": (np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64), "-"),
              "radius": (np.asarray(r, float), "m"),
              "velocity": (vector3(np.zeros((n, 2)) if velocity is None else velocity), "m/s"),
              "micro_stress": (tensor9(np.zeros((n, 3)) if micro is None else micro, nu), "Pa"),
              "averaged_stress": (tensor9(np.zeros((n, 3)) if averaged is None else averaged, nu), "Pa"),
              "boundary": (np.zeros(n, np.int8) if boundary is None else np.asarray(boundary, np.int8), "-")}
    if displacement is not None:
        arrays["displacement"] = (vector3(displacement), "m")
    _attach(poly.point_data, arrays)
    poly.field_data["stage"] = np.array([stage])
    return _save(poly, path, arrays)


def particle_series(folder, snapshots, r, boundary, name="particles", nu=None, ids=None):
    """``name.pvd`` and one ``name_NNN.vtp`` per snapshot (:class:`coupling.physics.installation.Snapshot`).

    The timestep is the snapshot's index; its ``stage`` (e.g. ``run 2 relaxed``)
    is in each file's field data and in the ``.pvd`` as the dataset's ``name``.
    The last snapshot is the final state. ``r`` and ``boundary`` are the
    particles' radii and held flags, the same in every snapshot; ``ids`` their ids. A snapshot
    with a ``displacement`` adds that point array.
    """
    folder = Path(folder)
    root = ET.Element("VTKFile", type="Collection", version="0.1")
    coll = ET.SubElement(root, "Collection")
    for k, snap in enumerate(snapshots):
        fname = f"{name}_{k:03d}.vtp"
        particles(folder / fname, snap.x, r, velocity=snap.velocity, micro=snap.micro, averaged=snap.averaged,
                  boundary=boundary, stage=snap.stage, nu=nu, ids=ids,
                  displacement=snap.displacement)
        ET.SubElement(coll, "DataSet", timestep=str(k), group="", part="0", file=fname, name=snap.stage)
    path = folder / f"{name}.pvd"
    tmp = folder / f"{name}.pvd.part"
    ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")
    os.replace(tmp, path)
    return path


def packing(path, x, r):
    """A packing as ``.vtp``: points with ``id`` and ``radius`` [m] (glyph by radius in ParaView)."""
    import pyvista as pv

    arrays = {"id": (np.arange(len(r), dtype=np.int64), "-"), "radius": (np.asarray(r, float), "m")}
    poly = pv.PolyData(vector3(x))
    _attach(poly.point_data, arrays)
    return _save(poly, path, arrays)


#: bonds.vtp's cell array ``state`` of each kind of pair
BOND_STATES = {"bonded": 0, "broken": 1, "contact": 2}


def bonds(path, x, pi, pj, force, state):
    """Bonds and contacts as lines between particle centres (final state).

    Cell arrays: ``force`` (on i from j, 3-vector) [N/m], ``normal_force``
    (tension positive) and ``tangential_force`` (along rot90 of the normal
    from i to j) [N/m], ``state`` (:data:`BOND_STATES`: 0 bonded, 1 broken
    bond, 2 a contact that was never bonded), ``broken`` (1 for a broken bond).
    """
    import pyvista as pv

    from dem.assembly import BONDED, BROKEN

    pi, pj = np.asarray(pi, np.int64), np.asarray(pj, np.int64)
    lines = np.column_stack([np.full(len(pi), 2), pi, pj]).ravel()
    poly = pv.PolyData(vector3(x), lines=lines if len(pi) else None)
    d = np.asarray(x)[pj] - np.asarray(x)[pi]
    n = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    f = np.asarray(force, float)
    arrays = {"force": (vector3(f), "N/m"), "normal_force": (np.einsum("ij,ij->i", f, n), "N/m"),
              "tangential_force": (np.einsum("ij,ij->i", f, t), "N/m"),
              "state": (np.where(np.asarray(state) == BONDED, BOND_STATES["bonded"],
                                 np.where(np.asarray(state) == BROKEN, BOND_STATES["broken"],
                                          BOND_STATES["contact"])).astype(np.int8), "-"),
              "broken": ((np.asarray(state) == BROKEN).astype(np.int8), "-")}
    _attach(poly.cell_data, arrays)
    return _save(poly, path, arrays)


def interface(path, h):
    """The hand-over interface (:class:`coupling.handover.Handover`) as ``.vtp``.

    Points: the FE interface nodes; lines: one per FE edge through its trace
    nodes (``edge_nodes``). Point arrays ``fe_node_id``, ``interface`` (index into the field
    data ``interfaces``), ``force_fe`` and ``force_dem`` [N/m] (consistent
    nodal forces of the virgin stress, mapped DEM reactions),
    ``force_error`` (their difference), ``particles_gathered``.
    """
    import pyvista as pv

    e = np.asarray(h.edge_nodes, np.int64)
    lines = np.column_stack([np.full(len(e), e.shape[1]), e]).ravel() if len(e) else None
    poly = pv.PolyData(vector3(h.node_xy), lines=lines)
    arrays = {"fe_node_id": (np.asarray(h.node_ids, np.int64), "-"),
              "interface": (np.asarray(h.node_interface, np.int64), "-"),
              "force_fe": (vector3(h.node_force_fe), "N/m"), "force_dem": (vector3(h.node_force_dem), "N/m"),
              "force_error": (vector3(h.node_force_dem - h.node_force_fe), "N/m"),
              "particles_gathered": (h.gathered(), "-")}
    _attach(poly.point_data, arrays)
    poly.field_data["interfaces"] = np.array(h.interfaces)
    return _save(poly, path, arrays)
