"""Faults: corrupt inputs, NaN in the state, signals and full disks mid-run, scenes too large for the machine.

Each case checks the promise of README "Reliability": exit 2 naming the file
(and line or group) for bad input, exit 4 naming the particle or bond for a
non-finite state, an output folder that holds the previous complete results
or the new complete results and nothing in between, and a refusal with the
estimate before any memory is taken.
"""
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import dem
from dem.lattice import jittered_polydisperse

from _scenes import SMALL_RUN

#: fixed micro-parameters: the packings of seeds 1 and 2 (630 discs) read 0.9 % and 2.4 % off with them
SCENE = SMALL_RUN.format(nu=0.19) + """seed = {seed}
[install]
strategy = "A"
calibrate = false
accuracy = 0.03
[contact]
kn = 12.5e9
kt_kn = 0.24
"""


def insitu(*args, **kw):
    return subprocess.run([sys.executable, "-m", "coupling", *args], capture_output=True, text=True, **kw)


def command(*args, setup=""):
    """``python -c`` running ``insitu ARGS`` after ``setup`` in the child itself (no preexec_fn: the
    test process has numba's threads, and a fork between threads may deadlock before exec).

    The child restores Python's Ctrl-C handler: a shell's background job inherits SIGINT ignored.
    """
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            f"{setup}; sys.argv = ['insitu', *{list(args)!r}]; runpy.run_module('coupling', run_name='__main__')")
    return [sys.executable, "-c", code]


def one_message(err):
    """The last stderr line, after asserting it is the only message (progress lines aside) and no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("insitu: ")]
    assert len(lines) == 1, err
    return lines[0]


def digest(folder):
    """{file name: sha256} of every file in the folder (hidden ones too)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


# ----------------------------------------------------------------- corrupt inputs
FARFIELD_ROCK = """
[material]
E = 1e10
nu = 0.2
density = 2600.0
[virgin_stress]
kind = "farfield"
"""
MSH_SCENE = FARFIELD_ROCK + """
[farfield]
mesh = "{mesh}"
[particles]
mean_radius = 0.05
"""


@pytest.mark.parametrize("content, words", [
    (b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 4 1 4\n2 1 0 4\n", ["mesh.msh"]),     # truncated
    (bytes(random.Random(3).getrandbits(8) for _ in range(4096)), ["mesh.msh"]),            # binary garbage
    (b"", ["mesh.msh"]),                                                                     # empty
])
def test_a_corrupt_mesh_is_refused_naming_the_file(tmp_path, content, words):
    (tmp_path / "mesh.msh").write_bytes(content)
    scene = tmp_path / "scene.toml"
    scene.write_text(MSH_SCENE.format(mesh="mesh.msh"))
    for command in ("check", "run"):
        p = insitu(command, str(scene), "--out", str(tmp_path / "out")) if command == "run" else \
            insitu(command, str(scene))
        assert p.returncode == 2, (command, p.stderr)
        line = one_message(p.stderr)
        assert all(w in line for w in words), line
    assert not (tmp_path / "out").exists()


def test_a_mesh_without_triangles_is_refused_naming_the_file(tmp_path):
    import meshio
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    meshio.write(tmp_path / "lines.msh", meshio.Mesh(pts, [("line", np.array([[0, 1], [1, 2]]))]),
                 file_format="gmsh22", binary=False)
    scene = tmp_path / "scene.toml"
    scene.write_text(MSH_SCENE.format(mesh="lines.msh"))
    p = insitu("check", str(scene))
    assert p.returncode == 2
    line = one_message(p.stderr)
    assert "lines.msh" in line and "triangle" in line, line


def test_a_mesh_without_the_dem_group_is_refused_naming_file_and_group(tmp_path):
    from fem import tunnel_mesh
    tunnel_mesh(tmp_path / "tunnel.msh", width=30.0, height=30.0, depth=15.0, radius=1.0, ring=0.6)
    scene = tmp_path / "scene.toml"
    text = MSH_SCENE.format(mesh="tunnel.msh").replace('mesh = "tunnel.msh"', 'mesh = "tunnel.msh"\ndem_group = "zone"')
    scene.write_text(text)
    p = insitu("check", str(scene))
    assert p.returncode == 2
    line = one_message(p.stderr)
    assert "tunnel.msh" in line and "'zone'" in line, line


POINTS_SCENE = FARFIELD_ROCK + """
[farfield]
points = "stress.csv"
[domain]
polygon = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
[particles]
mean_radius = 0.02
"""
GRID = "\n".join(f"{x},{y},-1e6,-2e6,0" for x in (-1, 0, 1) for y in (-1, 0, 1))


@pytest.mark.parametrize("csv, words", [
    ("x,y,sxx,syy\n" + GRID, ["stress.csv", "line 1", "sxy"]),                       # a missing column
    ("x,y,sxx,syy,sxy\n" + GRID + "\n2,2,nan,-2e6,0", ["stress.csv", "line 11", "sxx", "finite"]),
    ("x,y,sxx,syy,sxy\n" + GRID + "\n2,2,-1e6,abc,0", ["stress.csv", "line 11", "syy", "number"]),
    ("x,y,sxx,syy,sxy\n-1,-1,-1e6\n" + GRID, ["stress.csv", "line 2", "3 values"]),
    ("", ["stress.csv", "empty"]),
])
def test_a_corrupt_stress_points_file_is_refused_naming_file_and_line(tmp_path, csv, words):
    (tmp_path / "stress.csv").write_text(csv)
    scene = tmp_path / "scene.toml"
    scene.write_text(POINTS_SCENE)
    p = insitu("check", str(scene))
    assert p.returncode == 2, p.stderr
    line = one_message(p.stderr)
    assert all(w in line for w in words), line


def test_a_binary_stress_points_file_is_refused(tmp_path):
    (tmp_path / "stress.csv").write_bytes(b"\xff\xfe\x00garbage\x80\x81")
    scene = tmp_path / "scene.toml"
    scene.write_text(POINTS_SCENE)
    p = insitu("check", str(scene))
    assert p.returncode == 2
    assert "stress.csv" in one_message(p.stderr)


# ----------------------------------------------------------------- numerical faults
def _bonded(n=300, seed=2):
    x, r = jittered_polydisperse(n, 0.01, seed=seed)
    a = dem.Assembly.from_discs(x, r, 2700.0)
    dem.bond(a, 0.2 * r.min())
    a.v[:] = np.random.default_rng(seed).normal(0.0, 1e-3, a.v.shape)    # something moving
    return a


def _inject(monkeypatch, s, at_call, where, index):
    """Make the kernels put a NaN into ``s.a.<where>[index]`` half-way through their ``at_call``-th chunk."""
    from dem import kernels, solver
    real = kernels.run_steps
    calls = {"n": 0, "step": None}

    def run_steps(nsteps, *args):
        calls["n"] += 1
        if calls["n"] != at_call or nsteps < 2:
            return real(nsteps, *args)
        half = nsteps // 2
        done = real(half, *args)
        if done < half:                      # stopped for a neighbour rebuild: inject on the next call
            calls["n"] -= 1
            return done
        getattr(s.a, where)[index] = np.nan
        calls["step"] = s.steps + done
        return done + real(nsteps - half, *args)

    monkeypatch.setattr(solver.kernels, "run_steps", run_steps)
    return calls


@pytest.mark.parametrize("where, index, words", [
    ("x", 123, ["particle"]), ("v", 7, ["particle"]), ("omega", 250, ["particle"]),
    ("ut", 40, ["pair", "bond between particles"]),
])
def test_a_nan_anywhere_stops_the_run_within_one_monitor_interval(monkeypatch, where, index, words):
    a = _bonded()
    s = dem.ExplicitSolver(a, dem.ContactLaw(1e10, 2e9), dem.Damping(0.1, 0.1, 0.1, 0.1))
    calls = _inject(monkeypatch, s, 3, where, index)
    with pytest.raises(dem.InstabilityError) as e:
        s.run(2000, monitor_every=100)
    assert calls["step"] is not None
    assert s.steps - calls["step"] <= dem.solver.CHECK_EVERY          # caught at the next check
    msg = str(e.value)
    assert "non-finite" in msg and all(w in msg for w in words), msg
    assert f"step {s.steps}" in msg


def test_a_nan_during_a_run_exits_4_naming_the_particle(tmp_path, monkeypatch, capsys):
    from coupling import cli
    scene = tmp_path / "small.toml"
    scene.write_text(SCENE.format(seed=1))
    from dem import kernels, solver
    real = kernels.run_steps
    calls = {"n": 0}

    def run_steps(nsteps, x, *args):
        calls["n"] += 1
        if calls["n"] == 5:
            x[17] = np.nan
        return real(nsteps, x, *args)
    monkeypatch.setattr(solver.kernels, "run_steps", run_steps)
    rc = cli.main(["run", str(scene), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 4, err
    line = one_message(err)
    assert "numerical instability" in line and "non-finite" in line and "particle" in line, line
    assert not (tmp_path / "out").exists()                    # nothing that looks like results


# ----------------------------------------------------------------- resources
def test_a_scene_beyond_the_machine_memory_is_refused_with_the_estimate(tmp_path):
    from coupling.scene.plan import memory_estimate, memory_needed
    from coupling.scene import SceneError, domain_loops, load_scene
    scene = tmp_path / "huge.toml"
    scene.write_text(SCENE.format(seed=1).replace("mean_radius = 0.0406", "mean_radius = 0.00002"))
    sc = load_scene(scene)
    n, need = memory_estimate(sc, 4.0)
    assert need > 100 * 2**30                   # ~1e10 discs: far beyond any machine running the tests
    with pytest.raises(SceneError, match="particles.mean_radius"):
        memory_needed(sc, domain_loops(sc), need / 2)
    memory_needed(sc, domain_loops(sc), need * 2)          # the same scene fits a larger machine
    for args in (("check", str(scene)), ("check", "--quick", str(scene)), ("pack", str(scene)),
                 ("run", str(scene), "--out", str(tmp_path / "out"))):
        p = insitu(*args)
        assert p.returncode == 2, (args, p.stderr)
        line = one_message(p.stderr)
        assert "particles.mean_radius" in line and "GB" in line and "available" in line, line
    assert not (tmp_path / "out").exists()


def test_memory_estimate_is_close_to_what_a_packing_takes():
    """The estimate's disc count against a real packing of the paper's square (the bytes follow from it)."""
    from coupling.scene.plan import memory_estimate
    from coupling.physics.zone import prepare_zone
    from coupling.scene.plan import plan_scene
    from coupling.scene import load_scene
    from coupling.physics.target import build_target
    from pathlib import Path
    sc = load_scene(Path(__file__).parent.parent / "examples" / "paper_square.toml")
    n, _ = memory_estimate(sc, 25.0)
    actual = len(prepare_zone(plan_scene(sc)).r)
    assert abs(n - actual) <= 0.10 * actual


# ----------------------------------------------------------------- output folder under faults
def _complete(folder, reference):
    """True if ``folder`` holds exactly the files of ``reference`` (a complete run of the same scene)
    with the same numbers (report.json timing aside) and every file readable."""
    if sorted(p.name for p in folder.iterdir()) != sorted(reference["names"]):
        return False
    rep = json.loads((folder / "report.json").read_text())
    rep.pop("timing")
    if json.dumps(rep, sort_keys=True) != reference["report"]:
        return False
    for p in folder.iterdir():
        assert p.stat().st_size > 0, p
        if p.suffix in (".vtp", ".vtu", ".pvd"):
            assert p.read_bytes().rstrip().endswith(b"</VTKFile>"), p
        if p.suffix == ".png":
            assert p.read_bytes()[-8:] == b"IEND\xaeB`\x82", p
    return True


def _reference(tmp_path, seed):
    scene = tmp_path / f"seed{seed}.toml"
    scene.write_text(SCENE.format(seed=seed))
    out = tmp_path / f"reference{seed}"
    t0 = time.perf_counter()
    p = insitu("run", str(scene), "--out", str(out))
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "report.json").read_text())
    rep.pop("timing")
    return {"scene": scene, "names": [q.name for q in out.iterdir()], "report": json.dumps(rep, sort_keys=True),
            "seconds": time.perf_counter() - t0}


def test_runs_killed_at_random_moments_leave_previous_or_new_results(tmp_path):
    """SIGINT, SIGTERM and SIGKILL at random times: the folder is one complete result, never a mixture."""
    refs = {seed: _reference(tmp_path, seed) for seed in (1, 2)}
    out = tmp_path / "out"
    assert insitu("run", str(refs[1]["scene"]), "--out", str(out)).returncode == 0
    current = 1
    rng = random.Random(20261215)
    outcomes = {"previous": 0, "new": 0}
    for k in range(12):
        new = 2 if current == 1 else 1
        sig = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)[k % 3]
        before = digest(out)
        p = subprocess.Popen(command("run", str(refs[new]["scene"]), "--out", str(out)),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(rng.uniform(0.3, 1.1) * refs[new]["seconds"])
        p.send_signal(sig)
        _, err = p.communicate(timeout=120)
        assert "Traceback" not in err, err
        if digest(out) == before:
            outcomes["previous"] += 1
        else:
            assert _complete(out, refs[new]), (k, sig, sorted(q.name for q in out.iterdir()))
            outcomes["new"] += 1
            current = new
    assert outcomes["previous"] > 0                     # the random times hit runs before their end
    # a killed run's staging folder is hidden, and the next run clears it
    assert insitu("run", str(refs[1]["scene"]), "--out", str(out)).returncode == 0
    assert _complete(out, refs[1])
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == []


def test_a_signal_at_the_swap_itself_leaves_one_complete_folder(tmp_path, monkeypatch, request):
    """Where the system cannot exchange two folders atomically: SIGINT between the two renames waits."""
    from coupling.report import folder as output
    target = tmp_path / "out"
    with output.output_folder(target) as stage:
        (stage / "a.txt").write_text("previous")
    monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)   # whatever earlier tests left
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, previous))
    real_rename = os.rename
    seen = {}

    def rename(src, dst):
        real_rename(src, dst)
        if not seen:
            seen["between"] = target.exists()
            os.kill(os.getpid(), signal.SIGINT)          # arrives between the two renames
    monkeypatch.setattr(output.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        with output.output_folder(target) as stage:
            (stage / "a.txt").write_text("new")
            (stage / "b.txt").write_text("new")
    assert seen["between"] is False                      # the window exists, and was held shut
    assert sorted(p.name for p in target.iterdir()) == [".insitu-output.json", "a.txt", "b.txt"]
    assert (target / "a.txt").read_text() == "new"


def test_the_swap_is_atomic_where_the_system_can_exchange(tmp_path):
    from coupling.report import folder as output
    if output._renameat2() is None:
        pytest.skip("no renameat2 here (not Linux): the two-rename swap is tested above")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "f").write_text("a")
    (b / "f").write_text("b")
    assert output._exchange(a, b)
    assert (a / "f").read_text() == "b" and (b / "f").read_text() == "a"


def test_a_full_disk_is_reported_and_the_previous_results_stay(tmp_path):
    """A file-size limit makes every write beyond 20 kB fail as a full disk would (VTK included)."""
    scene = tmp_path / "small.toml"
    scene.write_text(SCENE.format(seed=1))
    out = tmp_path / "out"
    assert insitu("run", str(scene), "--out", str(out)).returncode == 0       # also warms numba's cache
    before = digest(out)
    scene.write_text(SCENE.format(seed=2))
    # SIGXFSZ ignored: a failed write (EFBIG), not a killed process
    limited = ("import resource; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
               "resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))")
    p = subprocess.run(command("run", str(scene), "--out", str(out), setup=limited), capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    line = one_message(p.stderr)
    assert str(out) in line and "cannot write the results" in line, line
    assert digest(out) == before
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == []


def test_an_unwritable_output_folder_is_reported(tmp_path):
    scene = tmp_path / "small.toml"
    scene.write_text(SCENE.format(seed=1))
    (tmp_path / "a_file").write_text("not a folder")
    p = insitu("run", str(scene), "--out", str(tmp_path / "a_file" / "out"))
    assert p.returncode == 2
    line = one_message(p.stderr)
    assert "a_file" in line and "cannot create the output folder" in line, line
    if os.geteuid() != 0:                                 # root writes anywhere: chmod cannot stop it
        ro = tmp_path / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        p = insitu("run", str(scene), "--out", str(ro / "out"))
        assert p.returncode == 2 and "readonly" in one_message(p.stderr)
