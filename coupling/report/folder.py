"""Output folders: written whole and atomically, never at the cost of anything of the user's.

The rule (docs/formats.md, "Output folders"):

* ``--out DIR`` is written into a hidden staging folder next to DIR and
  swapped into place when complete, so DIR holds the previous complete
  results or the new complete results, never a mixture;
* an existing DIR is replaced only if it is an earlier insitu output: it
  carries the marker :data:`MARKER` that insitu writes, and holds nothing
  but the files that marker lists. Any other folder that is not empty, a
  file, the current folder (``.``), a folder holding the scene or one of its
  input files, or a mount point is refused before any work (:class:`OutputError`);
* nothing outside DIR is ever removed: the only siblings insitu deletes are
  its own staging folders (:data:`STAGING` inside, named
  ``.<name>.insitu-new-<pid>-<random>``) whose run has ended;
* the folder gets the permissions of the user's umask.
"""
import ctypes
import errno
import json
import os
import re
import secrets
import shutil
import signal
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

#: the marker file of an insitu output folder: JSON with the schema and every path insitu wrote
MARKER = ".insitu-output.json"
#: the marker of a staging folder while its run writes into it (JSON with the run's pid)
STAGING = ".insitu-staging"
SCHEMA = "insitu.output/1"
#: staging and swapped-out folders: ``.<name>.insitu-<new|old>-<pid>-<random>``
_HIDDEN = re.compile(r"^\.(?P<name>.*)\.insitu-(?P<kind>new|old)-(?P<pid>\d+)-[A-Za-z0-9_]{8,}$")
#: characters of DIR's name kept in the staging folder's name (its own name must fit the file system)
_SHORT = 48


class OutputError(OSError):
    """The output folder cannot or may not be written; the message names it and why."""


# ------------------------------------------------------------------ the rule
def check_target(path, protect=()):
    """The real folder that ``path`` names, if insitu may write it whole.

    Parameters
    ----------
    path : str or Path
        The ``--out`` folder; a symbolic link is followed and the rule applies
        to the folder it points at.
    protect : iterable of path
        Files that must survive (the scene, its mesh or stress points): a
        folder holding one of them is refused.

    Returns
    -------
    Path
        The absolute, resolved folder.

    Raises
    ------
    OutputError
        Naming the folder and why it may not be replaced.
    """
    given = Path(path)
    try:
        target = given.resolve()
    except (OSError, RuntimeError) as e:                 # a symlink loop
        raise OutputError(f"{given}: cannot resolve the output folder ({e})") from None
    shown = str(given) if given.absolute() == target else f"{given} (-> {target})"
    for p in protect:
        if p is None:
            continue
        q = Path(p).resolve()
        if target == q or target in q.parents:
            raise OutputError(f"{shown}: holds {q}, an input of this run; insitu replaces its output folder "
                              "whole: give another folder")
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        raise OutputError(f"{shown}: is {'the current folder' if target == cwd else 'a folder holding the current folder'}"
                          "; insitu replaces its output folder whole: give a new folder, e.g. --out out/run1")
    _check_name(target, shown)
    if os.path.lexists(target):
        if not target.is_dir():
            raise OutputError(f"{shown}: is a file, not a folder; insitu writes a folder there: give another name")
        if os.path.ismount(target):
            raise OutputError(f"{shown}: is a mount point, which cannot be replaced whole: give a folder inside it")
        strangers = foreign_entries(target)
        if strangers:
            why = ("is a folder that insitu did not write (no {MARKER} marker)".format(MARKER=MARKER)
                   if not (target / MARKER).is_file() else "holds files that insitu did not write")
            listed = ", ".join(strangers[:3]) + (f" and {len(strangers) - 3} more" if len(strangers) > 3 else "")
            raise OutputError(f"{shown}: {why}: {listed}; insitu replaces only its own earlier output: "
                              "give a new or empty folder (nothing was changed)")
    return target


def _check_name(target, shown):
    """The name and the path fit the file system (refused before work, not found after)."""
    base = target.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    try:
        name_max = os.pathconf(base, "PC_NAME_MAX")
        path_max = os.pathconf(base, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    if len(os.fsencode(target.name)) > name_max:
        raise OutputError(f"{shown}: the name is {len(os.fsencode(target.name))} bytes long; this file system "
                          f"takes at most {name_max}")
    if len(os.fsencode(str(target))) + 64 > path_max:          # + the longest file name written inside
        raise OutputError(f"{shown}: the path is too long for this file system (at most {path_max} bytes)")


def listed_entries(folder):
    """The relative paths an insitu output folder's marker lists (None without a readable marker)."""
    marker = Path(folder) / MARKER
    try:
        meta = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA or not isinstance(meta.get("files"), list):
        return None
    return {str(f) for f in meta["files"]} | {MARKER}


def foreign_entries(folder):
    """Paths in ``folder`` (relative, sorted) that its insitu marker does not list: all of them without one."""
    listed = listed_entries(folder) or set()
    return [rel for rel in _walk(folder) if rel not in listed]


def _walk(folder):
    """Every path below ``folder`` relative to it, folders with a trailing '/', links not followed."""
    folder = Path(folder)
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for d in list(dirs):
            p = Path(root) / d
            if p.is_symlink():                       # a link to a folder is an entry, never entered
                dirs.remove(d)
                files.append(d)
            else:
                out.append((rel / d).as_posix() + "/")
        out += [(rel / f).as_posix() for f in files]
    return sorted(out)


# ------------------------------------------------------------------ writing
@contextmanager
def output_folder(target, protect=(), command="run"):
    """Stage files in a fresh folder; on success it replaces ``target`` whole.

    The target is checked against the rule (:func:`check_target`) and the
    staging folder created on entry, before the caller's work, so a folder
    that may not or cannot be written is refused at once. The swap is one
    ``renameat2(RENAME_EXCHANGE)`` where the system has it (Linux: atomic even
    under SIGKILL), else two renames with SIGINT and SIGTERM held back between
    them. Staging folders that a killed run left behind are removed on the
    next run's entry.

    Parameters
    ----------
    target : path
        The output folder.
    protect : iterable of path
        Inputs that must not lie inside ``target``.
    command : str
        Written into the marker (``run``, ``pack``, ...).

    Yields
    ------
    Path
        The staging folder to write into. On an exception it is removed and
        ``target`` is left as it was.

    Raises
    ------
    OutputError
        ``target`` may not be replaced, or cannot be created or written
        (permissions, full disk).
    """
    protect = [p for p in protect if p is not None]
    target = check_target(target, protect)
    made = []
    try:
        made = _make_parents(target.parent)
        _remove_abandoned(target.parent)
        stage = _new_stage(target)
    except OSError as e:
        _remove_made(made)
        raise OutputError(f"{target}: cannot create the output folder ({e.strerror or e})") from None
    try:
        yield stage
        _seal(stage, command)
        check_target(target, protect)                 # still an insitu output (or absent) at the swap
        _swap_in(stage, target)
    except OutputError:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_made(made)
        raise
    except OSError as e:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_made(made)
        raise OutputError(f"{target}: cannot write the results ({e.strerror or e})") from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_made(made)
        raise


def _make_parents(parent):
    """Create the missing folders above the target; the ones created, outermost first."""
    missing = []
    p = Path(parent)
    while not p.exists():
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        p.mkdir()
        os.chmod(p, 0o777 & ~umask())
    return list(reversed(missing))


def _remove_made(made):
    """Remove the parents :func:`_make_parents` created, if still empty (innermost first)."""
    for p in reversed(made):
        try:
            p.rmdir()
        except OSError:
            return


def _new_stage(target):
    short = target.name[:_SHORT]
    stage = Path(tempfile.mkdtemp(prefix=f".{short}.insitu-new-{os.getpid()}-", dir=target.parent))
    os.chmod(stage, 0o777 & ~umask())
    (stage / STAGING).write_text(json.dumps({"pid": os.getpid(), "target": str(target)}) + "\n")
    return stage


def _seal(stage, command):
    """Write the marker listing every path the run wrote; drop the staging marker."""
    (stage / STAGING).unlink()
    from .. import __version__

    meta = {"schema": SCHEMA, "command": command, "version": __version__, "files": _walk(stage)}
    tmp = stage / (MARKER + ".part")
    tmp.write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, stage / MARKER)


def umask():
    """The process's umask, read without changing it where the system tells (Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _swap_in(stage, target):
    """Put ``stage`` at ``target``; the previous ``target`` (an insitu output), if any, is then removed."""
    if not os.path.lexists(target):
        os.rename(stage, target)                 # atomic: target appears whole
        return
    if _exchange(stage, target):                 # atomic: target is old or new, at every instant
        remove_output(stage)                     # stage now holds the previous results
        return
    old = target.parent / f".{target.name[:_SHORT]}.insitu-old-{os.getpid()}-{secrets.token_hex(4)}"
    with _signals_held():
        os.rename(target, old)
        try:
            os.rename(stage, target)
        except OSError:
            os.rename(old, target)               # put the previous results back
            raise
    remove_output(old)


def remove_output(folder):
    """Remove an insitu output folder by its marker's list: nothing it does not list is touched.

    Should anything unlisted be left (put there while the run wrote), the
    folder is kept under the visible name ``<name>.kept-<pid>`` beside it.
    """
    folder = Path(folder)
    listed = listed_entries(folder) or {MARKER}
    for rel in sorted(listed, key=lambda s: -s.count("/")):
        p = folder / rel.rstrip("/")
        try:
            if rel.endswith("/"):
                if p.is_dir() and not p.is_symlink():
                    p.rmdir()
            elif p.is_symlink() or p.is_file():
                p.unlink()
        except OSError:
            pass
    try:
        folder.rmdir()
    except OSError:
        m = _HIDDEN.match(folder.name)
        name = m.group("name") if m else folder.name.lstrip(".")
        kept = folder.parent / f"{name}.kept-{os.getpid()}"
        os.rename(folder, kept)
        print(f"insitu: {kept}: kept what was put into the old output folder during the run", file=sys.stderr)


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


def _remove_abandoned(parent):
    """Remove insitu's own hidden staging / swapped-out folders in ``parent`` whose run has ended.

    Only folders named as insitu names them *and* holding its marker: a
    staging folder (:data:`STAGING` with the same pid) is insitu's whole; one
    holding an earlier output (:data:`MARKER`) is removed by its list.
    """
    for p in Path(parent).iterdir():
        m = _HIDDEN.match(p.name)
        if m is None or p.is_symlink() or not p.is_dir() or _alive(int(m.group("pid"))):
            continue
        try:
            staged = json.loads((p / STAGING).read_text())
        except (OSError, ValueError):
            staged = None
        if isinstance(staged, dict) and staged.get("pid") == int(m.group("pid")):
            shutil.rmtree(p, ignore_errors=True)
        elif listed_entries(p) is not None and not foreign_entries(p):
            remove_output(p)


def _alive(pid):
    """True unless no process has this pid (another user's process counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True
