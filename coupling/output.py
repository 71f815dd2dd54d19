"""Writing results: an output folder replaced whole, JSON, VTK (ParaView) and PNG plots.

Every command writes its files into a staging folder next to the target and
swaps it into place at the end, so the target holds either the previous
complete results or the new complete results, never a mixture.
"""
import ctypes
import errno
import json
import math
import os
import shutil
import signal
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from fem.vtkfile import to_bytes


class OutputError(OSError):
    """The output folder cannot be written (permissions, full disk)."""


@contextmanager
def output_folder(target):
    """Stage files in a fresh folder; on success it replaces ``target`` whole.

    The swap is one ``renameat2(RENAME_EXCHANGE)`` where the system has it
    (Linux: atomic even under SIGKILL), else two renames with SIGINT and
    SIGTERM held back between them;
    staging folders that a killed run left behind are removed on the next
    run's entry.

    Yields
    ------
    Path
        The staging folder to write into. On an exception the staging folder
        is removed and ``target`` is left as it was.

    Raises
    ------
    OutputError
        The folder's parent cannot be created or written (permissions, full disk).
    """
    target = Path(target).resolve()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_abandoned(target)
        stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-{os.getpid()}-", dir=target.parent))
    except OSError as e:
        raise OutputError(f"{target}: cannot create the output folder ({e.strerror or e})") from None
    try:
        yield stage
        _swap_in(stage, target)
    except OSError as e:
        shutil.rmtree(stage, ignore_errors=True)
        raise OutputError(f"{target}: cannot write the results ({e.strerror or e})") from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def _swap_in(stage, target):
    """Put ``stage`` at ``target``; the previous ``target`` (if any) is then deleted."""
    if not target.exists():
        os.rename(stage, target)                 # atomic: target appears whole
        return
    if _exchange(stage, target):                 # atomic: target is old or new, at every instant
        shutil.rmtree(stage, ignore_errors=True)  # stage now holds the previous results
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{os.getpid()}-", dir=target.parent))
    with _signals_held():
        os.rename(target, old / "previous")
        try:
            os.rename(stage, target)
        except OSError:
            os.rename(old / "previous", target)  # put the previous results back
            raise
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def _signals_held():
    """SIGINT and SIGTERM that arrive inside are delivered on leaving (main thread; else as they come)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    held = (signal.SIGINT, signal.SIGTERM)
    before = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
        for s in pending:
            signal.raise_signal(s)


def _exchange(a, b):
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    fn = _renameat2()
    if fn is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(str(a)), at_fdcwd, os.fsencode(str(b)), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):   # kernel or filesystem without it
        return False
    raise OSError(err, os.strerror(err), str(b))


def _renameat2():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def _remove_abandoned(target):
    """Delete ``.<name>.new-<pid>-*`` / ``.old-`` folders whose run (pid) is no longer alive."""
    for p in target.parent.glob(f".{target.name}.*-*-*"):
        kind, _, rest = p.name[len(target.name) + 2:].partition("-")
        pid = rest.split("-", 1)[0]
        if kind in ("new", "old") and pid.isdigit() and p.is_dir() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def _alive(pid):
    """True unless no process has this pid (another user's process counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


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
