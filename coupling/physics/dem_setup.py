"""The scene's DEM objects, made in one place: the bonded assembly, the contact law, the damping, the solver.

Every command that builds a DEM model from a scene (the installation, the
check's sample, the LAMMPS export, the excavation) builds it here, so that a
key means the same everywhere.
"""
import math

import dem

#: quasi-static: the mean unbalanced force of the free particles below this fraction of the mean pair force
#: (an order below the 1e-4 a later stage relaxes to, so that the installed state continues unchanged)
RELAX_RATIO = 1e-5
#: the relaxation goes on past ``relax_time`` until quasi-static, up to this many times it (a zone 20 m
#: tall needs about 17 ms where the paper's 5 m square needs 7)
RELAX_CAP = 10.0
#: gravitational acceleration [m/s^2]
G = 9.81


def contact_law(scene, kn, kt_kn):
    """``[contact]`` as a :class:`dem.ContactLaw` with the stiffnesses ``kn`` [Pa] and ``kt_kn`` kn."""
    c = scene["contact"]
    return dem.ContactLaw(kn, kt_kn * kn, friction=c["friction"], tensile_strength=c["tensile_strength"],
                          shear_strength=c["shear_strength"])


def damping(scene):
    """``[damping]`` as a :class:`dem.Damping` (the same alpha and xi for translation and rotation)."""
    d = scene["damping"]
    return dem.Damping(d["alpha"], d["alpha"], d["xi"], d["xi"])


def explicit_solver(assembly, law, scene, damp=None):
    """A :class:`dem.ExplicitSolver` with ``[install]``'s time-step safety and stability switch."""
    s_in = scene["install"]
    return dem.ExplicitSolver(assembly, law, damping(scene) if damp is None else damp,
                              dt_safety=s_in["dt_safety"], allow_unstable=s_in["allow_unstable"])


def step_counts(scene, dt):
    """(loading steps, most relaxation steps) of ``[install]`` at the time step ``dt`` [s]."""
    s_in = scene["install"]
    return max(1, math.ceil(s_in["loading_time"] / dt)), math.ceil(RELAX_CAP * s_in["relax_time"] / dt)


def bonded_assembly(x, r, density, gravity, scene):
    """Discs at ``x`` (radii ``r``, particle density [kg/m^3]) bonded at ``[contact] tolerance`` r_min.

    ``gravity``: the particles carry their weight.
    """
    a = dem.Assembly.from_discs(x.copy(), r, density, gravity=(0.0, -G) if gravity else (0.0, 0.0))
    dem.bond(a, scene["contact"]["tolerance"] * r.min())
    return a


def make_assembly(zone, kn, kt_kn, scene):
    """The zone's bonded assembly in the stress-free configuration, its law and damping."""
    a = bonded_assembly(zone.x_free, zone.r, zone.density, zone.gravity, scene)
    return a, contact_law(scene, kn, kt_kn), damping(scene)
