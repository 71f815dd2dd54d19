"""The continuum excavation reference (tests/_excavation_continuum.py) held against closed forms.

The reference is what the staged-excavation acceptance tests trust, so it is
checked here on its own: the K0 column before excavation, Kirsch's stresses
and wall displacements around a deep circular opening, a horseshoe's symmetry
and traction-free wall, and mesh convergence. Measured values (P2, default
mesh, this machine) are quoted in each test's docstring; the whole file runs
in about 5 s.

Kirsch (tension positive, theta from the +x axis, far-field sxx0 = Sx,
syy0 = Sy, hole of radius a, traction-free), the total stresses::

    s_rr = (Sx+Sy)/2 (1 - a²/r²) + (Sx-Sy)/2 (1 - 4a²/r² + 3a⁴/r⁴) cos 2θ
    s_tt = (Sx+Sy)/2 (1 + a²/r²) - (Sx-Sy)/2 (1 + 3a⁴/r⁴) cos 2θ
    s_rt = -(Sx-Sy)/2 (1 + 2a²/r² - 3a⁴/r⁴) sin 2θ

and the displacement the excavation causes (Kirsch minus the uniform state,
plane strain, G the shear modulus), outward positive::

    u_r = a² / (4 G r) [ (Sx+Sy) + (Sx-Sy) (4(1-nu) - a²/r²) cos 2θ ]

Derivation: the perturbation stresses are ds_rr = -(Sx+Sy)/2 a²/r² +
(Sx-Sy)/2 (-4a²/r² + 3a⁴/r⁴) cos 2θ and ds_tt = (Sx+Sy)/2 a²/r² - (Sx-Sy)/2
3a⁴/r⁴ cos 2θ; plane strain e_rr = [(1-nu) ds_rr - nu ds_tt] / (2G) and
u_r = integral of e_rr dr vanishing at infinity give the line above. With
compressive far-field stresses (Sx, Sy < 0) u_r < 0: the wall moves in, and the
convergence (positive inward) is -u_r. Equivalently, with p = -Sx, q = -Sy the
compressive magnitudes, the convergence is a²/(4Gr)[(p+q) + (p-q)(4(1-nu) - a²/r²) cos 2θ].
For K0 = nu/(1-nu) = 1/3 (nu = 0.25) the crown's is (2/3) a |Sy| / G and the side walls' is 0.
"""
import numpy as np
import pytest

from _excavation_continuum import reference

# deep circular tunnel, far from every boundary
A, DEPTH, BLOCK, E, NU, RHO, G_ACC = 1.0, 200.0, 400.0, 10e9, 0.25, 2700.0, 9.81
SY0 = -RHO * G_ACC * DEPTH
SX0 = NU / (1.0 - NU) * SY0
SHEAR = E / (2.0 * (1.0 + NU))
AXIS = np.array([0.0, -DEPTH])

# the engineer's scene size: a 5 m tunnel in a 100 m block
SCENE = dict(radius=5.0, depth=50.0, width=100.0, height=100.0, E=10e9, nu=0.25, density=2700.0)


def deep():
    return reference("circle", A, DEPTH, BLOCK, BLOCK, E, NU, RHO, g=G_ACC)


def kirsch_stress(r, theta, sx, sy, a=A):
    """(s_rr, s_tt, s_rt) of Kirsch's solution [Pa]."""
    p, q = 0.5 * (sx + sy), 0.5 * (sx - sy)
    q2, q4 = (a / r) ** 2, (a / r) ** 4
    c, s = np.cos(2 * theta), np.sin(2 * theta)
    return (p * (1 - q2) + q * (1 - 4 * q2 + 3 * q4) * c, p * (1 + q2) - q * (1 + 3 * q4) * c,
            -q * (1 + 2 * q2 - 3 * q4) * s)


def kirsch_ur(r, theta, sx, sy, a=A):
    """Kirsch's excavation displacement, outward positive [m] (module docstring)."""
    return a * a / (4 * SHEAR * r) * ((sx + sy) + (sx - sy) * (4 * (1 - NU) - a * a / r ** 2) * np.cos(2 * theta))


def polar(s, theta):
    """(s_rr, s_tt) of (n, 3) Cartesian stresses at angle theta."""
    c, n = np.cos(theta), np.sin(theta)
    srr = s[:, 0] * c * c + s[:, 1] * n * n + 2 * s[:, 2] * c * n
    stt = s[:, 0] * n * n + s[:, 1] * c * c - 2 * s[:, 2] * c * n
    return srr, stt


def test_the_virgin_field_at_the_axis_is_the_k0_column():
    """syy = -rho g depth, sxx = nu/(1-nu) syy at the axis, sxy = 0.

    Measured: relative errors 2e-12 (syy) and 4e-12 (sxx), |sxy| 1e-12 |syy|. The
    block's virgin state (u_x = 0, u_y quadratic) lies in the P2 space, so the
    solve is exact to round-off; the 0.5 % tolerance is the brief's.
    """
    ref = deep()
    s = ref.stress_virgin(AXIS)[0]
    assert s[1] == pytest.approx(SY0, rel=5e-3)
    assert s[0] == pytest.approx(SX0, rel=5e-3)
    assert abs(s[2]) < 5e-3 * abs(SY0)
    # the whole column, not only the axis: two depths and an off-axis point
    pts = np.array([[0.0, -50.0], [120.0, -300.0], [-150.0, -DEPTH]])
    sv = ref.stress_virgin(pts)
    syy = -RHO * G_ACC * (-pts[:, 1])
    assert np.allclose(sv[:, 1], syy, rtol=1e-6)
    assert np.allclose(sv[:, 0], NU / (1 - NU) * syy, rtol=1e-6)


def test_the_excavated_stresses_match_kirsch_on_both_axes():
    """Hoop and radial stress at r = 1.1a ... 3a on the four half axes against Kirsch for (sxx0, syy0).

    Measured (P2, h_wall = a/20 = 0.05 m, h_far = 26.7 m, 7364 triangles):
    max |FE - Kirsch| / |syy0| = 0.33 % on the horizontal axis, 1.23 % above and
    1.48 % below the axis. The vertical excess is the gravity gradient: Kirsch
    takes the far field uniform, but the virgin stress changes by rho g dy, so at
    3a above/below the axis syy differs from syy0 by 3a/depth = 1.5 % of |syy0|
    (sxx by K0 times that). Taking the virgin stress at the sample point plus the
    Kirsch perturbation for the axis values removes it, leaving 0.50 %: the
    order of the perturbation of the gradient's own wall traction, rho g a = a/depth
    |syy0| = 0.5 %, plus the P2 point error (it oscillates element to element,
    ~0.3 % of |syy0| where the hoop stress is 2.2 |syy0|, at r = 1.1a on the horizontal axis).
    """
    ref = deep()
    r = np.linspace(1.1, 3.0, 20) * A
    plain, corrected = [], []
    for theta in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi):
        pts = AXIS + np.column_stack([r * np.cos(theta), r * np.sin(theta)])
        srr, stt = polar(ref.stress_excavated(pts), theta)
        krr, ktt, _ = kirsch_stress(r, theta, SX0, SY0)
        vrr, vtt = polar(ref.stress_virgin(pts), theta)          # the virgin stress at each point
        urr, utt = polar(np.array([[SX0, SY0, 0.0]]), theta)      # ... and at the axis
        plain.append(max(np.abs(srr - krr).max(), np.abs(stt - ktt).max()) / abs(SY0))
        corrected.append(max(np.abs(srr - (krr + vrr - urr)).max(),
                             np.abs(stt - (ktt + vtt - utt)).max()) / abs(SY0))
    assert max(plain) < 0.02, plain
    assert max(corrected) < 0.01, corrected
    assert max(plain[0], plain[2]) < 0.01, plain       # no gradient along the horizontal axis


def test_the_wall_convergences_match_kirsch():
    """Crown, invert and side-wall convergence against Kirsch's u_r at r = a.

    Kirsch: crown = invert = (2/3) a |syy0| / G = 8.829e-4 m, side walls 0 (K0 = 1/3, nu = 0.25).
    Measured: crown 8.741e-4 m (-1.00 % of Kirsch's crown), invert 8.911e-4 m
    (+0.93 %), side walls -7.5e-8 m (-0.008 %). The crown/invert split is the
    gravity gradient again: the wall tractions the excavation removes are not
    self-equilibrated, their resultant is the core's weight pi a² rho g acting up
    on the rock, which lifts the opening by (invert - crown)/2 = 8.5e-6 m (a 2D
    Kelvin force in a block 200 m deep predicts ~1e-5 m). It cancels in the
    vertical diameter change crown + invert, which matches Kirsch's to 0.03 %.
    """
    ref = deep()
    c = ref.convergence()
    kirsch = {"crown": -kirsch_ur(A, 0.5 * np.pi, SX0, SY0), "invert": -kirsch_ur(A, -0.5 * np.pi, SX0, SY0),
              "left": -kirsch_ur(A, np.pi, SX0, SY0), "right": -kirsch_ur(A, 0.0, SX0, SY0)}
    assert kirsch["crown"] == pytest.approx(2.0 / 3.0 * A * abs(SY0) / SHEAR)
    scale = kirsch["crown"]
    for k in kirsch:
        assert abs(c[k] - kirsch[k]) < 0.03 * scale, (k, c[k], kirsch[k])
    assert c["crown"] + c["invert"] == pytest.approx(2.0 * scale, rel=5e-3)
    assert c["left"] == pytest.approx(c["right"], rel=1e-6, abs=1e-9 * scale)
    # the convergence is the radial component of the excavation displacement, inward positive
    du = ref.excavation_displacement(ref.wall_points["crown"])[0]
    assert c["crown"] == pytest.approx(-du[1]) and abs(du[0]) < 1e-9 * scale


def horseshoe(**kw):
    return reference("horseshoe", **{**SCENE, **kw})


def test_a_horseshoe_is_symmetric_and_converges_inward():
    """Left = right convergence, crown (and invert) inward.

    Measured (5 m horseshoe, 50 m deep, 100 m block): crown 1.119e-3 m, invert
    1.450e-3 m, side walls 1.736e-4 m (radial, towards the axis) / 1.768e-4 m
    (wall normal); |left - right| / left = 2e-13 (the mesh is a mirror image about
    x = 0). Build time 0.6 s (5484 triangles).
    """
    ref = horseshoe()
    for direction in ("radial", "normal"):
        c = ref.convergence(direction)
        assert c["left"] > 0.0
        assert abs(c["left"] - c["right"]) <= 1e-6 * abs(c["left"]), c
        assert c["crown"] > 0.0 and c["invert"] > 0.0, c
    assert ref.convergence("normal")["crown"] == ref.convergence("radial")["crown"]
    assert ref.seconds < 20.0
    # the whole displacement field is mirror-symmetric, not just the four points
    pts = np.array([[7.0, -44.0], [5.5, -52.0], [12.0, -60.0]])
    du, dv = ref.excavation_displacement(pts), ref.excavation_displacement(pts * [-1.0, 1.0])
    assert np.allclose(du * [-1.0, 1.0], dv, rtol=0.0, atol=1e-9 * np.abs(du).max())


def _wall_samples(radius, wall, yc, gap):
    """Points ``gap`` outside a horseshoe's wall (in the rock), with the wall's outward (into rock) normal,
    away from the invert corners (re-entrant corners of the rock: singular stress)."""
    th = np.radians(np.linspace(5.0, 175.0, 35))
    roof = np.column_stack([(radius + gap) * np.cos(th), yc + (radius + gap) * np.sin(th)])
    n_roof = np.column_stack([np.cos(th), np.sin(th)])
    ys = yc - wall * np.linspace(0.0, 0.8, 17)
    walls = np.vstack([np.column_stack([np.full_like(ys, radius + gap), ys]),
                       np.column_stack([np.full_like(ys, -radius - gap), ys])])
    n_walls = np.vstack([np.tile([1.0, 0.0], (17, 1)), np.tile([-1.0, 0.0], (17, 1))])
    xs = radius * np.linspace(-0.8, 0.8, 33)
    inv = np.column_stack([xs, np.full_like(xs, yc - wall - gap)])
    n_inv = np.tile([0.0, -1.0], (33, 1))
    return np.vstack([roof, walls, inv]), np.vstack([n_roof, n_walls, n_inv])


def test_a_horseshoe_wall_is_traction_free():
    """Normal and shear traction h_wall/10 inside the rock, relative to |syy0| at the axis.

    Sampled on the roof (5-175 deg), the side walls (springline to 0.8 wall_height)
    and the invert (|x| <= 0.8 radius); the invert corners are re-entrant corners
    of the rock, where the stress is singular. Measured: max |t_n| = 1.4 % (roof),
    0.6 % (walls), 0.2 % (invert) of |syy0|; max |t_s| = 4.1 % (walls, next to a
    corner), 1.3 % (roof); both halve with h_wall. The hoop stress there reaches
    2.2 |syy0|. In the virgin solve the same points carry |t_n| ~ 0.3-1.1 |syy0|.
    """
    ref = horseshoe()
    yc, sy0 = -SCENE["depth"], -SCENE["density"] * 9.81 * SCENE["depth"]
    pts, n = _wall_samples(SCENE["radius"], ref.wall_height, yc, ref.h_wall / 10.0)

    def tractions(s):
        tx = s[:, 0] * n[:, 0] + s[:, 2] * n[:, 1]
        ty = s[:, 2] * n[:, 0] + s[:, 1] * n[:, 1]
        return tx * n[:, 0] + ty * n[:, 1], -tx * n[:, 1] + ty * n[:, 0]

    tn, ts = tractions(ref.stress_excavated(pts))
    assert np.abs(tn).max() < 0.03 * abs(sy0)
    assert np.abs(ts).max() < 0.06 * abs(sy0)
    tn_virgin, _ = tractions(ref.stress_virgin(pts))
    assert np.abs(tn_virgin).min() > 0.25 * abs(sy0)      # the virgin wall is loaded: the check is not vacuous


@pytest.mark.parametrize("shape", ["circle", "horseshoe"])
def test_halving_h_wall_changes_the_wall_convergences_by_less_than_1_percent(shape):
    """The 5 m tunnel in the 100 m block at h_wall = radius/20 and radius/40.

    Measured relative changes: circle crown 0.022 %, invert 0.022 %, side walls
    1.7 % of their own tiny value (5.6e-6 m, 0.5 % of the crown's) = 0.009 % of
    the crown's; horseshoe crown 0.034 %, invert 0.060 %, side walls 0.23 %.
    Build times 0.5-0.6 s and 1.3 s (circle: 5100 and 9314 triangles; horseshoe: 5484 and 10314).
    """
    coarse = reference(shape, **SCENE)
    fine = reference(shape, **SCENE, h_wall=coarse.h_wall / 2.0)
    assert fine.h_wall == coarse.h_wall / 2.0 and fine.n_triangles_virgin > coarse.n_triangles_virgin
    a, b = coarse.convergence(), fine.convergence()
    for k in a:
        scale = max(abs(a[k]), 0.1 * abs(a["crown"]))     # a near-zero value is measured against the crown's
        assert abs(b[k] - a[k]) < 0.01 * scale, (k, a[k], b[k])
    assert coarse.seconds < 20.0 and fine.seconds < 20.0


def test_points_in_the_opening_are_refused_and_bad_arguments_named():
    ref = horseshoe()
    with pytest.raises(ValueError, match="outside this mesh"):
        ref.stress_excavated([[0.0, -SCENE["depth"]]])
    with pytest.raises(ValueError, match="outside this mesh"):
        ref.excavation_displacement([[0.0, -SCENE["depth"] - 1.0]])
    assert ref.stress_virgin([[0.0, -SCENE["depth"]]]).shape == (1, 3)     # the intact block holds it
    with pytest.raises(ValueError, match="shape"):
        reference("square", **SCENE)
    with pytest.raises(ValueError, match="inside the block"):
        reference("circle", **{**SCENE, "depth": 4.0})
    with pytest.raises(ValueError, match="direction"):
        ref.convergence("vertical")
    assert reference("horseshoe", **SCENE) is ref                          # cached per arguments
