"""The packed zone: the stress-free shape packed, and where each particle must go.

The paper's Section 5, steps 1-3: the inverse displacement gives the
stress-free shape A' = A - u(A) (:mod:`coupling.physics.inverse`, decided
in the plan), A' is packed, and each particle's place in the current
configuration follows from the displacement map.
"""
import time
from dataclasses import dataclass

import numpy as np

from dem.packing import BYTES_PER_DISC, pack
from geometry import boundary_distance, domain_area

from ..scene.load import scene_names
from ..scene.schema import SceneError
from .handover import free_surface as free_surface_of


@dataclass
class Zone:
    """The packed zone: stress-free and target positions of every particle.

    Attributes
    ----------
    loops, free : list of (m, 2) arrays
        The zone in the current and in the stress-free configuration [m].
    x_free, x_target : (n, 2) float
        Particle centres as packed (in A') and where they must go (in A) [m].
    r : (n,) float
        Radii [m].
    boundary : (n,) bool
        Particles held during relaxation: touching the boundary (within the
        bond tolerance), except where the far field's edge is traction-free.
    density : float
        Particle density rho / (1 - porosity) [kg/m^3].
    gravity : bool
        Particles carry their weight.
    porosity : float
        Of the packing in A'.
    dmap : AffineMap or FieldMap
    seconds : float
        Packing time [s].
    free_surface : (n,) bool
        Particles touching a traction-free edge (the ground surface, an
        opening of the far-field mesh): free like the interior.
    correction : coupling.physics.compliance.StrainCorrection or None
        The uniform strain the calibration added to the inverse displacement
        (``x_free`` and ``free`` include it; None: none added).
    """

    loops: list
    free: list
    x_free: np.ndarray
    r: np.ndarray
    x_target: np.ndarray
    boundary: np.ndarray
    density: float
    gravity: bool
    porosity: float
    dmap: object
    seconds: float = 0.0
    free_surface: np.ndarray = None
    correction: object = None


def prepare_zone(plan):
    """Packing of the stress-free shape A' and the target positions (steps 1-3 of the procedure).

    Parameters
    ----------
    plan : coupling.scene.plan.Plan
        The checked scene with its target, inverse displacement and stress-free loops.
    """
    scene, target, dmap, free = plan.scene, plan.target, plan.dmap, plan.free
    m, p, c = scene["material"], scene["particles"], scene["contact"]
    loops = target.loops
    r0 = p["mean_radius"]
    t0 = time.perf_counter()
    try:
        x_free, r = pack(free, r0, p["cv"], seed=p["seed"], max_discs=plan.memory_available / BYTES_PER_DISC)
    except ValueError as e:
        raise SceneError(scene_names(str(e))) from None
    seconds = time.perf_counter() - t0
    solid = np.pi * np.sum(r**2)
    porosity = 1.0 - solid / domain_area(free)
    tol = c["tolerance"] * r.min()
    boundary = boundary_distance(x_free, free) - r <= tol
    x_target = dmap.to_current(x_free)
    free_surface = np.zeros(len(r), bool)
    if target.farfield is not None and scene["domain"]["polygon"] is None:
        rim = np.flatnonzero(boundary)               # on a traction-free edge of the far field: not held
        free_surface[rim[free_surface_of(target.farfield, x_target, rim)]] = True
        boundary &= ~free_surface
    return Zone(loops, free, x_free, r, x_target, boundary, m["density"] / (1.0 - porosity), target.gravity,
                porosity, dmap, seconds, free_surface)
