"""The stages of an elastic excavation solved statically, with the factorised coupled network.

Removing the core and loading the wall with ``λ F_w`` is, for unbreakable
bonds, a linear problem: the zone's bonded network (and, with the far field,
the rock condensed onto the interface nodes) in equilibrium with the change
of the wall's load. :class:`dem.static.CoupledStaticSystem` is
factorised once; each stage takes Newton steps from the previous stage's
state with the explicit law's own resultants, until the unbalanced ratio is
below ``until_ratio``. The state left is the explicit solver's equilibrium
too (it continues it at rest), only reached without time steps.

Bonds do not break here: a stage reports the bonds its elastic state loads
beyond the strengths (``n_overloaded``), which ``method = "auto"`` takes as
the sign to relax in time steps instead.
"""
import numpy as np

from dem import BONDED
from dem.static import CoupledStaticSystem
from dem.solver import pair_forces_at, resultants

from ..physics.strategies import overloaded


class StaticRelaxation:
    """A stage relaxed by Newton steps on the factorised coupled network (callable with a progress bar).

    Parameters
    ----------
    assembly : dem.Assembly
        The zone after the core's removal (changed in place by each stage).
    law : dem.ContactLaw
    masters : dem.masters.Masters or None
        The interface nodes (``u`` changed in place), or None for a held boundary.
    until_ratio : float
        The quasi-static criterion.

    Attributes
    ----------
    system : dem.static.CoupledStaticSystem
    """

    def __init__(self, assembly, law, masters, until_ratio):
        self.assembly, self.law, self.until_ratio = assembly, law, until_ratio
        self.system = CoupledStaticSystem(assembly, law, masters)

    def __call__(self, bar):
        """Relax the stage: (Newton steps, unbalanced ratio, reached, bonds overloaded, (n,) bool particles held)."""
        a = self.assembly
        steps, ratio = self.system.relax(self.until_ratio)       # a mechanism ends it out of balance
        bar.update(1.0)
        r = resultants(a, self.law)
        a.reaction = np.where(a.kinematic[:, None], -r[:, :2], 0.0)
        a.reaction_moment = np.where(a.rot_fixed, -r[:, 2], 0.0)
        a.v[:] = 0.0
        a.omega[:] = 0.0
        pi, pj, _, f = pair_forces_at(a, self.system.law, pairs=a.state == BONDED)     # unbreakable: the loads
        return (steps, ratio, bool(ratio < self.until_ratio), overloaded(a.x, pi, pj, f[:, :2], self.law),
                self.system.held_free)


def relaxation(assembly, law, masters, settings):
    """The static relaxation of the excavation's stages (:class:`StaticRelaxation`)."""
    return StaticRelaxation(assembly, law, masters, settings.until_ratio)
