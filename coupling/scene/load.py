"""Reading a scene file (TOML): validation against the schema, defaults, and the keys' consistency.

A scene is read into a plain nested dict with every key present (defaults
filled in). Anything wrong -- an unknown key, a wrong type, a value out of
range, a key the scene's way of giving the stress would not use, an
unreadable file -- raises :class:`SceneError` naming the key (or file) and
what was expected, before any work starts. SI units throughout.
"""
import difflib
import math
import tomllib
from pathlib import Path

from .schema import MIN_STRESS, REQUIRED, REQUIRED_SECTIONS, SCHEMA, SceneError, show, string

def load_scene(source, farfield=None):
    """Read and validate a scene.

    Parameters
    ----------
    source : str, Path or dict
        A TOML file, or the already-parsed dict.
    farfield : fem.FarField, optional
        A far field given in memory (:meth:`fem.FarField.from_skfem`) in place
        of the scene's ``[farfield]``: the scene then gives no mesh, tunnel,
        points, load or DEM group, and its zone is the far field's unless
        ``[domain] polygon`` says otherwise.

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
    path, given = None, None
    if isinstance(source, dict):
        raw = dict(source)
        path = raw.pop("path", None)           # a scene loaded before validates again
        path = Path(path) if path is not None else None
        given = raw.pop("given", None)         # ... and keeps what its file gave (not the defaults)
        given = None if given is None else set(given)
        external = raw.pop("external_farfield", False)
        farfield = farfield if farfield is not None else (True if external else None)
    else:
        path = Path(source)
        raw = _parse(read_input(path, "scene file", MAX_SCENE_BYTES, SceneError), path)
    try:
        return _validate(raw, path, given, external=farfield is not None)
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


def _validate(raw, path, given=None, external=False):
    scene = {}
    unknown = set(raw) - set(SCHEMA) - {"name"}
    if unknown:
        bad = sorted(unknown)[0]
        raise SceneError(f"{shown(bad)}: unknown section or key{closest(bad, ['name', *SCHEMA])} (known: name, "
                         f"{', '.join(SCHEMA)})")
    name = raw.get("name", path.stem if path else "scene")
    scene["name"] = string("name", name)
    if (any(c in scene["name"] for c in "/\\") or scene["name"] in (".", "..")
            or not scene["name"].isprintable()):
        raise SceneError(f"name: expected a plain name (it names the output folder), got {name!r}")
    for section, keys in SCHEMA.items():
        table = raw.get(section, {})
        if section not in raw and section in REQUIRED_SECTIONS:
            raise SceneError(f"[{section}]: required section is missing")
        if not isinstance(table, dict):
            raise SceneError(f"{section}: expected a table [{section}], got {show(table)}")
        extra = set(table) - set(keys)
        if extra:
            bad = sorted(extra)[0]
            raise SceneError(f"{section}.{shown(bad)}: unknown key{closest(bad, keys)} (known: {', '.join(keys)})")
        out = {}
        for key, (check, default, _, _) in keys.items():
            full = f"{section}.{key}"
            if key in table and table[key] is not None:     # None: not given (a dict from Python)
                value = table[key]
                if check is None:
                    if not isinstance(value, dict):
                        raise SceneError(f"{full}: expected a table, got {show(value)}")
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
    scene["external_farfield"] = bool(external)
    if external:
        _external_farfield(scene)
    _cross_checks(scene)
    return scene


def _external_farfield(scene):
    """The scene's ``[farfield]`` gives nothing a far field in memory would make unused."""
    if scene["virgin_stress"]["kind"] != "farfield":
        raise SceneError(f"virgin_stress.kind: a far field given in memory needs kind = 'farfield', got "
                         f"{scene['virgin_stress']['kind']!r}")
    _refuse_given(scene, [f"farfield.{k}" for k in ("mesh", "tunnel", "points", "load", "dem_group", "weight",
                                                    "zone_outline")],
                  "the far field is given in memory (farfield=), its mesh, load and DEM group with it")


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
        _refuse_given(scene, ["farfield.load", "farfield.dem_group", "farfield.zone_outline"],
                      "applies to a far-field mesh, not to farfield.points")
    if scene["domain"]["polygon"] is not None:
        _refuse_given(scene, ["farfield.zone_outline"], "not used: the DEM zone is domain.polygon")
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
    mesh_domain = ff["mesh"] is not None or ff["tunnel"] is not None or scene["external_farfield"]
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

    from geometry import prepare_loops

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


def scene_names(message):
    """Name the scene's keys in a message of dem or fem (loops[k], mean_radius, cv)."""
    import re

    message = re.sub(r"loops\[(\d+)\]", lambda m: "domain.polygon" if m.group(1) == "0"
                     else f"domain.holes[{int(m.group(1)) - 1}]", message)
    message = re.sub(r"^mean_radius", "particles.mean_radius", message)
    return re.sub(r"^cv:", "particles.cv:", message)
