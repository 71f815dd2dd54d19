"""The installed state: a pre-stressed DEM zone that a later stage continues, exactly.

:class:`InstalledState` holds everything a continuation needs -- the
assembly (positions, radii, masses, pairs with their stored gaps, states and
shear springs, the constraints and their reactions), the contact law, the
damping, the time step, whether the last step's tangential increment is still
to come -- and the zone (its loops, which particles are held, the target per
particle) and the hand-over. ``state.npz`` (schema ``insitu.state/1``, arrays
readable with ``numpy.load``) is its file; :func:`load` reads it back with
every array checked (the file and the key named on error).

The static strategy's state is made continuable here: its shear springs are
the bonds' tangential displacements, the boundary and the particles the solve
held (rattlers, load-driven mechanisms) are constrained, and the bonds
outside the linear network are seated force-free where they are.
"""
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import dem

from . import handover as handover_files

SCHEMA = "insitu.state/1"
#: arrays of the assembly in state.npz (dem.Assembly's fields)
ASSEMBLY = ("x", "r", "mass", "inertia", "v", "omega", "theta", "kinematic", "v_prescribed", "rot_fixed", "f_ext",
            "t_ext", "gravity", "pi", "pj", "g0", "ut", "state", "force", "torque", "reaction", "reaction_moment")
#: what each array of state.npz holds (also written into state.json)
ARRAYS = {
    "x": "(n, 2) float [m]: particle centres, installed (current) configuration",
    "r": "(n,) float [m]: radii",
    "mass": "(n,) float [kg/m]: masses per metre of thickness", "inertia": "(n,) float [kg m]: polar inertia",
    "v": "(n, 2) float [m/s]: velocities (the last half step)", "omega": "(n,) float [rad/s]: angular velocities",
    "theta": "(n,) float [rad]: rotations since the stress-free packing",
    "kinematic": "(n,) bool: translation prescribed (held where v_prescribed is 0)",
    "v_prescribed": "(n, 2) float [m/s]", "rot_fixed": "(n,) bool: rotation held",
    "f_ext": "(n, 2) float [N/m]: external forces", "t_ext": "(n,) float [N m/m]: external torques",
    "gravity": "(2,) float [m/s^2]: body acceleration of every particle",
    "pi": "(p,) int: first particle of each pair (pi < pj, sorted by (pi, pj))", "pj": "(p,) int",
    "g0": "(p,) float [m]: stored gap of each pair (force-free at this gap)",
    "ut": "(p,) float [m]: shear spring of each pair along rot90 of the normal from pi to pj",
    "state": "(p,) int8: 0 contact, 1 bonded, 2 broken bond",
    "force": "(n, 2) float [N/m]: resultant force of the last step", "torque": "(n,) float [N m/m]",
    "reaction": "(n, 2) float [N/m]: force each constraint exerts on its particle",
    "reaction_moment": "(n,) float [N m/m]",
    "law": "(5,) float: kn, kt [Pa], friction, tensile_strength, shear_strength [N/m] (inf: unbreakable)",
    "damping": "(4,) float: alpha_t, alpha_r, xi_n, xi_t",
    "solver": "(3,) float: dt [s], moved (1: the last step's shear increment is still to come), time [s]",
    "loops": "(m, 2) float [m]: the zone's loops one after the other (outer first), split by loop_sizes",
    "loop_sizes": "(L,) int", "boundary": "(n,) bool: the particles held at the zone's boundary",
    "held": "(n,) bool: particles the installation held otherwise (rattlers, load-driven mechanisms)",
    "target": "(n, 3) float [Pa]: the target stress (sxx, syy, sxy) at each particle",
    "rve_radius": "() float [m]",
}


class StateError(ValueError):
    """A state file that cannot be read back (the message names the file and the key)."""


@dataclass
class InstalledState:
    """An installed DEM zone, ready to continue.

    Attributes
    ----------
    assembly : dem.Assembly
    law : dem.ContactLaw
    damping : dem.Damping
    dt : float
        Time step [s] (the scene's fraction of the stable limit).
    moved : bool
        The state is the end of an explicit run (the first step adds its last tangential increment).
    loops : list of (m, 2) ndarray
        The zone [m].
    boundary, held : (n,) bool
        Particles held at the boundary, and otherwise (rattlers, load-driven mechanisms).
    target : (n, 3) ndarray
        The target stress at each particle [Pa].
    rve_radius : float
        [m].
    handover : coupling.physics.handover.Handover or None
    name, strategy : str
    """

    assembly: object
    law: object
    damping: object
    dt: float
    moved: bool
    loops: list
    boundary: np.ndarray
    held: np.ndarray
    target: np.ndarray
    rve_radius: float
    handover: object = None
    name: str = ""
    strategy: str = ""

    def solver(self, copy=False, **kw):
        """A :class:`dem.ExplicitSolver` that continues the state (in equilibrium as installed).

        ``copy``: work on a copy of the assembly (the state stays as it is);
        keywords go to the solver (``dt``, ``skin``, ``allow_unstable`` ...).
        """
        a = self.assembly.copy() if copy else self.assembly
        kw.setdefault("dt", self.dt)
        kw.setdefault("moved", self.moved)
        return dem.ExplicitSolver(a, self.law, self.damping, **kw)


def of_installation(inst):
    """The :class:`InstalledState` of a :class:`coupling.physics.installation.Installation`."""
    result, zone, scene = inst.result, inst.zone, inst.plan.scene
    a, law, damping, held = result.assembly, result.law, result.damping, result.held
    if result.solver is not None:
        dt, moved = result.solver.dt, result.solver.moved
    else:
        from .dem_setup import explicit_solver

        dt, moved = explicit_solver(a.copy(), law, scene, damping).dt, False
    target = inst.plan.target.stress_at(a.x)
    return InstalledState(a, law, damping, float(dt), bool(moved), [np.asarray(lp, float) for lp in zone.loops],
                          zone.boundary.copy(), held, target, float(result.r_rve), inst.handover, scene["name"],
                          inst.plan.strategy)


# ------------------------------------------------------------------ files
def write(state, folder):
    """Write ``state.npz`` and ``state.json`` into ``folder`` (each under a temporary name first)."""
    folder = Path(folder)
    a, law, d = state.assembly, state.law, state.damping
    arrays = {k: getattr(a, k) for k in ASSEMBLY}
    arrays.update(law=np.array([law.kn, law.kt, law.friction, law.tensile_strength, law.shear_strength]),
                  damping=np.array([d.alpha_t, d.alpha_r, d.xi_n, d.xi_t]),
                  solver=np.array([state.dt, float(state.moved), a.time]),
                  loops=np.vstack(state.loops), loop_sizes=np.array([len(lp) for lp in state.loops], np.int64),
                  boundary=state.boundary, held=state.held, target=state.target,
                  rve_radius=np.array(state.rve_radius))
    tmp = folder / "state.npz.part"
    with open(tmp, "wb") as fh:
        np.savez(fh, schema=np.array(SCHEMA), **arrays)
    os.replace(tmp, folder / "state.npz")
    meta = {"schema": SCHEMA, "name": state.name, "strategy": state.strategy, "n_particles": int(a.n),
            "n_pairs": int(a.n_pairs), "units": {"length": "m", "force": "N per metre of thickness", "time": "s"},
            "arrays": ARRAYS}
    tmp = folder / "state.json.part"
    tmp.write_text(json.dumps(meta, indent=1) + "\n")
    os.replace(tmp, folder / "state.json")


def load(folder):
    """Read and validate the installed state in ``folder`` (``state.npz``, and the hand-over if there).

    Raises
    ------
    StateError
        Naming the file and the key: a missing or unreadable file, another
        schema, a missing array, a wrong shape or type, a non-finite value.
    """
    import zipfile

    folder = Path(folder)
    path = folder / "state.npz"
    if not path.is_file():
        raise StateError(f"{path}: no such file (expected the state of an insitu run)")
    try:
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            missing = [k for k in ("schema", *ARRAYS) if k not in files]
            if missing:
                raise StateError(f"{path}: {missing[0]}: missing array")
            arr = {k: z[k] for k in ("schema", *ARRAYS)}
    except StateError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise StateError(f"{path}: not a readable state file ({type(e).__name__}: {e})") from None
    if str(arr["schema"]) != SCHEMA:
        raise StateError(f"{path}: schema: expected {SCHEMA!r}, got {str(arr['schema'])!r}")
    state = _from_arrays(arr, path)
    meta_path = folder / "state.json"
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
            state.name, state.strategy = str(meta.get("name", "")), str(meta.get("strategy", ""))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise StateError(f"{meta_path}: not valid JSON ({e})") from None
    if (folder / "handover.npz").is_file():
        try:
            state.handover = handover_files.load(folder)
        except ValueError as e:
            raise StateError(str(e)) from None
    return state


def _from_arrays(arr, path):
    n = len(np.atleast_1d(arr["r"]))
    p = len(np.atleast_1d(arr["pi"]))
    shapes = {"law": (5,), "damping": (4,), "solver": (3,), "boundary": (n,), "held": (n,), "target": (n, 3),
              "rve_radius": (), "loop_sizes": (len(np.atleast_1d(arr["loop_sizes"])),)}
    for key, shape in shapes.items():
        if arr[key].shape != shape:
            raise StateError(f"{path}: {key}: expected shape {shape}, got {arr[key].shape}")
    for key in ("law", "damping", "solver", "target", "rve_radius", "loops"):
        if arr[key].dtype.kind not in "fiu":
            raise StateError(f"{path}: {key}: expected numbers, got {arr[key].dtype}")
    for key in ("damping", "solver", "target", "rve_radius", "loops"):
        if not np.all(np.isfinite(arr[key])):
            raise StateError(f"{path}: {key}: a non-finite value")
    sizes = arr["loop_sizes"]
    if sizes.dtype.kind not in "iu" or sizes.min(initial=3) < 3 or sizes.sum() != len(arr["loops"]):
        raise StateError(f"{path}: loop_sizes: expected loops of at least 3 vertices summing to the rows of loops")
    fields = {}
    for key in ASSEMBLY:
        fields[key] = arr[key]
    try:
        bools = {k: fields[k].astype(bool) for k in ("kinematic", "rot_fixed")}
        a = dem.Assembly(**{**fields, **bools, "pi": fields["pi"].astype(np.int64),
                            "pj": fields["pj"].astype(np.int64), "state": fields["state"].astype(np.int8),
                            "time": float(arr["solver"][2])})
        a.validate()
        law = dem.ContactLaw(*(float(v) for v in arr["law"]))
        damping = dem.Damping(*(float(v) for v in arr["damping"]))
    except (ValueError, TypeError) as e:
        raise StateError(f"{path}: {e}") from None
    if p and not np.all(np.isin(a.state, (dem.CONTACT, dem.BONDED, dem.BROKEN))):
        raise StateError(f"{path}: state: expected 0, 1 or 2 for each pair")
    dt = float(arr["solver"][0])
    if not dt > 0:
        raise StateError(f"{path}: solver: the time step must be positive, got {dt!r}")
    loops = np.split(arr["loops"].astype(float), np.cumsum(sizes)[:-1])
    return InstalledState(a, law, damping, dt, bool(arr["solver"][1]), loops, arr["boundary"].astype(bool),
                          arr["held"].astype(bool), arr["target"].astype(float), float(arr["rve_radius"]))
