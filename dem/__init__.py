"""dem: a 2D explicit discrete element method of bonded rigid discs.

Knows nothing of FEM. The state is plain arrays in :class:`Assembly`; the
time step runs in numba kernels (:mod:`dem.kernels`) with pure-numpy
references; :mod:`dem.stress` turns contact forces into micro and RVE-averaged
stresses.
"""
from .assembly import BONDED, BROKEN, CONTACT, Assembly
from .neighbours import bond, coordination_number
from .law import ContactLaw, Damping
from .solver import ExplicitSolver, History, InstabilityError, TimeStepError
from .timestep import stable_time_step

__all__ = ["Assembly", "BONDED", "BROKEN", "CONTACT", "ContactLaw", "Damping", "ExplicitSolver",
           "History", "InstabilityError", "TimeStepError", "bond", "coordination_number",
           "stable_time_step"]
