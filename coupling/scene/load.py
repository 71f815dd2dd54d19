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


def _number(lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, allow_inf=False, unit=""):
    unit = f" {unit}" if unit else ""

    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SceneError(f"{key}: expected a number, got {_show(v)}")
        v = float(v)
        if not math.isfinite(v) and not (allow_inf and v == math.inf):
            raise SceneError(f"{key}: expected a finite number, got {v}")
        if v < lo or (lo_open and v == lo) or v > hi or (hi_open and v == hi):
            raise SceneError(f"{key}: expected a value in {'(' if lo_open else '['}{lo:g}, "
                             f"{hi:g}{')' if hi_open else ']'}{unit}, got {v:g}")
        return v
    return check


#: bounds that no scene on Earth needs to pass: they catch a unit slip (mm for m, MPa for Pa
#: read as 1e6 times too large) before it overflows a solver
MAX_LENGTH = 1e7           # m, beyond the Earth's radius
MAX_STRESS = 1e10          # Pa, 10 GPa: ten times the virgin stress 30 km down
#: the smallest virgin stress that means anything [Pa] (the DEM's stresses below it are round-off)
MIN_STRESS = 1.0


def _coordinate(key, v):
    return _number(-MAX_LENGTH, MAX_LENGTH, unit="m")(key, v)


def _stress(key, v):
    return _number(-MAX_STRESS, MAX_STRESS, unit="Pa")(key, v)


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
    return [_coordinate(f"{key}[{i}]", c) for i, c in enumerate(v)]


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


def _weight(key, v):
    if v == "auto" or isinstance(v, bool):
        return v
    raise SceneError(f"{key}: expected \"auto\", true or false, got {_show(v)}")


def _show(v):
    text = repr(v)
    return text if len(text) < 60 else text[:57] + "..."


#: section -> key -> (check, default)
SCHEMA = {
    "material": {
        "E": (_number(1e3, 1e13, unit="Pa"), REQUIRED),
        "nu": (_number(-1.0, 0.5, lo_open=True, hi_open=True), REQUIRED),
        "density": (_number(1.0, 1e5, unit="kg/m3"), REQUIRED),
    },
    "virgin_stress": {
        "kind": (_choice("uniform", "geostatic", "farfield"), REQUIRED),
        "sxx": (_stress, 0.0),
        "syy": (_stress, 0.0),
        "sxy": (_stress, 0.0),
        "surface_y": (_coordinate, 0.0),
        "K0": (_number(0.0, 100.0), 0.5),
        "sxx_tectonic": (_stress, 0.0),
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
        "weight": (_weight, "auto"),
    },
    "particles": {
        "mean_radius": (_number(1e-6, 1e3, unit="m"), REQUIRED),
        "cv": (_number(0.0, 0.6), 0.25),
        "seed": (_integer(0), 1),
    },
    "contact": {
        "kn": (_number(0.0, 1e16, lo_open=True, unit="Pa"), OPTIONAL),
        "kt_kn": (_number(0.0, 10.0), OPTIONAL),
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
        "loading_time": (_number(0.0, 1e3, lo_open=True, unit="s"), 1e-3),
        "relax_time": (_number(0.0, 1e3, unit="s"), 9e-3),
        "rve_factor": (_number(0.5, 50.0), 4.0),
        "accuracy": (_number(0.0, 1.0, lo_open=True), 0.005),
        "calibrate": (_boolean, True),
        "dt_safety": (_number(0.0, 100.0, lo_open=True), 0.5),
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
        given = raw.pop("given", None)
        if given is not None:                  # ... and keeps what its file gave (not the defaults)
            return _validate(raw, path, set(given))
    else:
        path = Path(source)
        raw = _parse(read_input(path, "scene file", MAX_SCENE_BYTES, SceneError), path)
    try:
        return _validate(raw, path)
    except RecursionError:
        raise SceneError(f"{path or 'scene'}: tables nested too deep to be a scene") from None


#: a scene file is a few kB; a larger one is not a scene (and a device such as /dev/zero never ends)
MAX_SCENE_BYTES = 1 << 20


def read_input(path, what, max_bytes, error=ValueError):
    """The bytes of an input file, refused unless it is a regular file of at most ``max_bytes``.

    A FIFO would block, a device such as ``/dev/zero`` never ends: only
    regular files are read.
    """
    import stat

    path = Path(path)
    try:
        st = path.stat()
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file (a folder, device or pipe); expected the {what}")
    if st.st_size > max_bytes:
        raise error(f"{path}: {st.st_size} bytes is too large for a {what} (at most {max_bytes})")
    try:
        with open(path, "rb") as f:
            return f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror or e})") from None


def _parse(data, path):
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text (UTF-8) file") from None
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    except RecursionError:
        raise SceneError(f"{path}: tables or arrays nested too deep to be a scene") from None


def shown(key):
    """A key as written in a message: bare if it is a plain name, else quoted (control characters escaped)."""
    key = str(key)
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else repr(key)


def closest(word, valid):
    """``"; did you mean 'x'?"`` for the valid name nearest to a misspelt one ("" if none is near)."""
    near = difflib.get_close_matches(str(word), list(valid), n=1, cutoff=0.6)
    return f"; did you mean '{near[0]}'?" if near else ""


def _validate(raw, path, given=None):
    scene = {}
    unknown = set(raw) - set(SCHEMA) - {"name"}
    if unknown:
        bad = sorted(unknown)[0]
        raise SceneError(f"{shown(bad)}: unknown section or key{closest(bad, ['name', *SCHEMA])} (known: name, "
                         f"{', '.join(SCHEMA)})")
    name = raw.get("name", path.stem if path else "scene")
    scene["name"] = _string("name", name)
    if (any(c in scene["name"] for c in "/\\") or scene["name"] in (".", "..")
            or not scene["name"].isprintable()):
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
            raise SceneError(f"{section}.{shown(bad)}: unknown key{closest(bad, keys)} (known: {', '.join(keys)})")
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
    if given is None:
        given = {f"{sec}.{k}" for sec in SCHEMA if isinstance(raw.get(sec), dict)
                 for k, v in raw[sec].items() if v is not None}
    scene["given"] = sorted(given)
    _cross_checks(scene)
    return scene


#: keys of [virgin_stress] that each way of giving the virgin stress uses (the others must not be given)
STRESS_KEYS = {"uniform": ("sxx", "syy", "sxy"), "geostatic": ("surface_y", "K0", "sxx_tectonic"),
               "gravity": (), "points": ()}


def _refuse_given(scene, keys, why):
    given = set(scene["given"])
    hit = [k for k in keys if k in given]
    if hit:
        raise SceneError(f"{hit[0]}: {why}; remove it (insitu does not ignore a key silently)")


def _stress_source(scene):
    """How the scene gives its virgin stress: 'uniform', 'geostatic', 'gravity' (an FE solve) or 'points'."""
    vs, ff = scene["virgin_stress"], scene["farfield"]
    if vs["kind"] != "farfield":
        return vs["kind"]
    if ff["points"] is not None:
        return "points"
    return ff["load"]


def _consistent(scene):
    """Refuse combinations where a given key would be dropped or contradicted."""
    vs, dom, ff = scene["virgin_stress"], scene["domain"], scene["farfield"]
    given = set(scene["given"])
    sources = [k for k in ("mesh", "tunnel", "points") if ff[k] is not None]
    if len(sources) > 1:
        raise SceneError(f"farfield.{sources[1]}: give one of farfield.mesh, [farfield.tunnel] or farfield.points, "
                         f"not both farfield.{sources[0]} and farfield.{sources[1]}")
    if dom["polygon"] is None and "domain.holes" in given:
        raise SceneError("domain.holes: holes belong to domain.polygon; a mesh-located zone takes its holes "
                         "from the mesh")
    source = _stress_source(scene)
    unused = [f"virgin_stress.{k}" for kind, keys in STRESS_KEYS.items() if kind != source for k in keys
              if k not in STRESS_KEYS.get(source, ())]
    how = {"uniform": "the virgin stress is the uniform tensor (sxx, syy, sxy)",
           "geostatic": "the virgin stress is geostatic (surface_y, K0, sxx_tectonic)",
           "gravity": "the virgin stress comes from the far field's gravity solve (use farfield.load = "
                      "'geostatic' to assign K0 and a tectonic stress)",
           "points": "the virgin stress comes from farfield.points"}[source]
    _refuse_given(scene, unused, f"not used: {how}")
    if ff["points"] is not None and vs["kind"] != "farfield":
        raise SceneError(f"farfield.points: not used: virgin_stress.kind is '{vs['kind']}' (set kind = 'farfield' "
                         "to take the virgin stress from the points)")
    if ff["points"] is not None:
        _refuse_given(scene, ["farfield.load", "farfield.dem_group"],
                      "applies to a far-field mesh, not to farfield.points")
    mesh = ff["mesh"] is not None or ff["tunnel"] is not None
    if vs["kind"] in ("uniform", "geostatic") and mesh:
        if "farfield.load" in given and ff["load"] != vs["kind"]:
            raise SceneError(f"farfield.load: '{ff['load']}' contradicts virgin_stress.kind = '{vs['kind']}'; "
                             f"with a mesh the far field carries the scene's virgin stress: set load = "
                             f"'{vs['kind']}' or virgin_stress.kind = 'farfield'")
        ff["load"] = vs["kind"]
    if not mesh and "farfield.load" in given and ff["points"] is None:
        raise SceneError("farfield.load: applies to a far-field mesh (farfield.mesh or [farfield.tunnel]); "
                         "the scene has none")
    if "farfield.weight" in given and source != "points":
        raise SceneError("farfield.weight: applies to farfield.points (a mesh's load decides the weight)")


def _cross_checks(scene):
    vs, dom, ff = scene["virgin_stress"], scene["domain"], scene["farfield"]
    _consistent(scene)
    mesh_domain = ff["mesh"] is not None or ff["tunnel"] is not None
    if dom["polygon"] is None and not mesh_domain:
        raise SceneError("domain.polygon: required (or a far-field mesh with a DEM group: "
                         "farfield.mesh or [farfield.tunnel])")
    if vs["kind"] == "farfield" and not (mesh_domain or ff["points"]):
        raise SceneError("virgin_stress.kind: 'farfield' needs farfield.mesh, [farfield.tunnel] "
                         "or farfield.points")
    if _stress_source(scene) == "uniform" and math.sqrt(vs["sxx"]**2 + vs["syy"]**2 + 2 * vs["sxy"]**2) < MIN_STRESS:
        raise SceneError(f"virgin_stress: a uniform stress needs a tensor (sxx, syy, sxy in Pa) of at least "
                         f"{MIN_STRESS:g} Pa, got ({vs['sxx']:g}, {vs['syy']:g}, {vs['sxy']:g})")
    if dom["polygon"] is not None:
        dom["polygon"], dom["holes"] = _domain_polygons(dom["polygon"], dom["holes"])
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


def _domain_polygons(polygon, holes):
    """The domain validated and oriented (outer CCW, holes CW; repeated vertices dropped).

    Raises SceneError naming ``domain.polygon`` or ``domain.holes[k]``: open or
    degenerate, self-intersecting, crossing, a hole outside.
    """
    import re

    from dem.packing import prepare_loops

    names = ["domain.polygon"] + [f"domain.holes[{k}]" for k in range(len(holes))]
    try:
        loops = prepare_loops([polygon, *holes])
    except ValueError as e:
        raise SceneError(re.sub(r"loops\[(\d+)\]", lambda m: names[int(m.group(1))], str(e))) from None
    return loops[0], loops[1:]


def domain_loops(scene):
    """The scene's ``[domain]`` as loops [outer, hole1, ...] of (m, 2) arrays [m]."""
    dom = scene["domain"]
    if dom["polygon"] is None:
        raise SceneError("domain.polygon: this command needs the domain as a polygon")
    return [dom["polygon"]] + list(dom["holes"])


def input_files(scene):
    """The files a run of the scene reads (the scene, its mesh or stress points): an output folder may not hold them."""
    ff = scene["farfield"]
    return [p for p in (scene["path"], ff["mesh"], ff["points"]) if p is not None]
