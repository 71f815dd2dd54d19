"""Read a LAMMPS run of an exported installation back: the statistics of report.json.

``insitu compare lammps DIR`` after ``lmp -in in.insitu`` in DIR. The micro
stress of a disc is insitu's (Eq. 25) from LAMMPS's bond forces
(``bonds.dump``), each acting at insitu's contact point r_i + g/2, with the
paper's reaction correction (Eqs. 26-27) on the held boundary discs; RVE
averages as insitu's (:func:`dem.stress.rve_average`). LAMMPS's own per-atom
stress (``compute stress/atom``: half of each bond's ``d ⊗ F`` to each disc,
the midpoint split of the BPM lever) is reported beside it as
``micro_lammps``: the same RVE averages, a different split between large and
small discs.
"""
import json
import re
from pathlib import Path

import numpy as np

from dem import stress as dstress
from dem.stress import COMPONENTS

from ..physics.statistics import frob, state_statistics
from .export import SCHEMA

COLUMNS = ("id", "type", "radius", "x", "y", "fx", "fy", "tqz", "c_stress[1]", "c_stress[2]", "c_stress[4]")


class ResultsError(ValueError):
    """A LAMMPS result folder that cannot be read (names the file and what is wrong)."""


def _lines(path):
    """The text lines of a file LAMMPS wrote; ResultsError for a missing, binary or non-regular file."""
    import stat

    path = Path(path)
    try:
        if not stat.S_ISREG(path.stat().st_mode):
            raise ResultsError(f"{path}: not a regular file")
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise ResultsError(f"{path}: not a text file (binary data); expected what LAMMPS wrote") from None
    except OSError as e:
        raise ResultsError(f"{path}: cannot read ({e.strerror or e}); run 'lmp -in in.insitu' in "
                           f"{path.parent} first") from None


def _finite(path, data):
    if not np.all(np.isfinite(data)):
        row = int(np.flatnonzero(~np.all(np.isfinite(data.reshape(len(data), -1)), axis=1))[0])
        raise ResultsError(f"{path}: a non-finite value (NaN or inf) in row {row + 1} of the last snapshot: "
                           "the LAMMPS run diverged")
    return data


def _last_snapshot(path, kind):
    """(first line index, lines) of the last ``ITEM: TIMESTEP`` block of a LAMMPS dump file."""
    lines = _lines(path)
    starts = [k for k, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")]
    if not starts:
        raise ResultsError(f"{path}: not a LAMMPS {kind} (no 'ITEM: TIMESTEP' line)")
    return starts[-1], lines[starts[-1]:]


def read_dump(path):
    """The last snapshot of a LAMMPS ``dump custom`` text file, as ``{column: array}``, sorted by id."""
    path = Path(path)
    start, block = _last_snapshot(path, "dump")
    try:
        step = int(block[1])
        n = int(block[3])
        head = next(k for k, ln in enumerate(block) if ln.startswith("ITEM: ATOMS"))
    except (IndexError, ValueError, StopIteration):
        raise ResultsError(f"{path}: truncated or malformed header after line {start + 1}") from None
    names = block[head].split()[2:]
    rows = block[head + 1:head + 1 + n]
    if len(rows) != n:
        raise ResultsError(f"{path}: {n} atoms announced, {len(rows)} rows found (truncated?)")
    try:
        data = np.array([row.split() for row in rows], dtype=float)
    except ValueError:
        raise ResultsError(f"{path}: a row of the last snapshot is not {len(names)} numbers") from None
    if data.ndim != 2 or data.shape[1] != len(names):
        raise ResultsError(f"{path}: rows of the last snapshot do not have {len(names)} columns")
    _finite(path, data)
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise ResultsError(f"{path}: columns {missing} missing (found {names})")
    data = data[np.argsort(data[:, names.index("id")], kind="stable")]
    out = {c: data[:, names.index(c)] for c in names}
    out["step"] = step
    return out


def read_bonds(path, n):
    """Bonds (0-based i, j) and the force on i [N/m] from the ``bonds.dump`` local dump."""
    path = Path(path)
    start, block = _last_snapshot(path, "local dump")
    try:
        m = int(block[3])
        head = next(k for k, ln in enumerate(block) if ln.startswith("ITEM: ENTRIES"))
        data = np.array([row.split() for row in block[head + 1:head + 1 + m]], dtype=float).reshape(-1, 4)
    except (IndexError, ValueError, StopIteration):
        raise ResultsError(f"{path}: truncated or malformed after line {start + 1}") from None
    if len(data) != m:
        raise ResultsError(f"{path}: {m} bonds announced, {len(data)} rows found (truncated?)")
    _finite(path, data)
    i, j = data[:, 0].astype(np.int64) - 1, data[:, 1].astype(np.int64) - 1
    if m and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
        raise ResultsError(f"{path}: a bond refers to an atom outside 1..{n}")
    return i, j, data[:, 2:4]


def contact_micro_stress(x, r, i, j, force):
    """insitu's micro stress (Eq. 25, (n, 3) Voigt) of bond forces acting at the contact points r + g/2."""
    dxy = x[j] - x[i]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    lever = r[i] + 0.5 * (d - r[i] - r[j])
    cp = x[i] + (lever / d)[:, None] * dxy
    return dstress.voigt(dstress.micro_stress(x, r, i, j, cp, force))


def read_wall_time(path):
    """(seconds in the runs' loops, MPI ranks) from a LAMMPS log; (None, None) without one."""
    try:
        text = "\n".join(_lines(path))
    except ResultsError:
        return None, None
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs", text)
    if not loops:
        return None, None
    return float(sum(float(t) for t, _ in loops)), int(loops[-1][1])


def _load_json(path):
    try:
        meta = json.loads("\n".join(_lines(path)))
    except ResultsError as e:
        raise ResultsError(f"{e}; is this an 'insitu export lammps' folder?") from None
    except (json.JSONDecodeError, RecursionError) as e:
        raise ResultsError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
        raise ResultsError(f"{path}: schema {meta.get('schema') if isinstance(meta, dict) else None!r}, "
                           f"expected {SCHEMA!r}")
    for key, kind in (("n_particles", int), ("rve_radius", float), ("relax_ratio", float), ("insitu", dict)):
        if not isinstance(meta.get(key), (kind, int) if kind is float else kind) or isinstance(meta.get(key), bool):
            raise ResultsError(f"{path}: {key}: missing or not a {kind.__name__}")
    try:
        [float(meta["insitu"]["averaged"][c]["mean"]) for c in COMPONENTS]
    except (KeyError, TypeError, ValueError):
        raise ResultsError(f"{path}: insitu.averaged: expected insitu's averaged means (sxx, syy, sxy)") from None
    return meta


def _load_npz(path, n):
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            side = {k: z[k] for k in ("r", "held", "target", "loops", "loop_sizes")}
    except KeyError as e:
        raise ResultsError(f"{path}: array {e} missing") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ResultsError(f"{path}: cannot read ({type(e).__name__}: {e})") from None
    if len(side["r"]) != n:
        raise ResultsError(f"{path}: {len(side['r'])} particles, insitu_lammps.json says {n}")
    bounds = np.cumsum(side["loop_sizes"])[:-1]
    side["loops"] = np.split(side["loops"], bounds)
    return side


def compare(folder):
    """Statistics of LAMMPS's installed state in ``folder``, against the target and insitu's own run.

    Returns
    -------
    dict
        ``target``, ``micro``, ``averaged``, ``relative_error`` (report.json's
        definitions), ``field_error``, ``micro_lammps`` (LAMMPS's per-atom split), ``n_particles``, ``insitu_difference`` (LAMMPS's
        averaged means minus insitu's, over ‖insitu‖, per component and
        norm) and ``lammps`` (steps, unbalanced ratio, quasi-static, loop
        seconds, MPI ranks).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultsError(f"{folder}: no such folder")
    meta = _load_json(folder / "insitu_lammps.json")
    side = _load_npz(folder / "insitu_lammps.npz", meta["n_particles"])
    dump = read_dump(folder / "final.dump")
    if len(dump["id"]) != meta["n_particles"] or not np.array_equal(dump["id"], np.arange(1, len(side["r"]) + 1)):
        raise ResultsError(f"{folder / 'final.dump'}: atoms {len(dump['id'])} (ids 1..n expected), "
                           f"the export has {meta['n_particles']} (atoms lost in LAMMPS?)")
    x = np.column_stack([dump["x"], dump["y"]])
    r = side["r"]
    i, j, force = read_bonds(folder / "bonds.dump", len(r))
    held = side["held"].astype(bool)
    reaction = -np.column_stack([dump["fx"], dump["fy"]])

    def corrected(micro):
        return dstress.reaction_correction(micro, r, reaction, np.zeros(len(r)), held)

    micro = corrected(contact_micro_stress(x, r, i, j, force))
    averaged = dstress.rve_average(x, r, micro, side["loops"], meta["rve_radius"])
    st = state_statistics(micro, averaged, side["target"], x, side["loops"], meta["rve_radius"])
    stats = st.as_report()
    per_atom = np.column_stack([dump["c_stress[1]"], dump["c_stress[2]"], dump["c_stress[4]"]])
    stats["micro_lammps"] = dstress.statistics(corrected(per_atom / (np.pi * r**2)[:, None]))
    stats["n_particles"] = int(len(r))
    ins = np.array([meta["insitu"]["averaged"][c]["mean"] for c in COMPONENTS])
    got = st.averaged.mean
    diff = {c: float((got[k] - ins[k]) / frob(ins)) for k, c in enumerate(COMPONENTS)}
    diff["norm"] = float(frob(got - ins) / frob(ins))
    stats["insitu_difference"] = diff
    stats["lammps"] = _status(folder, meta, dump["step"])
    return stats


def _status(folder, meta, step):
    """What LAMMPS's own files say of the run (status line, log)."""
    status = {"steps": int(step), "unbalanced_ratio": None, "quasi_static": None}
    try:
        s = json.loads((folder / "lammps_status.json").read_text())
        status["unbalanced_ratio"] = float(s["unbalanced_ratio"])
        status["quasi_static"] = bool(s["unbalanced_ratio"] < meta["relax_ratio"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    status["loop_seconds"], status["ranks"] = read_wall_time(folder / "log.lammps")
    return status
