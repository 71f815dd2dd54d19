"""The scene file (TOML): validation, units and defaults.

A scene is read into a plain nested dict with every key present (defaults
filled in). Anything wrong -- an unknown key, a wrong type, a value out of
range, an unreadable file -- raises :class:`SceneError` naming the key (or
file) and what was expected, before any work starts. SI units throughout.
"""
import difflib
import math
import tomllib
from pathlib import Path

import numpy as np


class SceneError(ValueError):
    """Bad scene input; the message names the key or file and what was expected."""


REQUIRED = object()   # marker: no default
OPTIONAL = None       # marker: may be absent (stays None)


def _number(lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, allow_inf=False):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SceneError(f"{key}: expected a number, got {_show(v)}")
        v = float(v)
        if not math.isfinite(v) and not (allow_inf and v == math.inf):
            raise SceneError(f"{key}: expected a finite number, got {v}")
        if v < lo or (lo_open and v == lo) or v > hi or (hi_open and v == hi):
            raise SceneError(f"{key}: expected a value in {'(' if lo_open else '['}{lo:g}, "
                             f"{hi:g}{')' if hi_open else ']'}, got {v:g}")
        return v
    return check


def _positive(key, v):
    return _number(0.0, lo_open=True)(key, v)


def _finite(key, v):
    return _number()(key, v)


def _integer(lo=0):
    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            raise SceneError(f"{key}: expected a whole number, got {_show(v)}")
        if v < lo:
            raise SceneError(f"{key}: expected a whole number >= {lo}, got {v}")
        return v
    return check


def _boolean(key, v):
    if not isinstance(v, bool):
        raise SceneError(f"{key}: expected true or false, got {_show(v)}")
    return v


def _choice(*options):
    def check(key, v):
        if v not in options:
            raise SceneError(f"{key}: expected one of {', '.join(map(repr, options))}, got {_show(v)}")
        return v
    return check


def _string(key, v):
    if not isinstance(v, str) or not v.strip():
        raise SceneError(f"{key}: expected a non-empty string, got {_show(v)}")
    return v


def _point(key, v):
    if isinstance(v, np.ndarray):             # a scene validated before
        v = v.tolist()
    if not isinstance(v, list) or len(v) != 2:
        raise SceneError(f"{key}: expected a point [x, y] in metres, got {_show(v)}")
    return [_finite(f"{key}[{i}]", c) for i, c in enumerate(v)]


def _polygon(key, v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, list) or len(v) < 3:
        raise SceneError(f"{key}: expected a list of at least 3 points [[x, y], ...] in metres, "
                         f"got {_show(v)}")
    return np.array([_point(f"{key}[{i}]", p) for i, p in enumerate(v)])


def _polygons(key, v):
    if not isinstance(v, list):
        raise SceneError(f"{key}: expected a list of polygons [[[x, y], ...], ...], got {_show(v)}")
    return [_polygon(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _show(v):
    text = repr(v)
    return text if len(text) < 60 else text[:57] + "..."


#: section -> key -> (check, default)
SCHEMA = {
    "material": {
        "E": (_positive, REQUIRED),
        "nu": (_number(-1.0, 0.5, lo_open=True, hi_open=True), REQUIRED),
        "density": (_positive, REQUIRED),
    },
    "virgin_stress": {
        "kind": (_choice("uniform", "geostatic", "farfield"), REQUIRED),
        "sxx": (_finite, 0.0),
        "syy": (_finite, 0.0),
        "sxy": (_finite, 0.0),
        "surface_y": (_finite, 0.0),
        "K0": (_number(0.0), 0.5),
        "sxx_tectonic": (_finite, 0.0),
    },
    "domain": {
        "polygon": (_polygon, OPTIONAL),
        "holes": (_polygons, []),
        "fixed_point": (_point, [0.0, 0.0]),
    },
    "farfield": {
        "mesh": (_string, OPTIONAL),
        "tunnel": (None, OPTIONAL),           # sub-table, validated by fem
        "dem_group": (_string, "dem"),
        "load": (_choice("gravity", "geostatic", "uniform"), "gravity"),
        "points": (_string, OPTIONAL),
    },
    "particles": {
        "mean_radius": (_positive, REQUIRED),
        "cv": (_number(0.0, 0.6), 0.25),
        "seed": (_integer(0), 1),
    },
    "contact": {
        "kn": (_positive, OPTIONAL),
        "kt_kn": (_number(0.0), OPTIONAL),
        "tolerance": (_number(0.0, 1.0), 0.2),
        "tensile_strength": (_number(0.0, allow_inf=True), math.inf),
        "shear_strength": (_number(0.0, allow_inf=True), math.inf),
        "friction": (_number(0.0, 10.0), 0.5),
    },
    "damping": {
        "alpha": (_number(0.0, 1.0, hi_open=True), 0.4),
        "xi": (_number(0.0, 10.0), 0.8),
    },
    "install": {
        "strategy": (_choice("A", "B", "static", "auto"), "A"),
        "loading_time": (_positive, 1e-3),
        "relax_time": (_number(0.0), 9e-3),
        "rve_factor": (_number(0.5, 50.0), 4.0),
        "accuracy": (_number(0.0, 1.0, lo_open=True), 0.005),
        "calibrate": (_boolean, True),
        "dt_safety": (_positive, 0.5),
        "allow_unstable": (_boolean, False),
    },
    "output": {
        "vtk": (_boolean, True),
        "lammps": (_boolean, False),
    },
}

REQUIRED_SECTIONS = ("material", "virgin_stress", "particles")


def load_scene(source):
    """Read and validate a scene.

    Parameters
    ----------
    source : str, Path or dict
        A TOML file, or the already-parsed dict.

    Returns
    -------
    dict
        Every section and key of :data:`SCHEMA`, defaults filled in, plus
        ``name`` and ``path`` (the file, or None for a dict).

    Raises
    ------
    SceneError
        Naming the key or file and what was expected.
    """
    path = None
    if isinstance(source, dict):
        raw = dict(source)
        path = raw.pop("path", None)           # a scene loaded before validates again
        path = Path(path) if path is not None else None
    else:
        path = Path(source)
        try:
            text = path.read_bytes()
        except OSError as e:
            raise SceneError(f"{path}: cannot read the scene file ({e.strerror or e})") from None
        try:
            raw = tomllib.loads(text.decode("utf-8"))
        except UnicodeDecodeError:
            raise SceneError(f"{path}: not a text (UTF-8) file") from None
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{path}: not valid TOML: {e}") from None
    return _validate(raw, path)


def closest(word, valid):
    """``"; did you mean 'x'?"`` for the valid name nearest to a misspelt one ("" if none is near)."""
    near = difflib.get_close_matches(str(word), list(valid), n=1, cutoff=0.6)
    return f"; did you mean '{near[0]}'?" if near else ""


def _validate(raw, path):
    scene = {}
    unknown = set(raw) - set(SCHEMA) - {"name"}
    if unknown:
        bad = sorted(unknown)[0]
        raise SceneError(f"{bad}: unknown section or key{closest(bad, ['name', *SCHEMA])} (known: name, "
                         f"{', '.join(SCHEMA)})")
    name = raw.get("name", path.stem if path else "scene")
    scene["name"] = _string("name", name)
    if any(c in scene["name"] for c in "/\\") or scene["name"] in (".", ".."):
        raise SceneError(f"name: expected a plain name (it names the output folder), got {name!r}")
    for section, keys in SCHEMA.items():
        table = raw.get(section, {})
        if section not in raw and section in REQUIRED_SECTIONS:
            raise SceneError(f"[{section}]: required section is missing")
        if not isinstance(table, dict):
            raise SceneError(f"{section}: expected a table [{section}], got {_show(table)}")
        extra = set(table) - set(keys)
        if extra:
            bad = sorted(extra)[0]
            raise SceneError(f"{section}.{bad}: unknown key{closest(bad, keys)} (known: {', '.join(keys)})")
        out = {}
        for key, (check, default) in keys.items():
            full = f"{section}.{key}"
            if key in table and table[key] is not None:     # None: not given (a dict from Python)
                value = table[key]
                if check is None:
                    if not isinstance(value, dict):
                        raise SceneError(f"{full}: expected a table, got {_show(value)}")
                    out[key] = value
                else:
                    out[key] = check(full, value)
            elif default is REQUIRED:
                raise SceneError(f"{full}: required key is missing")
            else:
                out[key] = default
        scene[section] = out
    scene["path"] = str(path) if path else None
    _cross_checks(scene)
    return scene


def _cross_checks(scene):
    vs, dom, ff = scene["virgin_stress"], scene["domain"], scene["farfield"]
    mesh_domain = ff["mesh"] is not None or ff["tunnel"] is not None
    if dom["polygon"] is None and not mesh_domain:
        raise SceneError("domain.polygon: required (or a far-field mesh with a DEM group: "
                         "farfield.mesh or [farfield.tunnel])")
    if vs["kind"] == "farfield" and not (mesh_domain or ff["points"]):
        raise SceneError("virgin_stress.kind: 'farfield' needs farfield.mesh, [farfield.tunnel] "
                         "or farfield.points")
    if vs["kind"] == "uniform" and vs["sxx"] == vs["syy"] == vs["sxy"] == 0.0:
        raise SceneError("virgin_stress: kind 'uniform' needs a non-zero tensor (sxx, syy, sxy in Pa)")
    c = scene["contact"]
    if (c["kn"] is None) != (c["kt_kn"] is None) and not scene["install"]["calibrate"]:
        raise SceneError("contact.kn, contact.kt_kn: give both, or set install.calibrate = true")
    if scene["path"] is not None:
        base = Path(scene["path"]).parent
        for key in ("mesh", "points"):
            if ff[key] is not None:
                p = (base / ff[key]) if not Path(ff[key]).is_absolute() else Path(ff[key])
                if not p.is_file():
                    raise SceneError(f"farfield.{key}: file not found: {p}")
                ff[key] = str(p)


def domain_loops(scene):
    """The scene's ``[domain]`` as loops [outer, hole1, ...] of (m, 2) arrays [m]."""
    dom = scene["domain"]
    if dom["polygon"] is None:
        raise SceneError("domain.polygon: this command needs the domain as a polygon")
    return [dom["polygon"]] + list(dom["holes"])
