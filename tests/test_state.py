"""The installed state continues exactly: every strategy, read back from state.npz, stays where it was.

For static, A, B and auto, with a uniform anisotropic tensor (sxy != 0) and
with a gravity field: ``load_state(out).solver()`` starts in equilibrium (the
unbalanced-force ratio at the first step at most 1e-5), and 3 000 further
steps change no particle's micro stress by more than 0.5 % of the target's
norm (rms) and the means by at most 0.05 %. The state file is checked array
by array, and ``Assembly.subset`` against an assembly built directly.
"""
import tomllib

import numpy as np
import pytest

import dem
from coupling import load_state, run_scene
from coupling.physics.state import StateError
from dem.stress import voigt

from _scenes import SMALL_RUN

UNIFORM = tomllib.loads(SMALL_RUN.format(nu=0.19))
UNIFORM["virgin_stress"]["sxy"] = 1.0e6                    # a rotated tensor: sxy != 0
GRAVITY = {"name": "geo", "material": {"E": 1e10, "nu": 0.2, "density": 2600.0},
           "virgin_stress": {"kind": "geostatic", "K0": 0.6},
           "domain": {"polygon": [[-1, -7], [1, -7], [1, -3], [-1, -3]], "fixed_point": [0, -5]},
           "particles": {"mean_radius": 0.045}}


def _norm(s):
    return float(np.sqrt(s[..., 0] ** 2 + s[..., 1] ** 2 + 2 * s[..., 2] ** 2))


@pytest.mark.parametrize("field", ["uniform", "gravity"])
@pytest.mark.parametrize("strategy", ["static", "A", "B", "auto"])
def test_every_strategy_continues_where_it_was_installed(tmp_path, strategy, field):
    scene = dict(UNIFORM if field == "uniform" else GRAVITY)
    scene["install"] = {"strategy": strategy, "calibrate": False}
    scene["contact"] = {"kn": 12.5e9 if field == "uniform" else 8.0e9, "kt_kn": 0.24}
    scene["damping"] = {"alpha": 0.7, "xi": 0.1}
    res = run_scene(scene, out=tmp_path / "out", progress=False)
    state = load_state(tmp_path / "out")
    assert state.assembly.n == res.report["n_particles"] == res.state.assembly.n
    assert state.strategy == res.report["strategy"] and (field == "gravity") == bool(state.assembly.gravity[1])
    solver = state.solver()
    before = voigt(solver.micro_stress())
    solver.run(1)
    assert solver.unbalanced_ratio() <= 1e-5
    solver.run(2999)
    change = voigt(solver.micro_stress()) - before
    size = _norm(state.target.mean(axis=0))
    assert np.sqrt(np.mean(np.sum(change[:, :2] ** 2, axis=1) + 2 * change[:, 2] ** 2)) <= 0.005 * size
    assert np.abs(change.mean(axis=0)).max() <= 0.0005 * size


def test_the_state_file_holds_the_run_exactly(tmp_path):
    scene = dict(UNIFORM, install={"strategy": "A", "calibrate": False}, contact={"kn": 12.5e9, "kt_kn": 0.24},
                 damping={"alpha": 0.7, "xi": 0.1})
    res = run_scene(scene, out=tmp_path / "out", progress=False)
    back = load_state(tmp_path / "out")
    for name in ("x", "r", "mass", "v", "omega", "theta", "pi", "pj", "g0", "ut", "state", "kinematic",
                 "rot_fixed", "reaction"):
        np.testing.assert_array_equal(getattr(back.assembly, name), getattr(res.state.assembly, name), err_msg=name)
    assert back.law == res.state.law and back.damping == res.state.damping and back.dt == res.state.dt
    assert back.moved and np.array_equal(back.boundary, res.state.boundary)
    # the continued explicit run is bit for bit the run that would have gone on
    a, b = back.solver(copy=True), res.state.solver(copy=True)
    a.run(200)
    b.run(200)
    np.testing.assert_array_equal(a.a.x, b.a.x)


def test_the_static_state_is_the_explicit_law_s_own_equilibrium(tmp_path):
    """The static strategy's state, Newton-corrected to the geometrically exact bonds, is the state A relaxes to
    (to the relaxation's own tolerance, not the 4e-4 of a linearised solve)."""
    scene = dict(UNIFORM, contact={"kn": 12.5e9, "kt_kn": 0.24}, damping={"alpha": 0.7, "xi": 0.1})
    out = {}
    for s in ("static", "A"):
        out[s] = run_scene(dict(scene, install={"strategy": s, "calibrate": False}), out=tmp_path / s,
                           progress=False).report
    a, s = (np.array([out[k]["averaged"][c]["mean"] for c in ("sxx", "syy", "sxy")]) for k in ("A", "static"))
    assert np.abs(a - s).max() <= 2e-5 * _norm(a)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    out = tmp_path_factory.mktemp("state") / "out"
    scene = dict(UNIFORM, install={"strategy": "static", "calibrate": False}, contact={"kn": 12.5e9, "kt_kn": 0.24})
    run_scene(scene, out=out, progress=False)
    return out


def _rewrite(folder, dst, **change):
    with np.load(folder / "state.npz") as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    dst.mkdir()
    np.savez(dst / "state.npz", **arrays)
    return dst


@pytest.mark.parametrize("change, words", [
    ({"schema": np.array("insitu.state/0")}, "schema"),
    ({"ut": None}, "ut: missing"),
    ({"target": np.zeros((3, 3))}, "target: expected shape"),
    ({"loops": np.full((4, 2), np.nan)}, "loops"),
    ({"solver": np.array([0.0, 0.0, 0.0])}, "time step"),
    ({"r": np.zeros(628)}, "r"),
])
def test_a_damaged_state_is_refused_naming_the_file_and_the_key(saved, tmp_path, change, words):
    bad = _rewrite(saved, tmp_path / "bad", **change)
    with pytest.raises(StateError) as e:
        load_state(bad)
    assert "state.npz" in str(e.value) and words in str(e.value), str(e.value)


@pytest.mark.parametrize("content", [b"", b"not a zip", b"PK\x03\x04" + b"\x00" * 30])
def test_a_state_file_that_is_not_one_is_refused(tmp_path, content):
    (tmp_path / "state.npz").write_bytes(content)
    with pytest.raises(StateError, match="state.npz"):
        load_state(tmp_path)
    with pytest.raises(StateError, match="no such file"):
        load_state(tmp_path / "nowhere")


def test_subset_is_the_assembly_built_from_the_kept_discs():
    from dem.lattice import jittered_polydisperse
    x, r = jittered_polydisperse(400, mean_radius=0.01, seed=4)
    whole = dem.Assembly.from_discs(x, r, 2700.0, gravity=(0.0, -9.81))
    dem.bond(whole, 0.2 * r.min())
    rng = np.random.default_rng(5)
    whole.ut = rng.normal(0.0, 1e-7, whole.n_pairs)
    whole.state[rng.random(whole.n_pairs) < 0.1] = dem.BROKEN
    whole.fix(x[:, 1] < x[:, 1].min() + 0.02, rotation=True)
    whole.reaction[:] = rng.normal(size=(whole.n, 2))
    gone = rng.choice(whole.n, 40, replace=False)
    part = whole.remove(gone)
    keep = np.setdiff1d(np.arange(whole.n), gone)
    direct = dem.Assembly.from_discs(x[keep], r[keep], 2700.0, gravity=(0.0, -9.81))
    dem.bond(direct, 0.2 * r.min())
    np.testing.assert_array_equal(part.pi, direct.pi)
    np.testing.assert_array_equal(part.pj, direct.pj)
    np.testing.assert_array_equal(part.g0, direct.g0)
    np.testing.assert_array_equal(part.x, direct.x)
    # the pair states and springs follow their pairs; the constraints and reactions their particles
    key = {(int(keep[i]), int(keep[j])): k for k, (i, j) in enumerate(zip(part.pi, part.pj))}
    for k, (i, j) in enumerate(zip(whole.pi, whole.pj)):
        if (int(i), int(j)) in key:
            q = key[(int(i), int(j))]
            assert part.ut[q] == whole.ut[k] and part.state[q] == whole.state[k]
    np.testing.assert_array_equal(part.kinematic, whole.kinematic[keep])
    np.testing.assert_array_equal(part.reaction, whole.reaction[keep])
    part.validate()
    # a permutation keeps every pair, ends swapped where needed, and the forces with them
    perm = rng.permutation(whole.n)
    shuffled = whole.subset(perm)
    assert shuffled.n_pairs == whole.n_pairs and np.all(shuffled.pi < shuffled.pj)
    law = dem.ContactLaw(1e9, 2e8)
    from dem.solver import resultants
    np.testing.assert_allclose(resultants(shuffled, law), resultants(whole, law)[perm], rtol=1e-12, atol=1e-9)
