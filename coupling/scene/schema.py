"""The scene's keys: what each holds, its check, its default, its unit and its meaning.

:data:`SCHEMA` is the one table; :func:`coupling.scene.load.load_scene`
validates a scene against it and :func:`reference` writes the key
reference (docs/scene.md) from it, so the two cannot drift apart.
"""
import math

import numpy as np


class SceneError(ValueError):
    """Bad scene input; the message names the key or file and what was expected."""


REQUIRED = object()   # marker: no default
OPTIONAL = None       # marker: may be absent (stays None)


def _number(lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, allow_inf=False, unit=""):
    unit = f" {unit}" if unit else ""

    def check(key, v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SceneError(f"{key}: expected a number, got {show(v)}")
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
            raise SceneError(f"{key}: expected a whole number, got {show(v)}")
        if v < lo:
            raise SceneError(f"{key}: expected a whole number >= {lo}, got {v}")
        return v
    return check


def _boolean(key, v):
    if not isinstance(v, bool):
        raise SceneError(f"{key}: expected true or false, got {show(v)}")
    return v


def _choice(*options):
    def check(key, v):
        if v not in options:
            raise SceneError(f"{key}: expected one of {', '.join(map(repr, options))}, got {show(v)}")
        return v
    return check


def string(key, v):
    if not isinstance(v, str) or not v.strip():
        raise SceneError(f"{key}: expected a non-empty string, got {show(v)}")
    return v


def _point(key, v):
    if isinstance(v, np.ndarray):             # a scene validated before
        v = v.tolist()
    if not isinstance(v, list) or len(v) != 2:
        raise SceneError(f"{key}: expected a point [x, y] in metres, got {show(v)}")
    return [_coordinate(f"{key}[{i}]", c) for i, c in enumerate(v)]


def _polygon(key, v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, list) or len(v) < 3:
        raise SceneError(f"{key}: expected a list of at least 3 points [[x, y], ...] in metres, "
                         f"got {show(v)}")
    return np.array([_point(f"{key}[{i}]", p) for i, p in enumerate(v)])


def _polygons(key, v):
    if not isinstance(v, list):
        raise SceneError(f"{key}: expected a list of polygons [[[x, y], ...], ...], got {show(v)}")
    return [_polygon(f"{key}[{i}]", p) for i, p in enumerate(v)]


def _weight(key, v):
    if v == "auto" or isinstance(v, bool):
        return v
    raise SceneError(f"{key}: expected \"auto\", true or false, got {show(v)}")


def _outline(key, v):
    if isinstance(v, str) and v == "tunnel":
        return v
    if isinstance(v, str):
        raise SceneError(f"{key}: expected \"tunnel\" (the [farfield.tunnel] opening) or a polygon "
                         f"[[x, y], ...] in metres, got {show(v)}")
    return _polygon(key, v)


#: most stages an excavation takes (each is a relaxation of its own)
MAX_STAGES = 100
#: most steps a stage may take (a typo of a few zeros more would run for days)
MAX_STEPS = 10**9


def _stages(key, v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, list) or not 1 <= len(v) <= MAX_STAGES:
        raise SceneError(f"{key}: expected a list of 1 to {MAX_STAGES} support fractions λ in [0, 1], "
                         f"got {show(v)}")
    out = [_number(0.0, 1.0)(f"{key}[{i}]", x) for i, x in enumerate(v)]
    rising = [i for i in range(1, len(out)) if out[i] > out[i - 1]]
    if rising:
        i = rising[0]
        raise SceneError(f"{key}[{i}]: the support fraction may only fall from stage to stage (the opening is "
                         f"unloaded), got {out[i - 1]:g} then {out[i]:g}")
    return out


def _steps(key, v):
    v = _integer(1)(key, v)
    if v > MAX_STEPS:
        raise SceneError(f"{key}: expected at most {MAX_STEPS:g} steps per stage, got {v}")
    return v


def show(v):
    text = repr(v)
    return text if len(text) < 60 else text[:57] + "..."


#: section -> key -> (check, default, unit, meaning): the one table of the scene's keys (docs/scene.md
#: is made from it)
SCHEMA = {
    "material": {
        "E": (_number(1e3, 1e13, unit="Pa"), REQUIRED,
            'Pa', "Young's modulus of the rock mass (plane strain)"),
        "nu": (_number(-1.0, 0.5, lo_open=True, hi_open=True), REQUIRED,
            '-', "Poisson's ratio of the rock mass; bonded discs reach about [0.0013, 0.2511] (`insitu "
             'relations`), a target outside is refused'),
        "density": (_number(1.0, 1e5, unit="kg/m3"), REQUIRED,
            'kg/m³', 'bulk density of the rock mass; the particles get ρ/(1 − porosity), so that the zone '
             'weighs what the rock weighs'),
    },
    "virgin_stress": {
        "kind": (_choice("uniform", "geostatic", "farfield"), REQUIRED,
            '-', '`uniform` (the tensor below), `geostatic` (from depth, K0 and a tectonic stress) or '
             '`farfield` (the `[farfield]` model: an FE solve, an assigned field on a mesh, or stress '
             'points)'),
        "sxx": (_stress, 0.0,
            'Pa', "uniform: horizontal stress (tension positive); also the far field's `load = 'uniform'`"),
        "syy": (_stress, 0.0,
            'Pa', 'uniform: vertical stress'),
        "sxy": (_stress, 0.0,
            'Pa', 'uniform: shear stress'),
        "surface_y": (_coordinate, 0.0,
            'm', "geostatic: the ground surface's y; syy = −ρ g (surface_y − y)"),
        "K0": (_number(0.0, 100.0), 0.5,
            '-', 'geostatic: lateral stress ratio, sxx = K0 syy + sxx_tectonic'),
        "sxx_tectonic": (_stress, 0.0,
            'Pa', 'geostatic: horizontal stress added to K0 syy'),
    },
    "domain": {
        "polygon": (_polygon, OPTIONAL,
            'm', "the DEM zone's outer loop [[x, y], ...] in the current (stressed) configuration; or "
             "leave it out and take the far-field mesh's `dem_group`"),
        "holes": (_polygons, [],
            'm', 'inner loops of `polygon` (openings), [[[x, y], ...], ...]'),
        "fixed_point": (_point, [0.0, 0.0],
            'm', 'x0 of the inverse displacement, u(x0) = 0 (may lie outside the zone)'),
    },
    "farfield": {
        "mesh": (string, OPTIONAL,
            'file', 'a gmsh `.msh` (2D, named physical groups); relative to the scene file'),
        "tunnel": (None, OPTIONAL,                # a sub-table, validated by fem.tunnel_mesh
            'table', "the built-in tunnel model instead of `mesh`: the table `[farfield.tunnel]` of the keys "
             "below"),
        "dem_group": (string, "dem",
            '-', "the mesh's physical surface that is the DEM zone"),
        "zone_outline": (_choice("mesh", "curve"), "mesh",
            '-', '`mesh`: the DEM zone is the polygon of its FE corner nodes, as the finite elements see it; '
             '`curve`: a second-order mesh\'s curved edges are followed (the mid-side nodes off their edge), '
             'while the finite elements keep straight edges -- the zone and the FE mesh then differ by the '
             'sagitta (docs/farfield.md)'),
        "load": (_choice("gravity", "geostatic", "uniform"), "gravity",
            '-', '`gravity` (FE solve under self-weight: needs line groups `left`, `right` rollers and '
             '`bottom` fixed), `geostatic` or `uniform` (assigned from `[virgin_stress]`); with `kind '
             '= "uniform"` or `"geostatic"` it follows the kind'),
        "points": (string, OPTIONAL,
            'file', 'stress points from another code (CSV or NPZ, docs/formats.md) instead of a mesh'),
        "weight": (_weight, "auto",
            '-', 'stress points: whether the particles carry their weight; `"auto"` decides from the '
             "points' gradient (equilibrium with ρg or without), `true` / `false` force it"),
    },
    "particles": {
        "mean_radius": (_number(1e-6, 1e3, unit="m"), REQUIRED,
            'm', 'mean particle radius'),
        "cv": (_number(0.0, 0.6), 0.25,
            '-', "coefficient of variation of the radii (log-normal, truncated; 0.25 is the paper's)"),
        "seed": (_integer(0), 1,
            '-', 'random seed: the same seed gives the same packing and the same numbers'),
    },
    "contact": {
        "kn": (_number(0.0, 1e16, lo_open=True, unit="Pa"), OPTIONAL,
            'Pa', 'normal contact stiffness (N/m per metre of thickness); omitted: calibrated from '
             '`[material]`'),
        "kt_kn": (_number(0.0, 10.0), OPTIONAL,
            '-', 'tangential to normal stiffness ratio; omitted: calibrated'),
        "tolerance": (_number(0.0, 1.0), 0.2,
            '-', 'bond tolerance δ as a fraction of r_min: pairs with a gap ≤ δ are bonded'),
        "tensile_strength": (_number(0.0, allow_inf=True), math.inf,
            'N/m', 'bond strength in tension (per metre of thickness); inf: unbreakable'),
        "shear_strength": (_number(0.0, allow_inf=True), math.inf,
            'N/m', 'bond strength in shear; inf: unbreakable'),
        "friction": (_number(0.0, 10.0), 0.5,
            '-', 'Coulomb coefficient of broken bonds and new contacts'),
    },
    "damping": {
        "alpha": (_number(0.0, 1.0, hi_open=True), 0.4,
            '-', 'non-viscous (local) damping, translational and rotational, in [0, 1)'),
        "xi": (_number(0.0, 10.0), 0.8,
            '-', 'contact damping as a fraction of critical'),
    },
    "install": {
        "strategy": (_choice("A", "B", "static", "auto"), "A",
            '-', '`A` (all particles loaded), `B` (boundary only), `static` (one linear solve) or `auto` '
             '(static with unbreakable bonds, else A)'),
        "loading_time": (_number(0.0, 1e3, lo_open=True, unit="s"), 1e-3,
            's', 'duration of the kinematic loading (A, B)'),
        "relax_time": (_number(0.0, 1e3, unit="s"), 9e-3,
            's', 'relaxation time; it goes on until quasi-static, up to 10 × this'),
        "rve_factor": (_number(0.5, 50.0), 4.0,
            '-', 'RVE radius r_RVE = rve_factor × r_max'),
        "accuracy": (_number(0.0, 1.0, lo_open=True), 0.005,
            '-', 'bound on `relative_error.norm` of the averaged means; missed: exit 3'),
        "calibrate": (_boolean, True,
            '-', 'tune (kn, kt/kn) until within `accuracy`'),
        "dt_safety": (_number(0.0, 100.0, lo_open=True), 0.5,
            '-', 'time step as a fraction of the stable limit; above 1 refused ...'),
        "allow_unstable": (_boolean, False,
            '-', '... unless this is true (stability studies)'),
    },
    "excavation": {
        "outline": (_outline, "tunnel",
            'm', '`insitu excavate`: the opening, `"tunnel"` (the `[farfield.tunnel]` outline, with `core = "dem"`) '
             'or a polygon [[x, y], ...] inside the DEM zone; its core is the particles whose centres lie in it'),
        "stages": (_stages, [0.75, 0.5, 0.25, 0.0],
            '-', 'support fractions λ kept on the opening, one stage each, falling (β / convergence-confinement '
             'method): 1 = the virgin traction, 0 = fully excavated'),
        "boundary": (_choice("farfield", "fixed"), "farfield",
            '-', '`farfield`: the zone coupled to the elastic far field through the hand-over (needs a far-field '
             'mesh locating the zone); `fixed`: its boundary particles held where they were installed'),
        "method": (_choice("auto", "static", "explicit"), "auto",
            '-', 'how each stage reaches equilibrium: `explicit` in time steps (bonds may break), `static` by '
             'Newton steps on the factorised network (elastic: bonds cannot break; a bond loaded beyond the '
             'strengths is reported, exit 3), `auto` static unless its elastic state overloads a bond'),
        "until_ratio": (_number(0.0, 1.0, lo_open=True, hi_open=True), 1e-4,
            '-', 'quasi-static criterion of each stage (unbalanced-force ratio)'),
        "max_steps": (_steps, 200000,
            '-', 'steps per stage at most; a stage that does not reach `until_ratio` in them: exit 3'),
    },
    "output": {
        "vtk": (_boolean, True,
            '-', 'write the VTK files for ParaView'),
        "lammps": (_boolean, False,
            '-', 'also write a LAMMPS export of the run (`<out>/lammps`)'),
    },
}

REQUIRED_SECTIONS = ("material", "virgin_stress", "particles")


#: the top-level key ``name``
NAME_MEANING = "the scene's name; names the default output folder `out/<name>` (default: the file's stem)"


def _default(v):
    """A default as it would be written in TOML."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:g}"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_default(x) for x in v) + "]"
    return str(v)


def reference():
    """The scene-key reference (Markdown) of :data:`SCHEMA`."""
    lines = ["# Scene keys", "",
             "Generated from the schema (`coupling.scene.schema.reference()`; the tunnel's keys from",
             "`fem.tunnel_mesh`); a test keeps this page equal to it.",
             "A scene is a TOML file; unknown keys, wrong types and out-of-range values are refused before any",
             "work (exit 2, the key named). Required sections: " + ", ".join(f"`[{s}]`" for s in REQUIRED_SECTIONS)
             + "; and a domain: `[domain] polygon` or a far-field mesh with a DEM group.", "",
             "| key | default | unit | meaning |", "|---|---|---|---|",
             f"| `name` | the file's stem | - | {NAME_MEANING} |"]
    for section, keys in SCHEMA.items():
        for key, (_, default, unit, meaning) in keys.items():
            shown = "required" if default is REQUIRED else _default(default)
            lines.append(f"| `{section}.{key}` | {shown} | {unit} | {meaning} |")
            if (section, key) == ("farfield", "tunnel"):
                lines += [f"| `farfield.tunnel.{k}` | {d} | {u} | {m} |" for k, d, u, m in tunnel_keys()]
    return "\n".join(lines) + "\n"


def tunnel_keys():
    """(key, default, unit, meaning) of ``[farfield.tunnel]``: the parameters of :func:`fem.tunnel_mesh`."""
    import inspect
    import re

    from fem import tunnel_mesh

    doc = inspect.getdoc(tunnel_mesh)
    block = doc.split("Parameters\n----------\n", 1)[1].split("\n\nReturns", 1)[0]
    meaning = {}
    for head, body in re.findall(r"^(\w[\w, ]*) : [^\n]*\n((?:    [^\n]*\n?)*)", block, flags=re.M):
        text = " ".join(ln.strip() for ln in body.splitlines()).replace("``", "`")
        for name in head.split(","):
            meaning[name.strip()] = text
    out = []
    for name, par in inspect.signature(tunnel_mesh).parameters.items():
        if name == "path":
            continue
        text = meaning[name]
        unit = "m" if "[m]" in text else "-"
        out.append((name, _default(par.default), unit, text.replace(" [m]", "")))
    return out


