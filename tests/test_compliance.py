"""The packing's measured response and the full-tensor calibration (the strain correction).

Checked against: the plane-strain law of fem.elasticity, the closed-form moduli of a hexagonal
lattice, the full installation run (superposition of a strain correction), and the target itself
(every averaged component of rotated and hydrostatic targets in non-convex zones, x0 outside).
"""
import numpy as np
import pytest

import dem
from coupling.physics.compliance import (StrainCorrection, effective_stiffness, isotropic_part,
                                         isotropic_stiffness, mean_averaged, plane_strain_constants, rock_moduli)
from coupling.physics.installation import install_scene
from coupling.physics.strategies import install_static
from coupling.physics.zone import prepare_zone
from coupling.scene import load_scene
from coupling.scene.plan import plan_scene
from dem.calibrate import lattice_moduli
from dem.lattice import hexagonal_lattice
from dem.static import StaticSystem
from fem.elasticity import strain_from_stress
from geometry import boundary_distance

E, NU = 16.5e9, 0.19
ELL = [[-1.2, -1.2], [1.2, -1.2], [1.2, 0.0], [0.0, 0.0], [0.0, 1.2], [-1.2, 1.2]]
# the paper's arbitrary shape: 0 <= x <= 0.95, |y| <= 0.85, the circle R = 1 about (-0.4, 0) cut out
_T = np.arctan2(0.85, np.sqrt(1 - 0.85**2))
BITE = [[0.95, -0.85], [0.95, 0.85]] + [[-0.4 + np.cos(t), np.sin(t)] for t in np.linspace(_T, -_T, 41)]


def _norm(t):
    return np.sqrt(t[0] ** 2 + t[1] ** 2 + 2 * t[2] ** 2)


def _scene(polygon, stress, x0, mean_radius, accuracy=0.001, seed=3):
    raw = {"name": "c", "material": {"E": E, "nu": NU, "density": 2600.0},
           "domain": {"polygon": polygon, "fixed_point": list(x0)},
           "particles": {"mean_radius": mean_radius, "cv": 0.25, "seed": seed},
           "virgin_stress": {"kind": "uniform", "sxx": stress[0], "syy": stress[1], "sxy": stress[2]},
           "install": {"strategy": "static", "accuracy": accuracy}}
    return load_scene(raw)


def test_isotropic_stiffness_is_the_plane_strain_law():
    rng = np.random.default_rng(0)
    C = isotropic_stiffness(*rock_moduli(E, NU))
    for s in rng.normal(size=(5, 3)) * 1e6:
        assert np.allclose(C @ strain_from_stress(s, E, NU), s, rtol=1e-12, atol=1e-6)
    assert np.allclose(isotropic_part(C), rock_moduli(E, NU), rtol=1e-14)
    assert np.allclose(plane_strain_constants(*rock_moduli(E, NU)), (E, NU), rtol=1e-14)


def test_hexagonal_lattice_response_is_the_closed_form():
    """Unit strains of a 30 x 34 lattice's rim: the lattice moduli, less its wall band (<= 3 %)."""
    R, kn, k = 0.05, 2.0e9, 0.25
    x = hexagonal_lattice(30, 34, R)
    a = dem.Assembly.from_discs(x, np.full(len(x), R), 2600.0)
    dem.bond(a, 1e-6 * R)
    law = dem.ContactLaw(kn, k * kn)
    lo, hi = x.min(axis=0) - R, x.max(axis=0) + R
    loop = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    rim = boundary_distance(x, [loop]) - R <= 1e-3 * R
    C = effective_stiffness(StaticSystem(a, law, fixed=rim), a, law, [loop], 4 * R)
    exact = lattice_moduli(k)
    k2, mu = isotropic_part(C)
    assert k2 / (exact["K2_over_kn"] * kn) == pytest.approx(1.0, abs=0.03)
    assert mu / (exact["mu_over_kn"] * kn) == pytest.approx(1.0, abs=0.03)
    assert (mu / k2) / (exact["mu_over_kn"] / exact["K2_over_kn"]) == pytest.approx(1.0, abs=0.015)
    # no coupling of shear and normal strains in an orthotropic lattice; reciprocity
    assert np.abs(C[:2, 2]).max() <= 2e-3 * C[0, 0] and np.abs(C[2, :2]).max() <= 2e-3 * C[0, 0]
    assert abs(C[0, 1] - C[1, 0]) <= 0.01 * C[0, 1]


def test_a_strain_correction_moves_the_installed_means_by_the_measured_response():
    """Superposition through the whole installation (new bonds' gaps, Newton, averages at the installed
    places): the means move by C de, and the boundary's places do not move."""
    scene = _scene(ELL, (-3.0e6, -5.0e6, 1.5e6), (-2.0, -2.0), 0.04)
    plan = plan_scene(scene)
    zone = prepare_zone(plan)
    s = plan.scene
    first = install_static(zone, plan.kn, plan.kt_kn, s, stiffness=True)
    de = np.array([2e-5, -1e-5, 1.5e-5])
    corrected = StrainCorrection(de, np.array([-2.0, -2.0])).apply(zone)
    assert np.array_equal(corrected.x_target, zone.x_target)
    u0, u1 = zone.x_target - zone.x_free, corrected.x_target - corrected.x_free
    shift = (zone.x_target + 2.0) @ np.array([[de[0], de[2]], [de[2], de[1]]]).T
    assert np.allclose(u1 - u0, shift, rtol=0, atol=1e-12)
    second = install_static(corrected, plan.kn, plan.kt_kn, s)
    r_rve = first.r_rve
    moved = (mean_averaged(second.assembly.x, zone.r, second.micro, zone.loops, r_rve)
             - mean_averaged(first.assembly.x, zone.r, first.micro, zone.loops, r_rve))
    predicted = first.stiffness @ de
    assert np.linalg.norm(moved - predicted) <= 0.02 * np.linalg.norm(predicted)


@pytest.mark.parametrize("polygon, stress, x0, r0", [
    (ELL, (-3.0e6, -5.0e6, 1.5e6), (-2.0, -2.0), 0.035),
    (BITE, (-1.75e6, -2.75e6, -0.6e6), (-0.4, 0.0), 0.0102),
    (ELL, (-6.0e6, -1.0e6, -2.0e6), (3.0, 0.5), 0.035),
], ids=["L-rotated", "bite-rotated", "L-steep"])
def test_rotated_targets_meet_every_component_in_three_static_steps(polygon, stress, x0, r0):
    """sxy != 0, non-convex, x0 outside, accuracy 0.001: each mean within 0.1 % of the target's norm."""
    inst = install_scene(plan_scene(_scene(polygon, stress, x0, r0)))
    t = np.array(stress)
    assert len(inst.steps) <= 3 and all(s.method == "static" for s in inst.steps)
    assert np.all(np.abs(inst.stats.averaged.mean - t) <= 1e-3 * _norm(t)), inst.stats.averaged.mean - t
    # the moduli the micro-parameters were tuned to: the rock's (within the calibration's 1 %)
    measured = inst.steps[-1].moduli
    assert measured[0] == pytest.approx(E, rel=0.02) and measured[1] == pytest.approx(NU, rel=0.02)
    # the correction is a small remainder, and the zone the report describes carries it
    de = inst.zone.correction.strain
    assert np.linalg.norm(de) <= 0.05 * np.linalg.norm(strain_from_stress(t, E, NU))


def test_a_hydrostatic_target_gets_its_shear_modulus_from_the_measured_response():
    """A hydrostatic mean cannot tell kt/kn; the measured response can. Checked by installing pure and
    simple shear strains on the calibrated packing: their mean modulus within 1.5 % of the rock's mu
    (the relations' first guess is 6 % soft on this packing)."""
    p = -4.0e6
    inst = install_scene(plan_scene(_scene(ELL, (p, p, 0.0), (-2.0, -2.0), 0.03)))
    assert np.all(np.abs(inst.stats.averaged.mean - [p, p, 0.0]) <= 1e-3 * _norm([p, p, 0.0]))
    last, z, s = inst.steps[-1], inst.zone, inst.plan.scene
    base = install_static(z, last.kn, last.kt_kn, s)

    def response(de):
        moved = StrainCorrection(np.asarray(de), z.correction.x0).apply(z)
        run = install_static(moved, last.kn, last.kt_kn, s)
        return (mean_averaged(run.assembly.x, z.r, run.micro, z.loops, base.r_rve)
                - mean_averaged(base.assembly.x, z.r, base.micro, z.loops, base.r_rve))

    g = 4e-6
    pure, simple = response([g, -g, 0.0]), response([0.0, 0.0, g])
    mu_pure = 0.5 * (pure[0] - pure[1]) / (2 * g)
    mu_simple = simple[2] / (2 * g)
    mu = rock_moduli(E, NU)[1]
    assert 0.5 * (mu_pure + mu_simple) == pytest.approx(mu, rel=0.015)
    first = inst.steps[0]
    assert abs(first.moduli[1] - NU) > 2 * abs(last.moduli[1] - NU)
