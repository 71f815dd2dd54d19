"""Tune the contact stiffnesses (kn, kt/kn) and a strain correction until the averaged stress matches the target.

The DEM's averaged stress under the imposed strain is, to first order, that of
an elastic medium with its own plane-strain constants: the mean part scales
with the 2D bulk modulus K2 = lambda + mu, the deviatoric part with mu. Two
ratios measure them against the rock's,

* ``m = K2_DEM / K2`` and ``d = mu_DEM / mu``,

from the packing's measured response C (a static run of the calibration,
:mod:`coupling.physics.compliance`), or, where none was measured, from the
averaged means ``a`` against the target means ``t``: ``m = p(a) / p(t)`` (p
the mean in-plane stress), ``d = q(a).q(t) / |q(t)|^2`` (q the deviator
(sxx - syy)/2, sxy).

kt/kn sets the ratio mu/K2 = 1 - 2 nu (the paper tunes the stress ratio first
for that reason); kn scales both. Each update corrects both: kt/kn by the
measured ratio ``d/m`` (through the relation nu(kt/kn) of the shipped table on
the first step, by the secant of the measured ratios after), kn by ``1/m``
and the table's K2/kn at the old and new kt/kn. With C measured, a uniform
strain added to the inverse displacement, ``C^-1 (t - a)``, then takes all
three means onto the target (what two scalars cannot do on an anisotropic
packing).

:func:`calibrate` is the loop: static tuning steps, then the scene's own
strategy, which always runs last.
"""
from dataclasses import dataclass, field

import numpy as np

from dem.stress import COMPONENTS

from .compliance import (correction_of, isotropic_part, isotropic_stiffness, next_correction,
                         plane_strain_constants, rock_moduli, strain_components)
from .statistics import frob, summary

#: most static tuning steps of the calibration before the scene's strategy runs
MAX_TUNING = 6
#: most runs of the scene's explicit strategy (A, B) in the calibration
MAX_RUNS = 3
#: the packing's measured moduli count as the rock's within this fraction (the strain correction does the rest)
MODULI_TOLERANCE = 0.01
#: the static tuning aims at this fraction of ``accuracy``, so that the explicit run that follows (its
#: state differs from the static one by the geometric non-linearity, ~4e-4 on the paper's square) lands within
TUNE_MARGIN = 0.5


@dataclass
class Relations:
    """Tabulated ``E/kn`` and ``nu`` against ``kt/kn`` of the project's packings."""

    kt_kn: np.ndarray
    e_over_kn: np.ndarray
    nu: np.ndarray

    def ratio(self, kt_kn):
        """mu / K2 = 1 - 2 nu at kt/kn."""
        return 1.0 - 2.0 * np.interp(kt_kn, self.kt_kn, self.nu)

    def bulk(self, kt_kn):
        """K2 / kn = (E/kn) / (2 (1 + nu) (1 - 2 nu)) at kt/kn."""
        nu = np.interp(kt_kn, self.kt_kn, self.nu)
        return np.interp(kt_kn, self.kt_kn, self.e_over_kn) / (2.0 * (1 + nu) * (1 - 2 * nu))

    def kt_kn_for_ratio(self, g):
        """kt/kn where mu/K2 = g (the table's range clamps it)."""
        gr = 1.0 - 2.0 * self.nu                    # increasing with kt/kn
        order = np.argsort(gr)
        return float(np.interp(g, gr[order], self.kt_kn[order]))


def _parts(s):
    s = np.asarray(s, float)
    return 0.5 * (s[0] + s[1]), np.array([0.5 * (s[0] - s[1]), s[2]])


def next_parameters(kn, kt_kn, averaged, target, relations, history):
    """One calibration update from the averaged means alone (no measured stiffness).

    Parameters
    ----------
    kn, kt_kn : float
        The parameters of the run just done.
    averaged, target : (3,) float
        Mean averaged stress of the run and the target mean [Pa].
    relations : Relations
    history : list of (kt_kn, d/m)
        Earlier runs' ratio measurements (this run's is appended).

    Returns
    -------
    kn, kt_kn : float
    """
    p_a, q_a = _parts(averaged)
    p_t, q_t = _parts(target)
    size = frob(target)
    m = p_a / p_t if abs(p_t) > 1e-6 * size else None
    qq = float(q_t @ q_t)
    d = float(q_a @ q_t) / qq if qq > (1e-3 * size) ** 2 else None
    return parameters_for_ratios(kn, kt_kn, m, d, relations, history)


def parameters_for_ratios(kn, kt_kn, m, d, relations, history):
    """(kn, kt/kn) that bring the measured ``m = K2_DEM / K2`` and ``d = mu_DEM / mu`` to one.

    Either may be None (not measured: the target has no mean or no deviator;
    a ratio that is not positive and finite, a state that carries nothing,
    counts as not measured); ``history`` as for :func:`next_parameters`.
    """
    m, d = (v if v is not None and np.isfinite(v) and v > 0 else None for v in (m, d))
    if m is None and d is None:
        return kn, kt_kn
    if m is None:                                  # pure shear: only mu matters, kn scales it
        return kn / d, kt_kn
    if d is None:                                  # isotropic target: the level alone
        return kn / m, kt_kn
    f = d / m
    history.append((kt_kn, f))
    # the table's relation corrected by the measured ratio; the secant once two runs differ in kt/kn
    r_new = relations.kt_kn_for_ratio(relations.ratio(kt_kn) / f)
    if len(history) >= 2:
        (r0, f0), (r1, f1) = history[-2], history[-1]
        if abs(r1 - r0) > 1e-9 and abs(f1 - f0) > 1e-12:
            r_new = r1 + (1.0 - f1) * (r1 - r0) / (f1 - f0)
    lo, hi = float(relations.kt_kn.min()), float(relations.kt_kn.max())
    r_new = float(np.clip(r_new, lo, hi))
    kn_new = kn / m * relations.bulk(kt_kn) / relations.bulk(r_new)
    return float(kn_new), r_new


def predicted_stiffness(C, kn, kt_kn, kn_new, kt_kn_new, relations):
    """The packing's response at new parameters: its isotropic part moved as the table's relations move
    it, the anisotropic rest scaled with kn, (3, 3) [Pa]."""
    k2, mu = isotropic_part(C)
    iso = isotropic_stiffness(k2, mu)
    s = kn_new / kn
    k2_new = k2 * s * relations.bulk(kt_kn_new) / relations.bulk(kt_kn)
    mu_new = mu / k2 * relations.ratio(kt_kn_new) / relations.ratio(kt_kn) * k2_new
    return isotropic_stiffness(k2_new, mu_new) + s * (C - iso)


def relations():
    """The shipped micro-parameter relations (dem/data/micro_relations.json) as :class:`Relations`."""
    from dem.calibrate import load_table

    t = load_table()
    return Relations(t["kt_kn"], t["E_over_kn"]["mean"], t["nu"]["mean"])


@dataclass(frozen=True)
class CalibrationStep:
    """One installation run of the calibration.

    Attributes
    ----------
    kn, kt_kn : float
        Its contact stiffness [Pa] and ratio.
    averaged : (3,) ndarray
        Its averaged means [Pa].
    relative_error : float
    steps : int
    method : str
    strain_correction : (3,) ndarray
        ``(exx, eyy, exy)`` added to the inverse displacement in this run [-].
    moduli : (2,) ndarray or None
        ``(E [Pa], nu)`` of the packing's measured response (static runs of a calibration).
    """

    kn: float
    kt_kn: float
    averaged: np.ndarray
    relative_error: float
    steps: int
    method: str
    strain_correction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moduli: np.ndarray = None

    def as_dict(self):
        """report.json's ``calibration.iterations`` entry."""
        return {"kn": self.kn, "kt_kn": self.kt_kn, **{c: float(self.averaged[j]) for j, c in enumerate(COMPONENTS)},
                "relative_error": self.relative_error, "steps": self.steps, "method": self.method,
                "strain_correction": strain_components(self.strain_correction),
                "measured_E": None if self.moduli is None else float(self.moduli[0]),
                "measured_nu": None if self.moduli is None else float(self.moduli[1])}


class _Tuning:
    """The calibration's parameters between runs: (kn, kt/kn), the strain correction, and the packing's
    response at those parameters (measured by the last static run, or predicted from it)."""

    def __init__(self, plan, zone):
        m = plan.scene["material"]
        self.rock = np.array(rock_moduli(m["E"], m["nu"]))
        self.kn, self.kt_kn = plan.kn, plan.kt_kn
        self.correction = correction_of(zone)
        self.relations = relations()
        self.history = []
        self.C = None

    def update(self, result, stats):
        """The next run's parameters from this run's averaged means (and its measured response)."""
        if not np.all(np.isfinite(stats.averaged.mean)):        # no RVE to judge by: nothing to tune on
            return
        if result.stiffness is not None:
            self.C = result.stiffness
        C = self.C
        if C is None or not np.all(np.isfinite(C)) or np.linalg.cond(C) > 1e12:
            self.kn, self.kt_kn = next_parameters(self.kn, self.kt_kn, stats.averaged.mean, stats.target,
                                                  self.relations, self.history)
            self.C = None
            return
        ratios = np.array(isotropic_part(C)) / self.rock
        kn, kt_kn = self.kn, self.kt_kn
        if np.max(np.abs(ratios - 1.0)) > MODULI_TOLERANCE:
            kn, kt_kn = parameters_for_ratios(self.kn, self.kt_kn, *ratios, self.relations, self.history)
        C_next = predicted_stiffness(C, self.kn, self.kt_kn, kn, kt_kn, self.relations)
        # the run's mean strain, in the packing at the new parameters
        averaged = C_next @ np.linalg.solve(C, stats.averaged.mean)
        self.correction = next_correction(self.correction, C_next, averaged, stats.target)
        self.kn, self.kt_kn, self.C = kn, kt_kn, C_next


def moduli_warnings(steps, material):
    """A sentence where the last measured moduli of the packing are off the rock's by more than 2 %
    (kt/kn at the end of the relations' range: the means still meet the target through the strain
    correction, but the zone will respond to an excavation with its own constants)."""
    measured = next((s.moduli for s in reversed(steps) if s.moduli is not None), None)
    if measured is None:
        return []
    e, nu = material["E"], material["nu"]
    if abs(measured[0] / e - 1.0) <= 0.02 and abs(measured[1] / nu - 1.0) <= 0.02:
        return []
    return [f"material: the packing's measured moduli E {measured[0]:.4g} Pa, nu {measured[1]:.4g} differ from "
            f"the rock's E {e:.4g} Pa, nu {nu:.4g} by more than 2 %; the averaged stress meets the target "
            f"through the strain correction (inverse_displacement.strain_correction), but the DEM zone will "
            f"deform with its own constants"]


def calibrate(plan, zone, run, observe=None):
    """The installation runs: one, or the calibration's until within accuracy.

    The calibration tunes on the static equilibrium (one sparse solve a
    step, at most :data:`MAX_TUNING`, aiming at :data:`TUNE_MARGIN` of the
    accuracy), then runs the scene's strategy with the tuned parameters and
    tunes on its runs while they miss (at most :data:`MAX_RUNS`). The last
    run is always the scene's own strategy: the report's numbers come from it.

    Each static run of a calibration also measures the packing's response
    ``C`` (:func:`coupling.physics.compliance.effective_stiffness`):
    (kn, kt/kn) bring its isotropic part to the rock's moduli (within
    :data:`MODULI_TOLERANCE`), and a uniform strain added to the inverse
    displacement, ``C^-1 (target - averaged)``, takes all three averaged
    means onto the target (:class:`coupling.physics.compliance.StrainCorrection`).
    A zone with a traction-free edge (``zone.free_surface``) measures no
    response: its tuning is on the averaged means alone.

    Parameters
    ----------
    plan : coupling.scene.plan.Plan
    zone : coupling.physics.zone.Zone
    run : callable
        ``run(method, kn, kt_kn, zone, stiffness) -> Installed``: one
        installation run of ``zone`` (the caller's: its progress bar, its
        timing); ``stiffness``: measure the packing's response.
    observe : callable, optional
        ``observe(step, result, stats)`` after each run.

    Returns
    -------
    result : Installed
        The last run.
    stats : coupling.physics.statistics.StateStatistics
        Its statistics.
    steps : list of CalibrationStep
    zone : coupling.physics.zone.Zone
        The zone of the last run (with the strain correction it was run with).
    """
    s_in = plan.scene["install"]
    strategy = plan.strategy
    tuning = _Tuning(plan, zone) if s_in["calibrate"] else None
    steps = []

    # the response to a strain of the held rim is the material's only where the rim is held all round: with a
    # traction-free edge (the ground surface, an opening of the far field) it is the zone's, softer by its free
    # edge (18 % on a zone with an opening), and the tuning keeps to the averaged means
    measure = bool(tuning) and not (zone.free_surface is not None and zone.free_surface.any())

    def one(method):
        kn, kt_kn = (tuning.kn, tuning.kt_kn) if tuning else (plan.kn, plan.kt_kn)
        z = tuning.correction.apply(zone) if tuning and np.any(tuning.correction.strain) else zone
        result = run(method, kn, kt_kn, z, measure and method == "static")
        stats = summary(z, result, plan.target)
        moduli = None if result.stiffness is None else np.array(plane_strain_constants(*isotropic_part(result.stiffness)))
        step = CalibrationStep(kn, kt_kn, stats.averaged.mean, stats.relative_norm, int(result.steps), method,
                               correction_of(z).strain.copy(), moduli)
        steps.append(step)
        if observe:
            observe(step, result, stats)
        return result, stats, z

    if tuning and strategy != "static":
        for _ in range(MAX_TUNING):
            result, stats, z = one("static")
            if stats.within(s_in["accuracy"] * TUNE_MARGIN):
                break
            tuning.update(result, stats)
    runs = (MAX_TUNING if strategy == "static" else MAX_RUNS) if tuning else 1
    for k in range(runs):
        result, stats, z = one(strategy)
        if not tuning or stats.within(s_in["accuracy"]) or k == runs - 1:
            break
        tuning.update(result, stats)
    return result, stats, steps, z
