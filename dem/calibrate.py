"""Micro-parameter relations of the project's packings: (kn, kt/kn) from (E, nu).

The effective plane-strain constants of a bonded assembly come from its
averaged stress under imposed homogeneous strains: with the 2D
bulk modulus K2 = lambda + mu and the shear modulus mu,

    nu = (K2 - mu) / (2 K2),      E = 2 mu (1 + nu),

the 3D constants of plane strain (the E, nu of the far-field model and of the
inverse displacement). At a fixed kt/kn every stress is proportional to kn,
so E/kn and nu depend on kt/kn (and the packing) alone.

How a packing is measured (:func:`measure_moduli`): it is bonded (tolerance
``tolerance_fraction * r_min``); the particles whose centres lie within
``boundary_width`` (default one largest diameter, 2 r_max) of the box around
the discs get the affine displacement ``u = eps (x - centre)`` of four strain
cases (isotropic, pure shear, simple shear, uniaxial), rotations free; all
others are free (translation and rotation). One factorisation of the linear
network (:class:`dem.static.StaticSystem`) serves the four cases. The
averaged stress is that of a rectangular window ``margin`` inside the box
(default 5 r_max, so 3 r_max clear of the prescribed layer):

    sigma_bar = (1/|W|) sum_p sigma_p |disc_p ∩ W|,

Eq. 28 of the reference with the window as RVE: voids count in |W|, so E/kn
includes the packing's porosity (it is the modulus that RVE-averaged stresses
show). K2 and mu are the least-squares fit of ``sigma = K2 tr(eps) I +
2 mu dev(eps)`` to the twelve stress components.

The table of these relations for the packings of :func:`dem.packing.pack`
ships as ``dem/data/micro_relations.json``; :func:`regenerate` recomputes it,
:func:`first_guess` inverts it and :func:`coupling.report.plots.relations` draws it (the
reference paper's Fig. 9).
"""
import datetime
import json
import math
import os
import platform
import time
from importlib import metadata, resources

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import brentq

from . import stress
from .assembly import Assembly
from .neighbours import bond
from geometry import polygon_area

from .geometry import circle_polygon_area
from .law import ContactLaw
from .packing import pack
from .static import StaticSystem, static_pair_forces

__all__ = ["STRAIN_CASES", "TABLE_KT_KN", "TABLE_SEEDS", "lattice_moduli", "plane_strain_constants",
           "square_packing", "measure_moduli", "relations", "regenerate", "load_table",
           "reachable_nu", "first_guess", "table_arrays"]

#: imposed strains [eps_xx, eps_yy, eps_xy] per unit strain magnitude
STRAIN_CASES = {
    "isotropic": (1.0, 1.0, 0.0),
    "pure_shear": (1.0, -1.0, 0.0),
    "simple_shear": (0.0, 0.0, 1.0),
    "uniaxial": (1.0, 0.0, 0.0),
}
#: kt/kn of the shipped table: finer where nu changes fastest
TABLE_KT_KN = tuple(np.round(np.concatenate([np.arange(0.0, 0.1, 0.025),
                                             np.arange(0.1, 1.0 + 1e-9, 0.05)]), 4).tolist())
#: seeds of the shipped table
TABLE_SEEDS = (1, 2, 3, 4, 5, 6, 7, 8)
#: mean radius of the table's packings [m] (the paper's square: 40.6 mm); E/kn does not depend on it
TABLE_MEAN_RADIUS = 0.0406
SCHEMA = "insitu.micro_relations/1"
DATA_FILE = "micro_relations.json"


# ----------------------------------------------------------- closed forms
def plane_strain_constants(K2, mu):
    """Plane-strain E and nu (3D constants) from the 2D bulk and shear moduli.

    Parameters
    ----------
    K2, mu : float
        2D bulk modulus ``lambda + mu`` and shear modulus [Pa, or per kn].

    Returns
    -------
    dict
        ``E``, ``nu`` (plane strain: ``nu = (K2 - mu)/(2 K2)``,
        ``E = 2 mu (1 + nu)``) and the 2D (plane-stress-like) pair ``E2d =
        4 K2 mu/(K2 + mu)``, ``nu2d = (K2 - mu)/(K2 + mu)``; they relate by
        ``nu = nu2d/(1 + nu2d)``, ``E = E2d (1 - nu^2)``.
    """
    nu = (K2 - mu) / (2.0 * K2)
    return {"E": 2.0 * mu * (1.0 + nu), "nu": nu,
            "E2d": 4.0 * K2 * mu / (K2 + mu), "nu2d": (K2 - mu) / (K2 + mu)}


def lattice_moduli(kt_kn):
    """Closed-form constants of a regular hexagonal lattice of equal bonded discs, per kn.

    The lattice stress over the cell area (voids included) under a
    homogeneous strain, with all discs moving affinely and not rotating
    (an equilibrium: the six bonds of a disc cancel in force and torque),
    gives ``lambda = sqrt(3)/4 (kn - kt)``, ``mu = sqrt(3)/4 (kn + kt)``:

        K2/kn = sqrt(3)/2,     mu/kn = sqrt(3)/4 (1 + k),      k = kt/kn,
        nu    = (1 - k)/4,     E/kn  = sqrt(3)/8 (1 + k)(5 - k),
        nu2d  = (1 - k)/(3 + k),   E2d/kn = 2 sqrt(3) (1 + k)/(3 + k).

    Parameters
    ----------
    kt_kn : float or array_like
        Stiffness ratio kt/kn.

    Returns
    -------
    dict
        ``K2_over_kn``, ``mu_over_kn``, ``E_over_kn``, ``nu``,
        ``E2d_over_kn``, ``nu2d``.
    """
    k = np.asarray(kt_kn, dtype=float)
    K2 = np.sqrt(3.0) / 2.0 * np.ones_like(k)
    mu = np.sqrt(3.0) / 4.0 * (1.0 + k)
    c = plane_strain_constants(K2, mu)
    return {"K2_over_kn": K2, "mu_over_kn": mu, "E_over_kn": c["E"], "nu": c["nu"],
            "E2d_over_kn": c["E2d"], "nu2d": c["nu2d"]}


# --------------------------------------------------------------- packings
def _box(x, r):
    lo = (x - r[:, None]).min(axis=0)
    hi = (x + r[:, None]).max(axis=0)
    return lo, hi


def _rectangle(lo, hi):
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def square_packing(n_discs, cv=0.25, seed=0, mean_radius=TABLE_MEAN_RADIUS):
    """A dense packing of a square sized to hold about ``n_discs`` discs.

    Parameters
    ----------
    n_discs : int
        Wanted number of discs (the packing gets within a few per cent).
    cv : float
        Coefficient of variation of the radii.
    seed : int
        Random seed of :func:`dem.packing.pack` (bit-identical output per seed).
    mean_radius : float
        Mean radius [m].

    Returns
    -------
    x : (n, 2) ndarray
        Centres [m].
    r : (n,) ndarray
        Radii [m].
    loops : list of one (4, 2) ndarray
        The square [m].
    """
    if not n_discs >= 20:
        raise ValueError(f"n_discs: need at least 20 discs, got {n_discs!r}")
    side = math.sqrt(n_discs * math.pi * mean_radius**2 * (1.0 + cv**2) / (1.0 - 0.09))
    square = _rectangle((0.0, 0.0), (side, side))
    x, r = pack([square], mean_radius, cv, seed=seed)
    return x, r, [square]


# -------------------------------------------------------------- measuring
def _window_weights(x, r, window):
    """|disc_p ∩ W| [m^2] and |W| [m^2]."""
    w = np.asarray(window, dtype=float)
    return circle_polygon_area(x, r, w), abs(polygon_area(w))


def _strain(case, magnitude):
    exx, eyy, exy = (magnitude * c for c in STRAIN_CASES[case])
    return np.array([[exx, exy], [exy, eyy]])


def _fit(stresses, magnitude):
    """Least squares K2, mu of ``sigma = K2 tr(eps) I + 2 mu dev(eps)``; relative residual."""
    rows, rhs = [], []
    for case, s in stresses.items():
        eps = _strain(case, magnitude)
        tr = np.trace(eps)
        dev = eps - 0.5 * tr * np.eye(2)
        for (i, j), value in zip(((0, 0), (1, 1), (0, 1)), s):
            rows.append([tr * (i == j), 2.0 * dev[i, j]])
            rhs.append(value)
    a, b = np.array(rows), np.array(rhs)
    (K2, mu), *_ = np.linalg.lstsq(a, b, rcond=None)
    return K2, mu, float(np.linalg.norm(a @ [K2, mu] - b) / np.linalg.norm(b))


def measure_moduli(x, r, kt_kn, tolerance_fraction=0.2, kn=1.0, boundary_width=None, margin=None,
                   window=None, boundary_rotations="free", strain=1e-4):
    """Effective plane-strain E/kn and nu of a bonded packing (linear static solves).

    Parameters
    ----------
    x : (n, 2) array_like
        Centres [m].
    r : (n,) array_like
        Radii [m].
    kt_kn : float
        Stiffness ratio kt/kn, >= 0.
    tolerance_fraction : float
        Bond tolerance as a fraction of the smallest radius (the paper: 0.2).
    kn : float
        Normal stiffness [Pa] (stresses scale with it; the ratios returned do not).
    boundary_width : float, optional
        Particles with centres closer than this to the box around the discs
        are prescribed [m]; default 2 r_max.
    margin : float, optional
        Inset of the averaging window from that box [m]; default 5 r_max.
        Ignored when ``window`` is given.
    window : (m, 2) array_like, optional
        The averaging window (a simple polygon) [m]; it should lie clear of the
        prescribed particles.
    boundary_rotations : {"free", "fixed"}
        Rotations of the prescribed particles: free, or held at zero (the
        rotation of a symmetric strain; a regular lattice needs it to deform
        affinely up to its edge).
    strain : float
        Magnitude of the imposed strains (the model is linear: only round-off
        depends on it).

    Returns
    -------
    dict
        ``E_over_kn``, ``nu`` (plane strain), ``K2_over_kn``, ``mu_over_kn``,
        ``lambda_over_kn``, ``E2d_over_kn``, ``nu2d``; ``fit_residual``
        (relative misfit of the isotropic law: anisotropy and noise);
        ``K2_isotropic_over_kn`` and ``mu_pure_shear_over_kn``,
        ``mu_simple_shear_over_kn`` (each from one case alone);
        ``stress`` {case: (sxx, syy, sxy) [Pa]}; ``kn``, ``kt_kn``,
        ``n_particles``, ``n_bonds``, ``coordination_number``,
        ``n_prescribed``, ``n_held`` (rattlers), ``window_area`` [m^2],
        ``window_solid_fraction``.

    Raises
    ------
    ValueError
        Naming the argument: kt_kn < 0, a margin that leaves no window, a
        window without discs or reaching into the prescribed layer.
    """
    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    if not (kt_kn >= 0 and math.isfinite(kt_kn)):
        raise ValueError(f"kt_kn: expected a finite ratio >= 0, got {kt_kn!r}")
    if boundary_rotations not in ("free", "fixed"):
        raise ValueError(f"boundary_rotations: expected 'free' or 'fixed', got {boundary_rotations!r}")
    r_max = float(r.max())
    width = 2.0 * r_max if boundary_width is None else float(boundary_width)
    lo, hi = _box(x, r)
    if window is None:
        inset = 5.0 * r_max if margin is None else float(margin)
        if not np.all(hi - lo > 2.0 * inset):
            raise ValueError(f"margin: {inset:.4g} m leaves no window in a box of "
                             f"{hi[0] - lo[0]:.4g} m x {hi[1] - lo[1]:.4g} m")
        window = _rectangle(lo + inset, hi - inset)
    weight, area = _window_weights(x, r, window)
    edge = np.any((x < lo + width) | (x > hi - width), axis=1)
    if not weight.any():
        raise ValueError("window: holds no disc")
    if np.any(weight[edge] > 0):
        raise ValueError("window: reaches into the prescribed boundary layer (lower margin "
                         "or boundary_width)")
    a = Assembly.from_discs(x, r, 1.0)
    bond(a, tolerance_fraction * float(r.min()))
    law = ContactLaw(float(kn), float(kn) * float(kt_kn))
    held_rotation = edge if boundary_rotations == "fixed" else np.zeros(a.n, bool)
    system = StaticSystem(a, law, fixed=edge, rotations_fixed=held_rotation)
    centre = 0.5 * (lo + hi)
    stresses = {}
    for case in STRAIN_CASES:
        eps = _strain(case, strain)
        sol = system.solve((x - centre) @ eps.T, gravity=False)
        pi, pj, cp, f = static_pair_forces(a, law, sol)
        sigma = stress.voigt(stress.micro_stress(x, r, pi, pj, cp, f))
        stresses[case] = tuple(float(v) for v in weight @ sigma / area)
    K2, mu, residual = _fit(stresses, strain)
    c = plane_strain_constants(K2 / kn, mu / kn)
    iso, pure, simple = (stresses[k] for k in ("isotropic", "pure_shear", "simple_shear"))
    return {
        "E_over_kn": float(c["E"]), "nu": float(c["nu"]),
        "K2_over_kn": float(K2 / kn), "mu_over_kn": float(mu / kn),
        "lambda_over_kn": float((K2 - mu) / kn),
        "E2d_over_kn": float(c["E2d"]), "nu2d": float(c["nu2d"]),
        "fit_residual": residual,
        "K2_isotropic_over_kn": 0.5 * (iso[0] + iso[1]) / (2.0 * strain) / kn,
        "mu_pure_shear_over_kn": 0.5 * (pure[0] - pure[1]) / (2.0 * strain) / kn,
        "mu_simple_shear_over_kn": simple[2] / (2.0 * strain) / kn,
        "stress": stresses, "kn": float(kn), "kt_kn": float(kt_kn), "strain": float(strain),
        "n_particles": int(a.n), "n_bonds": int(a.n_bonds),
        "coordination_number": 2.0 * a.n_bonds / a.n,
        "n_prescribed": int(edge.sum()), "n_held": int(system.held.sum()),
        "window_area": float(area), "window_solid_fraction": float(weight.sum() / area),
    }


# ------------------------------------------------------------------ table
def relations(kt_kn_values=TABLE_KT_KN, n_discs=4000, seeds=TABLE_SEEDS, cv=0.25,
              tolerance_fraction=0.2, mean_radius=TABLE_MEAN_RADIUS, progress=None):
    """E/kn and nu against kt/kn, mean and spread over packings of squares.

    Parameters
    ----------
    kt_kn_values : sequence of float
        Stiffness ratios, increasing.
    n_discs : int
        Discs per packing (:func:`square_packing`).
    seeds : sequence of int
        One packing per seed.
    cv : float
        Coefficient of variation of the radii.
    tolerance_fraction : float
        Bond tolerance over r_min.
    mean_radius : float
        Mean radius [m] (no influence on the ratios).
    progress : callable, optional
        Called as ``progress(done, total)`` after each measurement
        (``total = len(seeds) * len(kt_kn_values)``).

    Returns
    -------
    dict
        ``kt_kn`` (k,), and for ``E_over_kn``, ``nu``, ``K2_over_kn``,
        ``mu_over_kn``, ``fit_residual``: ``{"mean": (k,), "std": (k,),
        "per_seed": (s, k)}`` (lists; std over seeds, ddof 1, 0 for one seed);
        ``packings``: per seed ``n_particles``, ``porosity``,
        ``coordination_number``, ``rattler_fraction``, ``radius_cv``.
    """
    from .packing.quality import packing_statistics
    kt = [float(k) for k in kt_kn_values]
    if not kt or any(k < 0 for k in kt) or any(b <= a for a, b in zip(kt, kt[1:])):
        raise ValueError(f"kt_kn_values: expected increasing ratios >= 0, got {kt_kn_values!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: need at least one seed")
    keys = ("E_over_kn", "nu", "K2_over_kn", "mu_over_kn", "fit_residual")
    per_seed = {k: np.zeros((len(seeds), len(kt))) for k in keys}
    packings = []
    total, done = len(seeds) * len(kt), 0
    for s, seed in enumerate(seeds):
        x, r, loops = square_packing(n_discs, cv=cv, seed=seed, mean_radius=mean_radius)
        st = packing_statistics(x, r, loops, tolerance_fraction)
        packings.append({"seed": seed, "n_particles": st["n_particles"], "porosity": st["porosity"],
                         "coordination_number": st["coordination_number"],
                         "rattler_fraction": st["rattler_fraction"], "radius_cv": st["radius"]["cv"]})
        for k, ratio in enumerate(kt):
            m = measure_moduli(x, r, ratio, tolerance_fraction=tolerance_fraction)
            for key in keys:
                per_seed[key][s, k] = m[key]
            done += 1
            if progress:
                progress(done, total)
    ddof = 1 if len(seeds) > 1 else 0
    out = {"kt_kn": kt}
    for key, v in per_seed.items():
        out[key] = {"mean": v.mean(axis=0).tolist(), "std": v.std(axis=0, ddof=ddof).tolist(),
                    "per_seed": v.tolist()}
    out["packings"] = packings
    return out


def _version():
    try:
        return metadata.version("insitu")
    except metadata.PackageNotFoundError:
        return None


def regenerate(path, kt_kn_values=TABLE_KT_KN, n_discs=4000, seeds=TABLE_SEEDS, cv=0.25,
               tolerance_fraction=0.2, progress=None):
    """Recompute the relation table and write it as JSON (the shipped ``micro_relations.json``).

    Parameters
    ----------
    path : str or os.PathLike
        File to write (the shipped one is ``dem/data/micro_relations.json``).
    kt_kn_values, n_discs, seeds, cv, tolerance_fraction
        As for :func:`relations`.
    progress : callable, optional
        ``progress(done, total)`` after each of the ``len(seeds) *
        len(kt_kn_values)`` measurements.

    Returns
    -------
    dict
        The table as written (see :func:`load_table` for the layout).
    """
    start = time.perf_counter()
    table = relations(kt_kn_values, n_discs=n_discs, seeds=seeds, cv=cv,
                      tolerance_fraction=tolerance_fraction, progress=progress)
    table = {"schema": SCHEMA, "metadata": {
        "description": "Effective plane-strain E/kn and nu of bonded disc packings of "
                       "dem.packing.pack (squares), by dem.calibrate.measure_moduli",
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": "python -c \"from dem.calibrate import regenerate; "
                   f"regenerate('dem/data/{DATA_FILE}')\"",
        "insitu_version": _version(),
        "python": platform.python_version(), "numpy": np.__version__,
        "n_discs": int(n_discs), "seeds": [int(s) for s in seeds], "cv": float(cv),
        "mean_radius": TABLE_MEAN_RADIUS, "domain": "square",
        "tolerance": f"{tolerance_fraction} r_min",
        "boundary": "centres within 2 r_max of the box prescribed affinely, rotations free",
        "averaging": "window inset 5 r_max: sum_p sigma_p |disc_p ∩ W| / |W| (voids count)",
        "strain_cases": list(STRAIN_CASES),
        "std": "over seeds, ddof 1",
        "seconds": round(time.perf_counter() - start, 1),
    }, **table}
    part = f"{os.fspath(path)}.part"
    with open(part, "w", encoding="utf-8") as fh:
        json.dump(table, fh, indent=1)
        fh.write("\n")
    os.replace(part, path)                   # a run cut short leaves the old table in place
    return table


def load_table(path=None):
    """Read a relation table (default: the shipped ``dem/data/micro_relations.json``).

    Returns
    -------
    dict
        ``schema``, ``metadata``, ``kt_kn`` (k,) ndarray, and for
        ``E_over_kn``, ``nu``, ``K2_over_kn``, ``mu_over_kn``,
        ``fit_residual``: ``{"mean", "std", "per_seed"}`` ndarrays;
        ``packings`` (list of dicts).
    """
    if path is None:
        text = resources.files("dem").joinpath("data", DATA_FILE).read_text(encoding="utf-8")
    else:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    table = json.loads(text)
    if table.get("schema") != SCHEMA:
        raise ValueError(f"table: expected schema {SCHEMA!r}, got {table.get('schema')!r}")
    return table_arrays(table)


def table_arrays(table):
    """A relations table (:func:`load_table`) with its lists as numpy arrays."""
    out = dict(table)
    out["kt_kn"] = np.asarray(table["kt_kn"], dtype=float)
    for key in ("E_over_kn", "nu", "K2_over_kn", "mu_over_kn", "fit_residual"):
        if key in table:
            out[key] = {k: np.asarray(v, dtype=float) for k, v in table[key].items()}
    return out


# -------------------------------------------------------------- inversion
def _curves(table):
    t = load_table() if table is None else table_arrays(table)
    kt, nu, e = t["kt_kn"], t["nu"]["mean"], t["E_over_kn"]["mean"]
    if np.any(np.diff(nu) >= 0):
        k = int(np.argmax(np.diff(nu) >= 0))
        raise ValueError(f"table: nu must decrease with kt/kn; it does not between kt/kn = "
                         f"{kt[k]:g} and {kt[k + 1]:g}")
    return kt, PchipInterpolator(kt, nu), PchipInterpolator(kt, e)


def reachable_nu(table=None):
    """The band of plane-strain nu the table's kt/kn range reaches: (nu_min, nu_max)."""
    kt, nu, _ = _curves(table)
    return float(nu(kt[-1])), float(nu(kt[0]))


def first_guess(E, nu, table=None):
    """Contact stiffnesses of the table's packings for a rock mass (E, nu).

    ``kt/kn`` solves ``nu(kt/kn) = nu`` on the monotone (PCHIP) interpolant
    of the table; then ``kn = E / (E/kn)(kt/kn)``. It is a first guess: the
    installation tunes it on the real packing (coupling.physics.calibration).

    Parameters
    ----------
    E : float
        Young's modulus of the rock mass [Pa] (plane strain, 3D constant).
    nu : float
        Poisson's ratio (3D constant).
    table : dict, optional
        From :func:`relations` or :func:`load_table`; default the shipped one.

    Returns
    -------
    kn : float
        Normal contact stiffness [Pa].
    kt_kn : float
        Stiffness ratio kt/kn.

    Raises
    ------
    ValueError
        Naming ``E`` (not positive) or ``nu`` (outside the reachable band,
        which the message gives).
    """
    if not (E > 0 and math.isfinite(E)):
        raise ValueError(f"E: expected a positive Young's modulus in Pa, got {E!r}")
    kt, nu_of, e_of = _curves(table)
    lo, hi = float(nu_of(kt[-1])), float(nu_of(kt[0]))
    tol = 1e-12 * max(abs(hi), 1.0)                 # the table's own end values, to rounding
    if not (lo - tol <= nu <= hi + tol):
        raise ValueError(f"nu: {nu!r} is outside the range bonded discs reach with kt/kn in "
                         f"[{kt[0]:g}, {kt[-1]:g}]: nu in [{lo:.4f}, {hi:.4f}]")
    nu = min(max(float(nu), lo), hi)
    if nu == hi:
        ratio = float(kt[0])
    elif nu == lo:
        ratio = float(kt[-1])
    else:
        ratio = brentq(lambda k: float(nu_of(k)) - nu, kt[0], kt[-1], xtol=1e-14, rtol=1e-14)
    return float(E / e_of(ratio)), float(ratio)


# ---------------------------------------------------------------- picture
