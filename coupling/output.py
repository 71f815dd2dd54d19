"""Writing results: an output folder replaced whole, JSON, VTK (ParaView) and PNG plots.

Every command writes its files into a staging folder next to the target and
swaps it into place at the end, so the target holds either the previous
complete results or the new complete results, never a mixture.
"""
import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np


class OutputError(OSError):
    """The output folder cannot be written (permissions, full disk)."""


@contextmanager
def output_folder(target):
    """Stage files in a fresh folder; on success it replaces ``target`` whole.

    Yields
    ------
    Path
        The staging folder to write into. On an exception the staging folder
        is removed and ``target`` is left as it was.
    """
    target = Path(target).resolve()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=target.parent))
    except OSError as e:
        raise OutputError(f"{target}: cannot create the output folder ({e.strerror or e})") from None
    try:
        yield stage
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            os.rename(target, old / "previous")
        os.rename(stage, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as e:
        shutil.rmtree(stage, ignore_errors=True)
        raise OutputError(f"{target}: cannot write the results ({e.strerror or e})") from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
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
    Path(path).write_text(json.dumps(_jsonable(data), indent=2) + "\n")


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
    poly.save(str(path), binary=True)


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
