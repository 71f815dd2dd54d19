"""The virgin stress the DEM zone must carry, and where that zone is, from a scene.

``virgin_stress.kind``:

* ``uniform``: the tensor ``(sxx, syy, sxy)``; no body force;
* ``geostatic``: ``syy = -density g (surface_y - y)``, ``sxx = K0 syy +
  sxx_tectonic``, ``sxy = 0``; the particles carry their weight;
* ``farfield``: the stress of the ``[farfield]`` model — a mesh (``mesh`` or
  the built-in ``[farfield.tunnel]``) under ``load`` (``gravity`` or
  ``geostatic``: with weight; ``uniform``: without), or ``points`` from
  another code (no body force: such fields are taken as in equilibrium
  without it).

The DEM zone is ``[domain].polygon``/``holes`` when given, else the mesh's
``dem_group``.
"""
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem import FarField, PointStress, tunnel_mesh
from fem.farfield import G

from ..scene.load import closest, shown
from ..scene.schema import MAX_LENGTH, MAX_STRESS, MIN_STRESS, SceneError


@dataclass
class Target:
    """A target stress field.

    Attributes
    ----------
    kind : str
        ``uniform``, ``geostatic`` or ``farfield``.
    stress_at : callable
        ``(m, 2) points [m] -> (m, 3)`` ``(sxx, syy, sxy)`` [Pa].
    constant : (3,) float or None
        The tensor when the field is uniform (the inverse displacement is
        then exact and affine).
    gravity : bool
        The field has the gradient of self-weight: the particles must carry
        their weight.
    farfield : fem.FarField or None
        The continuum model, where there is one (for the hand-over).
    description : str
        One line for the summary.
    """

    kind: str
    stress_at: object
    constant: np.ndarray = None
    gravity: bool = False
    farfield: object = None
    description: str = ""
    loops: list = field(default_factory=list)


def build_target(scene, farfield=None):
    """:class:`Target` and the DEM zone's loops (current configuration) of a validated scene.

    ``farfield``: a :class:`fem.FarField` given in memory, in place of the scene's ``[farfield]``.

    Raises
    ------
    SceneError
        Naming the key (a bad ``[farfield.tunnel]`` key, a mesh without the
        needed groups, a polygon outside the far-field mesh ...).
    """
    m, vs, ff_s, dom = scene["material"], scene["virgin_stress"], scene["farfield"], scene["domain"]
    if farfield is None and scene.get("external_farfield"):
        raise SceneError("farfield: this scene's far field was given in memory; pass it again (farfield=...)")
    if farfield is None:
        farfield = _farfield(scene) if (ff_s["mesh"] is not None or ff_s["tunnel"] is not None) else None
    if dom["polygon"] is not None:
        loops = [np.asarray(dom["polygon"], float)] + [np.asarray(h, float) for h in dom["holes"]]
        if farfield is not None:
            try:
                farfield.check_inside(loops[0], "domain.polygon")
            except ValueError as e:
                raise SceneError(str(e)) from None
    else:
        loops = farfield.dem_outline() if ff_s["zone_outline"] == "curve" else farfield.dem_boundary()
    kind = vs["kind"]
    if kind == "uniform":
        s = np.array([vs["sxx"], vs["syy"], vs["sxy"]], float)
        t = Target("uniform", lambda x, s=s: np.tile(s, (len(np.atleast_2d(x)), 1)), s, False, farfield,
                   f"uniform sxx {s[0]:.4g}, syy {s[1]:.4g}, sxy {s[2]:.4g} Pa")
    elif kind == "geostatic":
        rho, ys, k0, tec = m["density"], vs["surface_y"], vs["K0"], vs["sxx_tectonic"]

        def geostatic(x):
            x = np.atleast_2d(np.asarray(x, float))
            syy = -rho * G * (ys - x[:, 1])
            return np.column_stack([k0 * syy + tec, syy, np.zeros(len(x))])
        t = Target("geostatic", geostatic, None, True, farfield,
                   f"geostatic, surface y = {ys:g} m, K0 = {k0:g}, sxx_tectonic = {tec:g} Pa")
    elif ff_s["points"] is not None and farfield is None:
        t = _points_target(scene, loops)
    else:
        t = Target("farfield", farfield.stress_at, farfield.uniform if farfield.load == "uniform" else None,
                   farfield.load != "uniform", farfield,
                   f"far field ({farfield.load}) of "
                   + (farfield.mesh.source if ff_s["tunnel"] is None else "the built-in tunnel scene "
                      + ", ".join(f"{k} {v}" for k, v in ff_s["tunnel"].items())))
    t.loops = loops
    _check_covered(t, loops)
    return t


def _points_target(scene, loops):
    """The virgin stress of a stress-points file, weighed as ``farfield.weight`` says (auto: by its gradient)."""
    ff_s = scene["farfield"]
    try:
        ps = PointStress.from_file(ff_s["points"])
    except ValueError as e:
        raise SceneError(f"farfield.points: {e}") from None
    for what, values, bound, unit in (("coordinate", ps.xy, MAX_LENGTH, "m"), ("stress", ps.stress, MAX_STRESS, "Pa")):
        big = np.abs(values).max(axis=1) > bound
        if big.any():
            k = int(np.argmax(big))
            raise SceneError(f"farfield.points: {ps.source}: point {k + 1} has a {what} of "
                             f"{np.abs(values[k]).max():.3g} {unit}, beyond {bound:g} {unit} (a unit slip?)")
    weight, why = points_weight(ps, loops, scene["material"]["density"], ff_s["weight"])
    return Target("farfield", ps.stress_at, None, weight, None, f"stress points from {ps.source} ({why})")


def points_weight(ps, loops, density, setting="auto"):
    """Whether the particles carry their weight under a stress-points field, and why (one phrase).

    ``auto`` fits a linear field to the points in the zone's bounding box
    and takes the hypothesis its divergence fits better: in equilibrium with
    the weight, ``d sxy/dx + d syy/dy = density g``, or without, ``= 0``
    (a BEM's uniform initial stress, say).
    """
    if setting is not True and setting is not False and setting != "auto":
        raise SceneError(f"farfield.weight: expected \"auto\", true or false, got {setting!r}")
    rho_g = density * G
    lo, hi = np.vstack(loops).min(axis=0), np.vstack(loops).max(axis=0)
    pad = 0.25 * (hi - lo)
    near = np.all((ps.xy >= lo - pad) & (ps.xy <= hi + pad), axis=1)
    xy, st = (ps.xy[near], ps.stress[near]) if near.sum() >= 3 else (ps.xy, ps.stress)
    design = np.column_stack([np.ones(len(xy)), xy - xy.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(design, st, rcond=None)          # rows: const, d/dx, d/dy; columns sxx, syy, sxy
    div_x = coef[1, 0] + coef[2, 2]
    div_y = coef[1, 2] + coef[2, 1]
    fitted = f"div sigma fitted ({div_x:.4g}, {div_y:.4g}) Pa/m, density g = {rho_g:.4g} Pa/m"
    if setting == "auto":
        weight = np.hypot(div_x, div_y - rho_g) < np.hypot(div_x, div_y)
        return bool(weight), (f"particles weighed: {fitted}" if weight else
                              f"particles not weighed: {fitted}, the field balances without weight")
    return bool(setting), f"particles {'weighed' if setting else 'not weighed'} (farfield.weight); {fitted}"


def _farfield(scene):
    m, vs, ff_s = scene["material"], scene["virgin_stress"], scene["farfield"]
    kw = {"dem_group": ff_s["dem_group"]}
    if ff_s["load"] == "geostatic":
        kw.update(surface_y=vs["surface_y"], K0=vs["K0"], sxx_tectonic=vs["sxx_tectonic"])
    elif ff_s["load"] == "uniform":
        kw["stress"] = (vs["sxx"], vs["syy"], vs["sxy"])
    try:
        if ff_s["mesh"] is not None:
            return FarField.from_msh(ff_s["mesh"], m["E"], m["nu"], m["density"], ff_s["load"], **kw)
        with tempfile.TemporaryDirectory() as d:
            path = _tunnel(ff_s["tunnel"], Path(d) / "tunnel.msh")
            return FarField.from_msh(path, m["E"], m["nu"], m["density"], ff_s["load"], **kw)
    except SceneError:
        raise
    except ValueError as e:
        raise SceneError(f"farfield: {e}") from None


def _tunnel(table, path):
    if not isinstance(table, dict):
        raise SceneError("farfield.tunnel: expected a table of tunnel_mesh parameters (README)")
    import inspect
    allowed = [p for p in inspect.signature(tunnel_mesh).parameters if p != "path"]
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise SceneError(f"farfield.tunnel.{shown(unknown[0])}: unknown key{closest(unknown[0], allowed)} "
                         f"(expected one of {', '.join(allowed)})")
    try:
        return tunnel_mesh(path, **table)
    except (ValueError, TypeError) as e:
        raise SceneError(f"farfield.tunnel: {e}") from None


def _check_covered(target, loops):
    """The target must be defined over the whole zone: sample the loops' vertices."""
    try:
        s = target.stress_at(np.vstack(loops))
    except ValueError as e:
        raise SceneError(f"virgin_stress: the target is not defined over the whole DEM zone: {e}") from None
    if not np.all(np.isfinite(s)):
        raise SceneError("virgin_stress: the target stress is not finite on the DEM zone")
    norm = np.sqrt(s[:, 0] ** 2 + s[:, 1] ** 2 + 2 * s[:, 2] ** 2)
    if norm.max() < MIN_STRESS:
        raise SceneError(f"virgin_stress: the target stress on the DEM zone is at most {norm.max():.3g} Pa; "
                         f"a virgin stress of at least {MIN_STRESS:g} Pa is needed (no stress, no installation)")
