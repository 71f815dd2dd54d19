"""Small scenes shared by the tests (sized to run in seconds)."""

#: the paper's rock and virgin stress on a 2 m square of ~630 discs, as scene text (``{nu}`` to fill in;
#: [particles] comes last, so keys may be appended to it)
SMALL_RUN = """
name = "small"
[material]
E = 16.5e9
nu = {nu}
density = 2600.0
[virgin_stress]
kind = "uniform"
sxx = -1.33e6
syy = -6.0e6
[domain]
polygon = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
[particles]
mean_radius = 0.0406
"""


#: a static installation with fixed contact parameters (no calibration): appended to SMALL_RUN, a run of seconds
STATIC = """
[install]
strategy = "static"
calibrate = false
accuracy = 0.02
[contact]
kn = 12.5e9
kt_kn = 0.24
"""


def small_tunnel(core="dem", seed=1):
    """A 1 m tunnel at 20 m depth, its DEM zone the disc of radius 1.6 m (core included) or the ring.

    Interface edges of about 60 mean radii, so each P2 node gathers ~45 boundary particles.
    """
    return {
        "name": f"small_tunnel_{core}",
        "material": {"E": 10.0e9, "nu": 0.2, "density": 2600.0},
        "virgin_stress": {"kind": "farfield"},
        "farfield": {"load": "gravity", "dem_group": "dem",
                     "tunnel": {"width": 30.0, "height": 30.0, "depth": 20.0, "radius": 1.0, "ring": 0.6,
                                "core": core, "h_fine": 1.2, "h_coarse": 4.0}},
        "domain": {"fixed_point": [0.0, -20.0]},
        "particles": {"mean_radius": 0.02, "cv": 0.25, "seed": seed},
        "install": {"accuracy": 0.01},
    }
