"""What a careless or hostile user found: each defect reproduced, and the rest of its kind.

* silently wrong results: the scene's strategy always runs (its numbers are
  reported); a mesh with a floating piece or a wrapped node index is refused;
  keys that a scene's way of giving the stress would drop are refused; stress
  points carry the weight their gradient calls for; VTK tensors carry the
  plane-strain szz;
* tracebacks: deeply nested TOML, a vanishing target, a points file that is
  not what its suffix says, LAMMPS results that are binary or NaN, benchmark
  sizes of inf or 1e10, a scene that is a device or a pipe, a signal while
  the imports run -- all one line and exit 2 (130 for the signal);
* ``check`` and ``run`` agree: what run refuses, check refuses with the same line.
"""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from _scenes import SMALL_RUN, STATIC


def insitu(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "coupling", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def one_line(p):
    """The single ``insitu:`` line of a refused command (exit 2), asserting there is no traceback."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("insitu: ")]
    assert len(lines) == 1, p.stderr
    return lines[0]


def scene_file(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------ the strategy the scene asks for
def test_strategy_a_runs_even_when_the_static_tuning_misses(tmp_path):
    """An accuracy the static tuning cannot reach (rounding: the strain correction takes the means to
    ~1e-7): strategy A still runs and its numbers are reported."""
    text = SMALL_RUN.format(nu=0.19) + '[install]\nstrategy = "A"\naccuracy = 1e-13\n'
    p = insitu("run", str(scene_file(tmp_path, text)), "--out", str(tmp_path / "out"))
    assert p.returncode == 3, p.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["strategy"] == "A" and rep["steps"] > 0 and rep["dt"] > 0
    methods = [it["method"] for it in rep["calibration"]["iterations"]]
    assert methods[-1] == "A" and "static" in methods
    assert rep["calibration"]["iterations"][-1]["steps"] == rep["steps"]
    assert rep["converged"] is False and "relative_error.norm" in rep["reason"]


def test_a_network_of_touching_pairs_only_is_no_solid(tmp_path):
    """contact.tolerance = 0 bonds only the pairs the packer left touching (coordination ~2.5): a
    near-mechanism, never 'converged' (its linear state moved discs by 8 rad before it was caught)."""
    text = SMALL_RUN.format(nu=0.19) + '[contact]\ntolerance = 0.0\n[install]\nstrategy = "static"\n'
    p = insitu("run", str(scene_file(tmp_path, text)), "--out", str(tmp_path / "out"))
    assert p.returncode == 3, p.stderr
    assert "Warning" not in p.stderr and "Traceback" not in p.stderr, p.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["converged"] is False and "had to be held" in rep["reason"], rep["reason"]


def test_zero_strength_bonds_break_in_a_and_are_caught_in_static(tmp_path):
    """Bonds of no strength cannot carry a virgin stress: never 'converged'."""
    weak = '[contact]\ntensile_strength = 0.0\nshear_strength = 0.0\n'
    for strategy, word in (("A", "bonds broke"), ("static", "more than the [contact] strengths")):
        text = SMALL_RUN.format(nu=0.19) + f'[install]\nstrategy = "{strategy}"\n' + weak
        out = tmp_path / strategy
        p = insitu("run", str(scene_file(tmp_path, text, f"{strategy}.toml")), "--out", str(out))
        assert p.returncode == 3, p.stderr
        rep = json.loads((out / "report.json").read_text())
        assert rep["strategy"] == strategy and rep["converged"] is False and word in rep["reason"], rep["reason"]


# ------------------------------------------------------------------ meshes that would solve to nonsense
def _tunnel_mesh(tmp_path):
    from fem import read_msh, tunnel_mesh
    return read_msh(tunnel_mesh(tmp_path / "t.msh", width=30, height=30, depth=20, radius=1, ring=0.6,
                                h_fine=1.2, h_coarse=4))


def _with_triangle(m, tri_xy, shared=None):
    """The mesh with one more ``rock`` triangle: new nodes at ``tri_xy``, or sharing node ``shared``."""
    from fem import FEMesh
    n = len(m.p)
    if shared is None:
        p, t = np.vstack([m.p, tri_xy]), [n, n + 1, n + 2]
    else:
        p, t = np.vstack([m.p, tri_xy[1:]]), [shared, n, n + 1]
    surfaces = dict(m.surfaces, rock=np.append(m.surfaces["rock"], len(m.t)))
    return FEMesh(p, np.vstack([m.t, t]), surfaces, m.lines, "user.msh")


@pytest.mark.parametrize("kind", ["floating", "hinged"])
def test_a_piece_of_mesh_the_supports_do_not_hold_is_refused(tmp_path, kind):
    from fem import FarField, MeshError
    from fem.mesh import write_msh
    m = _tunnel_mesh(tmp_path)
    corner = int(np.argmin(np.abs(m.p - [15.0, -30.0]).sum(axis=1)))         # a node on the right side
    if kind == "floating":
        mesh = _with_triangle(m, np.array([[5.0, -10.0], [5.5, -10.0], [5.0, -9.5]]))
    else:                                        # joined by one node only: free to turn about it
        mesh = _with_triangle(m, np.array([m.p[corner], m.p[corner] + [1.0, 0.2], m.p[corner] + [1.0, 1.0]]),
                              shared=corner)
    with pytest.raises(MeshError, match="not held by the supports"):
        FarField(mesh, 1e10, 0.2, 2600.0, "gravity")
    path = write_msh(mesh, tmp_path / "user.msh")
    text = ('[material]\nE = 1e10\nnu = 0.2\ndensity = 2600.0\n[virgin_stress]\nkind = "farfield"\n'
            f'[farfield]\nmesh = "{path}"\n[particles]\nmean_radius = 0.02\n')
    line = one_line(insitu("check", "--quick", str(scene_file(tmp_path, text))))
    assert "user.msh" in line and "not held by the supports" in line


def test_a_node_index_out_of_range_is_refused_naming_the_element(tmp_path):
    """msh 2.2 with a node number 0 (or beyond the nodes): refused, never wrapped round to another node."""
    from fem import MeshError, read_msh
    nodes = "\n".join(f"{k + 1} {x} {y} 0" for k, (x, y) in enumerate([(0, 0), (1, 0), (1, 1), (0, 1)]))
    for bad in ("0", "9", "-3"):
        text = ("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n2\n2 1 \"rock\"\n2 2 \"dem\"\n"
                f"$EndPhysicalNames\n$Nodes\n4\n{nodes}\n$EndNodes\n$Elements\n2\n"
                f"1 2 2 1 1 1 2 3\n2 2 2 2 2 1 3 {bad}\n$EndElements\n")
        (tmp_path / "m.msh").write_text(text)
        with pytest.raises(MeshError) as e:
            read_msh(tmp_path / "m.msh")
        assert "m.msh" in str(e.value)


# ------------------------------------------------------------------ keys that would be dropped
BASE = ('[material]\nE = 1e10\nnu = 0.2\ndensity = 2600.0\n[particles]\nmean_radius = 0.05\n'
        '[domain]\npolygon = [[-1, -21], [1, -21], [1, -19], [-1, -19]]\n')
TUNNEL = '[farfield.tunnel]\nwidth = 30.0\nheight = 30.0\ndepth = 20.0\nradius = 1.0\nring = 0.6\n'


@pytest.mark.parametrize("text, key", [
    ('[virgin_stress]\nkind = "farfield"\n[farfield]\nmesh = "m.msh"\npoints = "p.csv"\n', "farfield.points"),
    ('[virgin_stress]\nkind = "farfield"\nsxx_tectonic = -1e6\n' + TUNNEL, "virgin_stress.sxx_tectonic"),
    ('[virgin_stress]\nkind = "farfield"\nK0 = 0.8\n' + TUNNEL, "virgin_stress.K0"),
    ('[virgin_stress]\nkind = "uniform"\nsxx = -1e6\nsyy = -2e6\nK0 = 0.5\n', "virgin_stress.K0"),
    ('[virgin_stress]\nkind = "geostatic"\nsyy = -2e6\n', "virgin_stress.syy"),
    ('[virgin_stress]\nkind = "uniform"\nsxx = -1e6\n[farfield]\npoints = "p.csv"\n', "farfield.points"),
    ('[virgin_stress]\nkind = "farfield"\n[farfield]\npoints = "p.csv"\nload = "gravity"\n', "farfield.load"),
    ('[virgin_stress]\nkind = "uniform"\nsxx = -1e6\n[farfield]\nload = "gravity"\n', "farfield.load"),
    ('[virgin_stress]\nkind = "uniform"\nsxx = -1e6\n[farfield]\nweight = true\n', "farfield.weight"),
])
def test_a_key_the_scene_would_not_use_is_refused(tmp_path, text, key):
    (tmp_path / "m.msh").write_text("")
    (tmp_path / "p.csv").write_text("x,y,sxx,syy,sxy\n0,0,1,1,0\n1,0,1,1,0\n0,1,1,1,0\n")
    line = one_line(insitu("check", "--quick", str(scene_file(tmp_path, BASE + text))))
    assert key in line, line


def test_holes_without_a_polygon_are_refused(tmp_path):
    text = ('[material]\nE = 1e10\nnu = 0.2\ndensity = 2600.0\n[particles]\nmean_radius = 0.05\n'
            '[virgin_stress]\nkind = "farfield"\n[domain]\nholes = [[[0, 0], [1, 0], [1, 1]]]\n' + TUNNEL)
    assert "domain.holes" in one_line(insitu("check", "--quick", str(scene_file(tmp_path, text))))


# ------------------------------------------------------------------ stress points and their weight
def _points(tmp_path, stress, name="p.csv", y=(-24.0, -16.0)):
    x, y = np.meshgrid(np.linspace(-3, 3, 13), np.linspace(*y, 17))
    xy = np.column_stack([x.ravel(), y.ravel()])
    s = stress(xy)
    rows = ["x,y,sxx,syy,sxy"] + [",".join(f"{v:.12g}" for v in row) for row in np.column_stack([xy, s])]
    (tmp_path / name).write_text("\n".join(rows) + "\n")
    return tmp_path / name


def _geostatic(xy, rho=2600.0, k0=0.5):
    syy = -rho * 9.81 * (0.0 - xy[:, 1])
    return np.column_stack([k0 * syy, syy, np.zeros(len(xy))])


def test_points_of_a_gravity_field_are_weighed_and_match_the_geostatic_run(tmp_path):
    """The same geostatic field given as stress points and as the kind: the same field error; unweighed worse."""
    _points(tmp_path, _geostatic, y=(-9.0, -1.0))        # a zone 4 m tall from 3 m deep: the weight matters
    square = '[domain]\npolygon = [[-1, -7], [1, -7], [1, -3], [-1, -3]]\nfixed_point = [0.0, -5.0]\n'
    head = ('[material]\nE = 1e10\nnu = 0.2\ndensity = 2600.0\n[particles]\nmean_radius = 0.04\n' + square
            + '[install]\nstrategy = "static"\n')
    points = '[virgin_stress]\nkind = "farfield"\n[farfield]\npoints = "p.csv"\n'
    runs = {}
    for kind, extra in (("points", points), ("geostatic", '[virgin_stress]\nkind = "geostatic"\nK0 = 0.5\n'),
                        ("unweighed", points + "weight = false\n")):
        p = insitu("run", str(scene_file(tmp_path, head + extra, f"{kind}.toml")), "--out", str(tmp_path / kind))
        assert p.returncode in (0, 3), p.stderr
        runs[kind] = json.loads((tmp_path / kind / "report.json").read_text())
    assert "particles weighed" in runs["points"]["target_description"]
    pts, geo, flat = (runs[k]["field_error"]["rms"] for k in ("points", "geostatic", "unweighed"))
    assert abs(pts - geo) <= 0.1 * geo and flat >= 1.5 * geo, (pts, geo, flat)


def test_the_weight_follows_the_gradient_of_the_points(tmp_path):
    from coupling.physics.target import points_weight
    from fem import PointStress
    loops = [np.array([[-1, -21], [1, -21], [1, -19], [-1, -19]], float)]
    grav = PointStress.from_file(_points(tmp_path, _geostatic, "g.csv"))
    flat = PointStress.from_file(_points(tmp_path, lambda xy: np.tile([-1e6, -2e6, 1e5], (len(xy), 1)), "u.csv"))
    assert points_weight(grav, loops, 2600.0)[0] is True
    assert points_weight(flat, loops, 2600.0)[0] is False
    assert points_weight(flat, loops, 2600.0, True)[0] is True


# ------------------------------------------------------------------ VTK for ParaView's filters
def test_vtk_tensors_carry_the_plane_strain_szz_and_no_name_is_used_twice(tmp_path):
    import pyvista as pv
    text = SMALL_RUN.format(nu=0.19) + STATIC
    assert insitu("run", str(scene_file(tmp_path, text)), "--out", str(tmp_path / "o")).returncode == 0
    last = sorted((tmp_path / "o").glob("particles_*.vtp"))[-1]
    s = pv.read(last).point_data["averaged_stress"]
    ok = ~np.isnan(s[:, 0])
    np.testing.assert_allclose(s[ok, 8], 0.19 * (s[ok, 0] + s[ok, 4]), rtol=1e-12)
    from fem import FarField
    m = _tunnel_mesh(tmp_path)
    ff = FarField(m, 1e10, 0.2, 2600.0, "gravity")
    ff.write_vtu(tmp_path / "ff.vtu")
    g = pv.read(tmp_path / "ff.vtu")
    assert not set(g.point_data.keys()) & set(g.cell_data.keys())
    s = g.point_data["stress"]
    np.testing.assert_allclose(s[:, 8], 0.2 * (s[:, 0] + s[:, 4]), rtol=1e-12)
    c = g.cell_data["element_stress"]
    np.testing.assert_allclose(c[:, 8], 0.2 * (c[:, 0] + c[:, 4]), rtol=1e-12)


# ------------------------------------------------------------------ one line, never a traceback
def test_deeply_nested_toml_is_one_line(tmp_path):
    deep = "x = " + "[" * 600 + "]" * 600 + "\n"
    assert "scene" in one_line(insitu("check", str(scene_file(tmp_path, deep))))
    deep = "a = " + "{b = " * 600 + "1" + "}" * 600 + "\n"
    one_line(insitu("check", str(scene_file(tmp_path, deep))))


@pytest.mark.parametrize("stress", ["sxx = 1e-300", "sxx = 0.0\nsyy = 0.0\nsxy = 0.0", "sxy = 5e-324"])
def test_a_vanishing_target_is_refused_by_check_and_run_alike(tmp_path, stress):
    text = ('[material]\nE = 1e10\nnu = 0.2\ndensity = 2600.0\n[particles]\nmean_radius = 0.05\n'
            '[domain]\npolygon = [[0, 0], [1, 0], [1, 1], [0, 1]]\n[virgin_stress]\nkind = "uniform"\n' + stress)
    path = scene_file(tmp_path, text)
    lines = {one_line(insitu(*c, str(path))) for c in (("check",), ("run", "--out", str(tmp_path / "o")))}
    assert len(lines) == 1 and "virgin_stress" in lines.pop()


def test_all_zero_stress_points_are_refused(tmp_path):
    _points(tmp_path, lambda xy: np.zeros((len(xy), 3)))
    text = BASE + '[virgin_stress]\nkind = "farfield"\n[farfield]\npoints = "p.csv"\n'
    path = scene_file(tmp_path, text)
    for c in (("check",), ("run", "--out", str(tmp_path / "o"))):
        assert "virgin_stress" in one_line(insitu(*c, str(path)))


@pytest.mark.parametrize("content", [b"not a zip at all", b"PK\x03\x04" + b"\x00" * 40, b""])
def test_a_points_npz_that_is_not_one_is_refused(tmp_path, content):
    (tmp_path / "p.npz").write_bytes(content)
    text = BASE + '[virgin_stress]\nkind = "farfield"\n[farfield]\npoints = "p.npz"\n'
    assert "p.npz" in one_line(insitu("check", "--quick", str(scene_file(tmp_path, text))))


def test_points_beyond_physical_bounds_or_too_many_are_refused(tmp_path, monkeypatch, capsys):
    from coupling import cli
    from fem import points
    _points(tmp_path, lambda xy: np.tile([-1e300, -2e6, 0.0], (len(xy), 1)))
    path = scene_file(tmp_path, BASE + '[virgin_stress]\nkind = "farfield"\n[farfield]\npoints = "p.csv"\n')
    line = one_line(insitu("check", "--quick", str(path)))
    assert "farfield.points" in line and "1e+300" in line
    _points(tmp_path, _geostatic)
    monkeypatch.setattr(points, "MAX_POINTS", 100)
    assert cli.main(["check", "--quick", str(path)]) == 2
    assert "at most 100" in capsys.readouterr().err


def _export_folder(tmp_path):
    """An export folder of the small square (insitu's side files), with LAMMPS's files written by hand."""
    text = SMALL_RUN.format(nu=0.19) + STATIC
    out = tmp_path / "lmp"
    assert insitu("export", "lammps", str(scene_file(tmp_path, text)), "--out", str(out)).returncode == 0
    return out


def test_lammps_results_that_are_binary_or_nan_are_one_line(tmp_path):
    out = _export_folder(tmp_path)
    (out / "final.dump").write_bytes(bytes(range(256)) * 8)
    (out / "bonds.dump").write_bytes(b"\xff\xfe" * 100)
    assert "final.dump" in one_line(insitu("compare", "lammps", str(out)))
    meta = json.loads((out / "insitu_lammps.json").read_text())
    n = meta["n_particles"]
    cols = "id type radius x y fx fy tqz c_stress[1] c_stress[2] c_stress[4]"
    rows = [f"{k + 1} 1 0.04 0.0 0.0 nan 0 0 0 0 0" for k in range(n)]
    (out / "final.dump").write_text(f"ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS\n0 1\n0 1\n"
                                    f"0 1\nITEM: ATOMS {cols}\n" + "\n".join(rows) + "\n")
    line = one_line(insitu("compare", "lammps", str(out)))
    assert "final.dump" in line and "non-finite" in line


@pytest.mark.parametrize("name, sizes, words", [
    ("dem", "inf", "--sizes"), ("dem", "nan", "--sizes"), ("dem", "1.5", "--sizes"), ("dem", "1e10", "--sizes"),
    ("dem", "1e8", "memory"), ("packing", "1e8", "memory"), ("tradeoff", "5e7", "memory"), ("scale", "1e8", "memory"),
    ("scale", "5", "particles.mean_radius"),
])
def test_benchmark_sizes_beyond_reason_are_refused(name, sizes, words):
    p = insitu("bench", name, "--sizes", sizes, timeout=60)
    assert words in one_line(p) and p.stdout == ""


@pytest.mark.parametrize("kind", ["device", "fifo", "folder"])
def test_a_scene_that_is_not_a_regular_file_is_refused_at_once(tmp_path, kind):
    path = {"device": "/dev/zero", "fifo": str(tmp_path / "pipe"), "folder": str(tmp_path)}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    t0 = time.perf_counter()
    line = one_line(insitu("check", path, timeout=30))
    assert "not a regular file" in line and time.perf_counter() - t0 < 30


@pytest.mark.parametrize("delay", [0.15, 0.4, 1.0])
def test_ctrl_c_while_the_imports_run_is_one_line(tmp_path, delay):
    """SIGINT at the start, while numpy, numba and scikit-fem load: exit 130, no traceback."""
    path = scene_file(tmp_path, SMALL_RUN.format(nu=0.19))
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            f"sys.argv = ['insitu', 'run', {str(path)!r}, '--out', {str(tmp_path / 'o')!r}]; "
            "import coupling.cli; sys.exit(coupling.cli.main())")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert "Traceback" not in err, err
    assert p.returncode == 130 and "insitu: interrupted" in err, (p.returncode, err)


@pytest.mark.parametrize("wrapper", [RuntimeError, SystemError, ValueError])
def test_a_ctrl_c_that_surfaces_wrapped_is_still_a_ctrl_c(monkeypatch, capsys, wrapper):
    """A SIGINT during a class body's ``__set_name__`` reaches us as a RuntimeError caused by the
    KeyboardInterrupt (seen in numba's import on CI); whatever wraps it, the exit is 130 and one line."""
    import coupling.cli as cli

    def interrupted(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as e:
            raise wrapper("Error calling __set_name__") from e

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_running(interrupted))
    assert cli.main(["go"]) == 130
    assert capsys.readouterr().err == "insitu: interrupted\n"


def _parser_running(func):
    import argparse
    parser = argparse.ArgumentParser(prog="insitu")
    parser.add_argument("word")
    parser.set_defaults(func=func)
    return parser


# ------------------------------------------------------------------ check and run agree
@pytest.mark.parametrize("change, key", [
    ({"particles": "mean_radius = 1000.0"}, "particles.mean_radius"),
    ({"material": "E = 1e3\nnu = 0.19\ndensity = 2600.0"}, "material.E"),
    ({"contact": "kn = 12.5e9\nkt_kn = 1e300"}, "contact.kt_kn"),
    ({"particles": "mean_radius = 0.6"}, "particles.mean_radius"),
])
def test_what_run_refuses_check_refuses_with_the_same_line(tmp_path, change, key):
    sections = {"material": "E = 16.5e9\nnu = 0.19\ndensity = 2600.0", "particles": "mean_radius = 0.0406",
                "virgin_stress": 'kind = "uniform"\nsxx = -1.33e6\nsyy = -6.0e6',
                "domain": "polygon = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]",
                "contact": "tolerance = 0.2"}
    sections.update(change)
    path = scene_file(tmp_path, "\n".join(f"[{k}]\n{v}" for k, v in sections.items()) + "\n")
    lines = [one_line(insitu(*c, str(path))) for c in (("check", "--quick"), ("check",),
                                                          ("run", "--out", str(tmp_path / "o")))]
    assert lines[0] == lines[1] == lines[2] and key in lines[0], lines
