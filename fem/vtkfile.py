"""Writing VTK files for ParaView the project's way: named components, units, complete or absent.

Tensors are 9 components (3x3, row-major) named ``XX`` ... ``ZZ``, vectors 3
named ``X Y Z``; the units of the arrays go into the field data string
array ``units`` (``"name: unit"``); a file is written under a temporary name
and renamed, so a file that exists is complete. Used by the far field's VTU
and by ``coupling.vtk`` (particles, bonds, interface).
"""
import os
from pathlib import Path

import numpy as np

TENSOR = ("XX", "XY", "XZ", "YX", "YY", "YZ", "ZX", "ZY", "ZZ")
VECTOR = ("X", "Y", "Z")


def tensor9(s):
    """(n, 9) row-major 3x3 tensors of plane stresses ``(sxx, syy, sxy)`` [Pa] (szz = 0)."""
    s = np.asarray(s, float).reshape(-1, 3)
    out = np.zeros((len(s), 9))
    out[:, 0], out[:, 4], out[:, 1], out[:, 3] = s[:, 0], s[:, 1], s[:, 2], s[:, 2]
    return out


def vector3(v):
    """(n, 3) vectors from (n, 2) ones (z = 0)."""
    v = np.asarray(v, float).reshape(-1, 2)
    return np.column_stack([v, np.zeros(len(v))])


def put(data, name, values):
    """Add an array to a pyvista point/cell data block, its components named for 9 (tensor) or 3 (vector)."""
    values = np.asarray(values)
    data[name] = values
    names = {9: TENSOR, 3: VECTOR}.get(values.shape[1], ()) if values.ndim == 2 else ()
    arr = data.VTKObject.GetArray(name)
    for k, c in enumerate(names):
        arr.SetComponentName(k, c)


def save(dataset, path, units):
    """Write ``dataset`` to ``path`` (its suffix picks the format) with the ``units`` field data, atomically."""
    path = Path(path)
    dataset.field_data["units"] = np.array([f"{k}: {u}" for k, u in units.items()])
    tmp = path.with_name(path.stem + ".part" + path.suffix)
    dataset.save(str(tmp), binary=True)
    os.replace(tmp, path)
    return path
