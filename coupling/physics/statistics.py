"""How well an installed state carries its target: the figures report.json gives, as typed values.

Stresses are (n, 3) arrays of ``(sxx, syy, sxy)`` [Pa]; :class:`StateStatistics`
holds a state's spreads against the target and says whether it is within an
accuracy; ``as_report`` gives report.json's keys, made once at the end.
"""
from dataclasses import dataclass

import numpy as np

from dem import stress as dstress
from dem.packing.quality import packing_statistics
from dem.stress import COMPONENTS, Spread

from ..scene.schema import MIN_STRESS


def frob(s):
    """Frobenius norm of plane stresses ``(..., 3)`` = (sxx, syy, sxy): a float for one, an array for many."""
    s = np.asarray(s, float)
    n = np.sqrt(s[..., 0] ** 2 + s[..., 1] ** 2 + 2 * s[..., 2] ** 2)
    return float(n) if n.ndim == 0 else n


def components(v):
    """``{"sxx": v[0], "syy": v[1], "sxy": v[2]}`` as floats."""
    return {c: float(v[j]) for j, c in enumerate(COMPONENTS)}


@dataclass(frozen=True)
class FieldError:
    """‖σ̄(x_p) − σ_target(x_p)‖ / ‖σ_target(x_p)‖ over the interior particles (RVE inside the zone)."""

    rms: float = None
    max: float = None
    n_interior: int = 0

    def as_dict(self):
        return {"rms": self.rms, "max": self.max, "n_interior": self.n_interior}


@dataclass(frozen=True)
class StateStatistics:
    """An installed state's stresses against its target.

    Attributes
    ----------
    target : (3,) ndarray
        The target's mean over the particles [Pa].
    averaged_mean : (3,) ndarray
        The mean of the RVE averages over the particles that have one [Pa].
    micro, averaged : dem.stress.Spread
        Of the (reaction-corrected) micro stresses and of the RVE averages.
    averaged_interior : dem.stress.Spread or None
        Of the RVE averages of the interior particles (None: no RVE inside).
    rve_radius : float or None
        [m].
    field : FieldError or None
    """

    target: np.ndarray
    averaged_mean: np.ndarray
    micro: Spread
    averaged: Spread
    averaged_interior: Spread = None
    rve_radius: float = None
    field: FieldError = None

    @property
    def relative_error(self):
        """(3,) (averaged mean − target) / ‖target‖ per component."""
        return (self.averaged_mean - self.target) / frob(self.target)

    @property
    def relative_norm(self):
        """‖averaged mean − target‖ / ‖target‖."""
        return float(frob(self.averaged_mean - self.target) / frob(self.target))

    def within(self, accuracy):
        """The calibration's aim: the relative norm within ``accuracy``, and each significant component
        (at least a tenth of the target's norm) within ``accuracy`` of its own target value."""
        if self.relative_norm > accuracy:
            return False
        norm = frob(self.target)
        return all(abs(self.averaged.mean[j] - self.target[j]) <= accuracy * abs(self.target[j])
                   for j in range(3) if abs(self.target[j]) >= 0.1 * norm)

    def as_report(self):
        """report.json's ``target``, ``micro``, ``averaged``, ``averaged_interior``, ``rve_radius``,
        ``relative_error`` and ``field_error``."""
        rel = {c: float((self.averaged_mean[j] - self.target[j]) / frob(self.target))
               for j, c in enumerate(COMPONENTS)}
        rel["norm"] = self.relative_norm
        out = {"target": components(self.target), "micro": self.micro.as_dict(),
               "averaged": self.averaged.as_dict(),
               "averaged_interior": None if self.averaged_interior is None else self.averaged_interior.as_dict(),
               "rve_radius": None if self.rve_radius is None else float(self.rve_radius),
               "relative_error": rel,
               "field_error": None if self.field is None else self.field.as_dict()}
        return out


def state_statistics(micro, averaged, target, x=None, loops=None, r_rve=None):
    """The statistics of a state: micro stress, RVE averages and target per particle (n, 3) [Pa].

    With the centres ``x`` [m], the zone ``loops`` and ``r_rve`` [m] also the
    field error and the interior spread (particles whose RVE lies inside).
    NaN rows of ``averaged`` (no RVE) are left out.
    """
    ok = ~np.isnan(averaged[:, 0])
    field, interior = None, None
    if x is not None:
        field, inner = field_error(x, averaged, target, loops, r_rve)
        interior = Spread.of(averaged[inner]) if np.any(inner) else None
    return StateStatistics(target.mean(axis=0), averaged[ok].mean(axis=0), Spread.of(micro),
                           Spread.of(averaged[ok]), interior, r_rve, field)


def field_error(x, averaged, target, loops, r_rve):
    """``‖σ̄ − σ_target‖ / ‖σ_target‖`` per interior particle (the denominator at least 1 Pa).

    Returns
    -------
    FieldError, (n,) bool
        The figures; the interior mask (farther than ``r_rve`` from the boundary).
    """
    inner = dstress.interior_mask(x, loops, r_rve)
    if not np.any(inner):
        return FieldError(), inner
    err = frob(averaged[inner] - target[inner]) / np.maximum(frob(target[inner]), MIN_STRESS)
    return FieldError(float(np.sqrt(np.mean(err**2))), float(err.max()), int(inner.sum())), inner


def summary(zone, result, target):
    """The statistics of an installation run against the target field."""
    return state_statistics(result.micro, result.averaged, target.stress_at(result.assembly.x),
                            result.assembly.x, zone.loops, result.r_rve)


def packing_figures(result, zone, scene):
    """Porosity, coordination, radii of the installed assembly in the current configuration (report keys)."""
    a = result.assembly
    st = packing_statistics(a.x, a.r, zone.loops, tolerance_fraction=scene["contact"]["tolerance"])
    return {"n_particles": int(a.n), "porosity": st["porosity"],
            "coordination_number": float(2.0 * a.n_bonds / a.n), "radius": st["radius"]}
