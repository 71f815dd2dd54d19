"""numba kernels against their pure-numpy references, and thread-count independence."""
import json
import os
import subprocess
import sys

import numpy as np

import dem
from dem import kernels
from dem.lattice import jittered_polydisperse
from dem.neighbours import pairs_within_gap, pairs_within_gap_reference


def random_state(n=400, seed=3):
    rng = np.random.default_rng(seed)
    x, r = jittered_polydisperse(n, 0.01, spread=0.3, jitter=0.05, seed=seed)
    a = dem.Assembly.from_discs(x, r, 2700.0, gravity=(0.0, -9.81))
    dem.bond(a, 0.2 * r.min())
    solver = dem.ExplicitSolver(a, dem.ContactLaw(1e9, 3e8, friction=0.4, tensile_strength=1.5e4,
                                                  shear_strength=1e4), dem.Damping(0.3, 0.2, 0.5, 0.4))
    a.v[:] = rng.normal(0, 1e-3, (n, 2))
    a.omega[:] = rng.normal(0, 0.1, n)
    a.ut[:] = rng.normal(0, 1e-6, a.n_pairs)
    # a mix of pair states: bonds, broken bonds, contacts; overlap some pairs
    a.state[rng.random(a.n_pairs) < 0.3] = dem.BROKEN
    a.state[rng.random(a.n_pairs) < 0.1] = dem.CONTACT
    a.g0[:] += rng.normal(0, 1e-5, a.n_pairs)
    a.kinematic[rng.random(n) < 0.1] = True
    a.v_prescribed[a.kinematic] = rng.normal(0, 1e-3, (a.kinematic.sum(), 2))
    a.rot_fixed[rng.random(n) < 0.1] = True
    a.f_ext[:] = rng.normal(0, 1.0, (n, 2))
    a.t_ext[:] = rng.normal(0, 0.01, n)
    return a, solver


def test_pair_forces_kernel_matches_reference():
    a, s = random_state()
    law = s.law
    outs = []
    for fn in (kernels.pair_forces, kernels.pair_forces_reference):
        ut, st, f = a.ut.copy(), a.state.copy(), np.zeros((a.n_pairs, 4))
        fn(a.x, a.v, a.omega, a.r, a.pi, a.pj, a.g0, ut, st, s.sm, s.cfn, s.cft, law.kn, law.kt,
           law.friction, law.tensile_strength, law.shear_strength, 1e-5, f)
        outs.append((ut, st, f))
    (u1, s1, f1), (u2, s2, f2) = outs
    np.testing.assert_array_equal(s1, s2)
    assert (s1 == dem.BROKEN).sum() > (a.state == dem.BROKEN).sum()     # some bonds broke now
    np.testing.assert_allclose(u1, u2, rtol=1e-12, atol=1e-12 * np.abs(u2).max())
    np.testing.assert_allclose(f1, f2, rtol=1e-12, atol=1e-12 * np.abs(f2).max())
    assert np.count_nonzero(f1[:, 0]) > 0.1 * a.n_pairs


def test_integrate_kernel_matches_reference():
    a, s = random_state()
    rng = np.random.default_rng(5)
    fpair = rng.normal(0, 10.0, (a.n_pairs, 4))
    res = []
    for use_kernel in (True, False):
        st = {k: getattr(a, k).copy() for k in ("x", "v", "omega", "theta", "force", "torque",
                                                 "reaction", "reaction_moment")}
        common = (a.mass, a.inertia, fpair)
        tail = (a.f_ext, a.t_ext, 0.0, -9.81, a.kinematic, a.v_prescribed, a.rot_fixed, 0.3, 0.2, 1e-5,
                st["force"], st["torque"], st["reaction"], st["reaction_moment"])
        if use_kernel:
            kernels.integrate(st["x"], st["v"], st["omega"], st["theta"], *common, s.ptr, s.ent,
                              *tail, a.x.copy(), 1.0, True, True)
        else:
            kernels.integrate_reference(st["x"], st["v"], st["omega"], st["theta"], *common, a.pi, a.pj,
                                        *tail)
        res.append(st)
    for k in res[0]:
        ref = res[1][k]
        np.testing.assert_allclose(res[0][k], ref, rtol=1e-12, atol=1e-12 * max(np.abs(ref).max(), 1e-300),
                                   err_msg=k)


def test_neighbour_search_matches_brute_force():
    x, r = jittered_polydisperse(700, 0.01, spread=0.5, jitter=0.1, seed=11)
    for gap in (0.0, 0.002, 0.01):
        got = pairs_within_gap(x, r, gap)
        ref = pairs_within_gap_reference(x, r, gap)
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
        np.testing.assert_allclose(got[2], ref[2], rtol=0, atol=1e-15)


_SCRIPT = r"""
import json, sys, numba, numpy as np
numba.set_num_threads(int(sys.argv[1]))
import dem
from dem.lattice import jittered_polydisperse
x, r = jittered_polydisperse(3000, 0.01, seed=2)
a = dem.Assembly.from_discs(x, r, 2700.0, gravity=(0, -9.81))
dem.bond(a, 0.2 * r.min())
a.fix(a.x[:, 1] < a.x[:, 1].min() + 0.005)
s = dem.ExplicitSolver(a, dem.ContactLaw(1e9, 3e8), dem.Damping(0.4, 0.4, 0.8, 0.8))
s.run(300)
from dem.packing import pack
px, pr = pack([np.array([[0, 0], [0.3, 0], [0.3, 0.2], [0, 0.2]], float)], 0.006, 0.25, seed=4)
import hashlib
digest = hashlib.sha256(a.x.tobytes() + a.v.tobytes() + a.omega.tobytes() + a.ut.tobytes()
                        + px.tobytes() + pr.tobytes()).hexdigest()
print(json.dumps({"threads": numba.get_num_threads(), "digest": digest}))
"""


def test_results_bit_identical_on_one_and_two_threads():
    """A DEM run and a packing (neighbour search, LSQR) give the same bits on 1 and 2 threads."""
    out = []
    for threads in (1, 2):
        env = dict(os.environ, NUMBA_NUM_THREADS="2")
        p = subprocess.run([sys.executable, "-c", _SCRIPT, str(threads)], capture_output=True, text=True,
                           env=env, check=True)
        out.append(json.loads(p.stdout.strip().splitlines()[-1]))
    assert out[0]["threads"] == 1 and out[1]["threads"] == 2
    assert out[0]["digest"] == out[1]["digest"]


def test_micro_stress_of_some_particles_equals_their_rows_of_all():
    x, r = jittered_polydisperse(600, 0.01, seed=4)
    a = dem.Assembly.from_discs(x, r, 2700.0, gravity=(0, -9.81))
    dem.bond(a, 0.2 * r.min())
    a.fix(a.x[:, 1] < a.x[:, 1].min() + 0.015)
    s = dem.ExplicitSolver(a, dem.ContactLaw(1e9, 3e8), dem.Damping(0.4, 0.4, 0.8, 0.8))
    s.run(200)
    ids = np.array([3, 17, 250, 599, 3])
    for corrected in (False, True):
        assert np.array_equal(s.micro_stress(corrected, ids=ids), s.micro_stress(corrected)[ids])
