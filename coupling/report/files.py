"""Writing results: JSON, the packing's VTP (ParaView) and its PNG plots.

The folder they go into is :mod:`coupling.folder`'s staging folder.
"""
import json
import math
from pathlib import Path

import numpy as np

from fem.vtkfile import to_bytes


def jsonable(v):
    """``v`` with numpy values as Python ones and non-finite floats as None (JSON has no NaN)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def write_json(path, data):
    """Write ``data`` as indented JSON (numpy values converted, non-finite -> null)."""
    Path(path).write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def write_particles_vtp(path, x, r, **arrays):
    """Discs as a VTK PolyData point set (``.vtp``) for ParaView.

    Parameters
    ----------
    path : path
        File to write.
    x : (n, 2) float
        Centres [m] (z = 0).
    r : (n,) float
        Radii [m], written as point array ``radius``; ``id`` is the index.
    **arrays
        Further point arrays, (n,) or (n, k).
    """
    import pyvista as pv

    pts = np.column_stack([x, np.zeros(len(x))])
    poly = pv.PolyData(pts)
    poly.point_data["id"] = np.arange(len(x), dtype=np.int64)
    poly.point_data["radius"] = np.asarray(r, float)
    for name, a in arrays.items():
        poly.point_data[name] = np.asarray(a)
    Path(path).write_bytes(to_bytes(poly, Path(path).suffix))


def plot_radius_histogram(path, r, title="Particle radii"):
    """PNG histogram of radii in mm (the paper's Figs. 12a and 30a)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    ax.hist(np.asarray(r) * 1e3, bins=40, color="0.4", edgecolor="white")
    ax.set_xlabel("radius [mm]")
    ax.set_ylabel("particles")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_contact_directions(path, x, pi, pj, bins=36, title="Contact directions"):
    """PNG polar histogram of contact-normal directions over [0, 2 pi) (Figs. 12b, 30b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = x[pj] - x[pi]
    ang = np.arctan2(d[:, 1], d[:, 0])
    ang = np.concatenate([ang, ang + np.pi]) % (2 * np.pi)
    counts, edges = np.histogram(ang, bins=bins, range=(0, 2 * np.pi))
    fig = plt.figure(figsize=(4, 4), dpi=120)
    ax = fig.add_subplot(projection="polar")
    ax.bar(edges[:-1], counts, width=edges[1] - edges[0], align="edge", color="0.4", edgecolor="white")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
