"""The command line: the benchmark's JSON lines and exit status 2 for bad input."""
import json
import subprocess
import sys

import pytest

from _scenes import SMALL_RUN


def insitu(*args):
    return subprocess.run([sys.executable, "-m", "coupling", *args], capture_output=True, text=True)


def test_bench_dem_prints_one_json_object_per_size():
    p = insitu("bench", "dem", "--sizes", "300,600", "--steps", "150", "--threads", "1")
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert [r["particles"] for r in rows] == [300, 600]
    for r in rows:
        assert set(r) == {"bench", "particles", "bonds", "steps", "seconds", "bond_updates_per_s",
                          "particle_steps_per_s", "threads"}
        assert r["bench"] == "dem" and r["steps"] == 150 and r["threads"] == 1
        # a dense bonded packing: close to three bonds per disc
        assert 2.3 * r["particles"] < r["bonds"] < 3.0 * r["particles"]
        assert abs(r["bond_updates_per_s"] - r["bonds"] * r["steps"] / r["seconds"]) \
            <= 1e-3 * r["bond_updates_per_s"]


def test_bad_input_exits_2_with_one_message():
    for args, key in ((("bench", "dem", "--sizes", "-5"), "--sizes"),
                      (("bench", "dem", "--sizes", "abc"), "--sizes"),
                      (("bench", "dem", "--threads", "99"), "--threads"),
                      (("bench", "nosuch"), "nosuch")):
        p = insitu(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert key in p.stderr and "Traceback" not in p.stderr
        assert p.stdout == ""


EXAMPLES = __import__("pathlib").Path(__file__).parent.parent / "examples"
PACKING_KEYS = {"n_particles", "porosity", "coordination_number", "radius", "max_overlap_ratio",
                "max_protrusion_ratio", "rattler_fraction", "fabric_anisotropy", "seconds"}


def test_pack_writes_the_packing_and_its_quality(tmp_path):
    out = tmp_path / "sq"
    p = insitu("pack", str(EXAMPLES / "paper_square.toml"), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "Coordination number" in p.stdout and "Porosity" in p.stdout
    stats = json.loads((out / "packing.json").read_text())
    assert PACKING_KEYS <= set(stats)
    assert set(stats["radius"]) == {"mean", "std", "cv", "min", "max"}
    # the paper's Table 1 figures for this domain, within the bounds
    assert stats["porosity"] <= 0.10 and stats["coordination_number"] >= 5.5
    assert abs(stats["radius"]["cv"] - 0.25) <= 0.03
    from _figures import assert_drawn
    assert_drawn(out / "radius_histogram.png", (600, 420), 1, ["0.4"], least=2000)        # the bars
    assert_drawn(out / "contact_directions.png", (480, 480), 1, ["0.4"], least=2000)
    import pyvista
    mesh = pyvista.read(out / "packing.vtp")
    assert mesh.n_points == stats["n_particles"]
    assert abs(float(mesh.point_data["radius"].mean()) - stats["radius"]["mean"]) < 1e-12


def test_pack_refuses_a_bad_domain_naming_the_key(tmp_path):
    scene = (EXAMPLES / "paper_square.toml").read_text().replace(
        "polygon = [[-2.5, -2.5], [2.5, -2.5], [2.5, 2.5], [-2.5, 2.5]]",
        "polygon = [[-2.5, -2.5], [2.5, 2.5], [2.5, -2.5], [-2.5, 2.5]]")     # a bow tie
    f = tmp_path / "bad.toml"
    f.write_text(scene)
    p = insitu("pack", str(f), "--out", str(tmp_path / "o"))
    assert p.returncode == 2
    assert p.stderr.startswith("insitu: domain.polygon:") and "self-intersecting" in p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "o").exists()


def test_bench_packing_prints_json():
    p = insitu("bench", "packing", "--sizes", "2000")
    assert p.returncode == 0, p.stderr
    row = json.loads(p.stdout)
    assert set(row) == {"bench", "particles", "seconds", "particles_per_s"}
    assert row["bench"] == "packing" and 1800 <= row["particles"] <= 2200




def test_run_exit_status_and_report(tmp_path):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_RUN.format(nu=0.19))
    p = insitu("run", str(scene), "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["converged"] and rep["relative_error"]["norm"] <= 0.005
    assert "converged" in p.stdout and "small" in p.stdout


def test_run_refuses_a_poisson_ratio_out_of_reach(tmp_path):
    scene = tmp_path / "soft.toml"
    scene.write_text(SMALL_RUN.format(nu=0.35))
    p = insitu("run", str(scene), "--out", str(tmp_path / "out"))
    assert p.returncode == 2
    from dem.calibrate import reachable_nu
    hi = f"{reachable_nu()[1]:.4f}"                   # the message names the band the table reaches
    assert "material.nu" in p.stderr and hi in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()


def test_relations_plots_the_shipped_table(tmp_path):
    p = insitu("relations", "--out", str(tmp_path / "rel"))
    assert p.returncode == 0, p.stderr
    from dem.calibrate import reachable_nu
    lo, hi = reachable_nu()
    assert f"[{lo:.4f}, {hi:.4f}]" in p.stdout
    from _figures import assert_drawn
    assert_drawn(tmp_path / "rel" / "micro_relations.png", (1080, 456), 2, ["C0", "C3", "0.5"])


def test_check_says_what_a_run_would_model(tmp_path):
    """The estimate of the particle count is within 10 % of what the packing then holds (a small zone:
    its rim makes the packing a little looser than the estimate assumes)."""
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_RUN.format(nu=0.19))
    p = insitu("check", str(scene))
    assert p.returncode == 0, p.stderr
    import re
    n = int(re.search(r"about (\d+) particles", p.stdout).group(1))
    for word in ("time step", "memory", "time ", "kn ="):
        assert word in p.stdout
    from coupling.scene import load_scene
    from coupling.physics.target import build_target
    from coupling.physics.zone import prepare_zone
    from coupling.scene.plan import plan_scene
    sc = load_scene(scene)
    actual = len(prepare_zone(plan_scene(sc)).r)
    assert abs(n - actual) <= 0.10 * actual
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL_RUN.format(nu=0.19).replace("mean_radius", "mean_radii"))
    p = insitu("check", str(bad))
    assert p.returncode == 2 and "mean_radii" in p.stderr and "Traceback" not in p.stderr


def test_an_interrupted_run_leaves_the_previous_results(tmp_path, monkeypatch):
    """Ctrl-C (or any failure) while writing: the old folder stays whole, no staging folder is left."""
    from coupling.commands import run as run_mod
    from coupling.commands.run import run_scene
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_RUN.format(nu=0.19))
    out = tmp_path / "out"
    first = run_scene(scene, out=out, progress=False).report
    before = sorted(p.name for p in out.iterdir())

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(run_mod.plots, "calibration", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_scene(scene, out=out, progress=False)
    assert sorted(p.name for p in out.iterdir()) == before
    assert json.loads((out / "report.json").read_text())["n_particles"] == first["n_particles"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.slow
def test_tunnel_example_from_the_command_line(tmp_path):
    """The main job: converged, every output written, the hand-over within its bounds."""
    out = tmp_path / "tunnel"
    p = insitu("run", str(EXAMPLES / "tunnel.toml"), "--out", str(out))
    assert p.returncode == 0, p.stderr
    for name in ("report.json", "handover.npz", "handover.json", "particles.pvd", "bonds.vtp", "farfield.vtu",
                 "interface.vtp", "stress_histograms.png"):
        assert (out / name).is_file(), name
    rep = json.loads((out / "report.json").read_text())
    fb = rep["handover"]["force_balance_error"]
    assert fb["resultant"] <= 0.005 and fb["nodal_rms"] <= 0.05
    assert rep["handover"]["round_trip"]["max"] <= 0.01
    assert "hand-over" in p.stdout and "nodal rms" in p.stdout


def test_check_warns_where_a_scene_asks_too_much_or_too_little():
    """A thin strip cannot hold the RVE; a zone a hundred RVE radii deep is finer than its figures need."""
    from coupling.commands.check import check_scene
    from coupling.scene import load_scene
    base = load_scene(EXAMPLES / "paper_square.toml")
    thin = {**base, "domain": dict(base["domain"], polygon=[[-2.5, -0.1], [2.5, -0.1], [2.5, 0.1], [-2.5, 0.1]])}
    w = " ".join(check_scene(thin)["warnings"])
    assert "install.rve_factor" in w and "no RVE would lie inside" in w
    fine = {**base, "particles": dict(base["particles"], mean_radius=0.004)}
    c = check_scene(fine)
    assert any(x.startswith("particles.mean_radius") and "cheaper" in x for x in c["warnings"])
    assert check_scene(base)["warnings"] == []


def test_every_example_is_valid_from_the_command_line():
    for name in ("paper_square", "paper_arbitrary", "tunnel"):
        p = insitu("check", str(EXAMPLES / f"{name}.toml"))
        assert p.returncode == 0, (name, p.stderr)
        assert f"{name}: scene valid" in p.stdout and "particles" in p.stdout


def test_a_rerun_replaces_the_old_results_and_ctrl_c_stops_cleanly(tmp_path, monkeypatch, capsys):
    from coupling import cli
    from coupling.commands import run as run_mod
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_RUN.format(nu=0.19))
    out = tmp_path / "out"
    assert cli.main(["run", str(scene), "--out", str(out)]) == 0
    first = (out / "report.json").read_text()
    assert cli.main(["run", str(scene), "--out", str(out)]) == 0           # an earlier output is replaced
    assert (out / "report.json").read_text() != first                      # (timing differs)

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(run_mod, "install_scene", interrupted)
    capsys.readouterr()
    assert cli.main(["run", str(scene), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err
    assert (out / "report.json").is_file()


@pytest.mark.parametrize("sig, code, word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_a_signal_during_a_run_stops_it_with_a_message_and_leaves_nothing(tmp_path, sig, code, word):
    """A real Ctrl-C (or kill) while the packing or the installation runs: one line, no half folder."""
    import signal
    import time
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_RUN.format(nu=0.19).replace("mean_radius = 0.0406", "mean_radius = 0.01"))
    out = tmp_path / "out"
    # a shell's background job inherits SIGINT ignored, and Python then keeps it so: restore the default
    # (in the child itself: preexec_fn may deadlock a fork of this process, which runs numba's threads)
    src = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
           f"sys.argv = ['insitu', 'run', {str(scene)!r}, '--out', {str(out)!r}]; "
           "runpy.run_module('coupling', run_name='__main__')")
    p = subprocess.Popen([sys.executable, "-c", src], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = p.stderr.readline()               # the target stage done: the packing of ~11 000 discs begins
    assert first.startswith("target"), first
    time.sleep(1.0)
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=60)
    err = first + err
    assert p.returncode == code, err
    assert f"insitu: {word}" in err and "Traceback" not in err
    assert not out.exists() and [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == []
