"""Tune the contact stiffnesses (kn, kt/kn) until the averaged stress matches the target.

The DEM's averaged stress under the imposed strain is, to first order, that of
an elastic medium with its own plane-strain constants: the mean part scales
with the 2D bulk modulus K2 = lambda + mu, the deviatoric part with mu. So for
averaged means ``a`` against the target means ``t``

* ``m = p(a) / p(t)`` (p the mean in-plane stress) measures K2_DEM / K2, and
* ``d = q(a).q(t) / |q(t)|^2`` (q the deviator (sxx - syy)/2, sxy) measures mu_DEM / mu.

kt/kn sets the ratio mu/K2 = 1 - 2 nu (the paper tunes the stress ratio first
for that reason); kn scales both. Each iteration corrects both: kt/kn by the
measured ratio ``d/m`` (through the relation nu(kt/kn) of the shipped table on
the first step, by the secant of the measured ratios after), kn by ``1/m``
and the table's K2/kn at the old and new kt/kn.

:func:`calibrate` is the loop: static tuning steps, then the scene's own
strategy, which always runs last.
"""
from dataclasses import dataclass

import numpy as np

from dem.stress import COMPONENTS

from .statistics import frob, summary

#: most static tuning steps of the calibration before the scene's strategy runs
MAX_TUNING = 6
#: most runs of the scene's explicit strategy (A, B) in the calibration
MAX_RUNS = 3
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
    """One calibration update.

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
    if m is None and d is None:
        return kn, kt_kn
    if m is None:                                  # pure shear: only mu matters, kn scales it
        return kn / d, kt_kn
    if d is None or d <= 0:                        # isotropic target: the level alone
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


def relations():
    """The shipped micro-parameter relations (dem/data/micro_relations.json) as :class:`Relations`."""
    from dem.calibrate import load_table

    t = load_table()
    return Relations(t["kt_kn"], t["E_over_kn"]["mean"], t["nu"]["mean"])


@dataclass(frozen=True)
class CalibrationStep:
    """One installation run of the calibration: its parameters, its averaged means (3,) [Pa], its error."""

    kn: float
    kt_kn: float
    averaged: np.ndarray
    relative_error: float
    steps: int
    method: str

    def as_dict(self):
        """report.json's ``calibration.iterations`` entry."""
        return {"kn": self.kn, "kt_kn": self.kt_kn, **{c: float(self.averaged[j]) for j, c in enumerate(COMPONENTS)},
                "relative_error": self.relative_error, "steps": self.steps, "method": self.method}


def calibrate(plan, zone, run, observe=None):
    """The installation runs: one, or the calibration's until within accuracy.

    The calibration tunes on the static equilibrium (one sparse solve a
    step, at most :data:`MAX_TUNING`, aiming at :data:`TUNE_MARGIN` of the
    accuracy), then runs the scene's strategy with the tuned parameters and
    tunes on its runs while they miss (at most :data:`MAX_RUNS`). The last
    run is always the scene's own strategy: the report's numbers come from it.

    Parameters
    ----------
    plan : coupling.scene.plan.Plan
    zone : coupling.physics.zone.Zone
    run : callable
        ``run(method, kn, kt_kn) -> Installed``: one installation run (the
        caller's: its progress bar, its timing).
    observe : callable, optional
        ``observe(step, result, stats)`` after each run.

    Returns
    -------
    result : Installed
        The last run.
    stats : coupling.physics.statistics.StateStatistics
        Its statistics.
    steps : list of CalibrationStep
    """
    scene, strategy = plan.scene, plan.strategy
    s_in = scene["install"]
    kn, kt_kn = plan.kn, plan.kt_kn
    rel = relations() if s_in["calibrate"] else None
    steps, history = [], []

    def one(method):
        result = run(method, kn, kt_kn)
        stats = summary(zone, result, plan.target)
        step = CalibrationStep(kn, kt_kn, stats.averaged.mean, stats.relative_norm, int(result.steps), method)
        steps.append(step)
        if observe:
            observe(step, result, stats)
        return result, stats

    def update(stats):
        return next_parameters(kn, kt_kn, stats.averaged.mean, stats.target, rel, history)

    if s_in["calibrate"] and strategy != "static":
        for _ in range(MAX_TUNING):
            result, stats = one("static")
            if stats.within(s_in["accuracy"] * TUNE_MARGIN):
                break
            kn, kt_kn = update(stats)
    runs = (MAX_TUNING if strategy == "static" else MAX_RUNS) if s_in["calibrate"] else 1
    for k in range(runs):
        result, stats = one(strategy)
        if not s_in["calibrate"] or stats.within(s_in["accuracy"]) or k == runs - 1:
            break
        kn, kt_kn = update(stats)
    return result, stats, steps
