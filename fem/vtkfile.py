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


def tensor9(s, nu=None):
    """(n, 9) row-major 3x3 tensors of plane stresses ``(sxx, syy, sxy)`` [Pa].

    ``nu`` given: ``szz = nu (sxx + syy)``, the out-of-plane stress of plane
    strain (what ParaView's von Mises and principal-stress filters need);
    without it ``szz = 0``.
    """
    s = np.asarray(s, float).reshape(-1, 3)
    out = np.zeros((len(s), 9))
    out[:, 0], out[:, 4], out[:, 1], out[:, 3] = s[:, 0], s[:, 1], s[:, 2], s[:, 2]
    if nu is not None:
        out[:, 8] = float(nu) * (s[:, 0] + s[:, 1])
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


#: the XML writer for each suffix written here
_WRITERS = {".vtp": "vtkXMLPolyDataWriter", ".vtu": "vtkXMLUnstructuredGridWriter"}


def save(dataset, path, units):
    """Write ``dataset`` to ``path`` (``.vtp`` or ``.vtu``) with the ``units`` field data, atomically.

    VTK renders the file into memory and Python writes it: a full disk or a
    size limit raises OSError here (VTK's own file writer aborts the process
    on a failed write).
    """
    path = Path(path)
    dataset.field_data["units"] = np.array([f"{k}: {u}" for k, u in units.items()])
    tmp = path.with_name(path.stem + ".part" + path.suffix)
    try:
        tmp.write_bytes(to_bytes(dataset, path.suffix))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def to_bytes(dataset, suffix):
    """The VTK XML file of a pyvista ``dataset`` (binary data inline as base64, zlib-compressed) as bytes."""
    from vtkmodules import vtkIOXML

    if suffix.lower() not in _WRITERS:
        raise ValueError(f"suffix: expected one of {', '.join(_WRITERS)}, got {suffix!r}")
    writer = getattr(vtkIOXML, _WRITERS[suffix.lower()])()
    writer.SetInputData(dataset)
    writer.SetDataModeToBinary()
    writer.SetCompressorTypeToZLib()
    writer.WriteToOutputStringOn()
    if writer.Write() != 1:
        raise OSError(f"VTK could not render the {suffix} file")
    return writer.GetOutputString().encode("utf-8")     # binary mode is inline base64: text
