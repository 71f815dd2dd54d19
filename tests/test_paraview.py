"""Every VTK output opened by ParaView's own pvpython: what it reads is what was written.

Needs Debian's ``paraview python3-paraview`` (``.ci/run`` installs them); the render check also needs
``xvfb-run``. Without them the tests are skipped, saying so.
"""
import itertools
import json
import os
import shutil
import subprocess

import numpy as np
import pytest
import pyvista

from coupling import run_scene
from coupling.pvscripts import script
from _scenes import small_tunnel

PVPYTHON = shutil.which("pvpython")
pytestmark = pytest.mark.skipif(PVPYTHON is None, reason="ParaView's pvpython is not installed "
                                "(Debian: apt-get install paraview python3-paraview xvfb)")
FILES = ("particles.pvd", "bonds.vtp", "interface.vtp", "farfield.vtu", "farfield_gauss.vtu")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("pv") / "out"
    report = run_scene(small_tunnel("dem"), out=out, progress=False).report
    p = subprocess.run([PVPYTHON, str(script("inspect_outputs.py")), *[str(out / f) for f in FILES]],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out, report, json.loads(p.stdout.strip().splitlines()[-1])


def written(path):
    """What insitu wrote, read back in this Python (pyvista)."""
    return pyvista.read(path)


def compare(seen, data, kind):
    arrays = seen[f"{kind}_arrays"]
    ours = data.point_data if kind == "point" else data.cell_data
    assert set(arrays) == set(ours.keys())
    for name in ours.keys():
        v = np.asarray(ours[name], float).reshape(len(ours[name]), -1)
        a = arrays[name]
        assert a["components"] == v.shape[1], name
        lo, hi = v.min(axis=0), v.max(axis=0)
        assert np.allclose([r[0] for r in a["range"]], lo, rtol=1e-9, atol=1e-12), name
        assert np.allclose([r[1] for r in a["range"]], hi, rtol=1e-9, atol=1e-12), name
        if v.shape[1] == 9:
            assert a["names"] == ["XX", "XY", "XZ", "YX", "YY", "YZ", "ZX", "ZY", "ZZ"], name
        elif v.shape[1] == 3:
            assert a["names"] == ["X", "Y", "Z"], name


def test_particle_series(outputs):
    out, report, seen = outputs
    s = seen["particles.pvd"]
    # initial, then per run: loaded and relaxed (explicit) or the equilibrium (static tuning steps)
    n = 1 + sum(1 if it["method"] == "static" else 2 for it in report["calibration"]["iterations"])
    assert s["timesteps"] == list(map(float, range(n)))
    last = written(out / f"particles_{n - 1:03d}.vtp")
    assert s["points"] == last.n_points == report["n_particles"]
    compare(s, last, "point")
    assert {"id", "radius", "velocity", "micro_stress", "averaged_stress", "boundary"} <= set(s["point_arrays"])
    assert any(u.startswith("micro_stress: Pa") for u in s["field"]["units"])
    # the final averaged stress is the report's
    yy = np.asarray(last.point_data["averaged_stress"])[:, 4]
    assert np.mean(yy) == pytest.approx(report["averaged"]["syy"]["mean"], rel=1e-9)


def test_bonds(outputs):
    out, report, seen = outputs
    s, b = seen["bonds.vtp"], written(out / "bonds.vtp")
    assert s["points"] == report["n_particles"] and s["cells"] == b.n_cells
    # every bond is a line (and the few unbonded contacts); none broke in an elastic installation
    assert s["cells"] >= round(report["coordination_number"] * report["n_particles"] / 2)
    assert s["cell_arrays"]["broken"]["range"] == [[0.0, 0.0]]
    compare(s, b, "cell")


def test_interface_and_farfield(outputs):
    out, report, seen = outputs
    s, i = seen["interface.vtp"], written(out / "interface.vtp")
    assert s["points"] == report["handover"]["n_interface_nodes"]
    compare(s, i, "point")
    for name in ("farfield.vtu", "farfield_gauss.vtu"):
        f = written(out / name)
        assert seen[name]["points"] == f.n_points and seen[name]["cells"] == f.n_cells
        compare(seen[name], f, "point")
    compare(seen["farfield.vtu"], written(out / "farfield.vtu"), "cell")


def rendered(*args):
    """pvpython under a virtual X server of its own. ``xvfb-run -a`` starts at display :99 each time, and a
    server still shutting down there after the previous render made the next one fail "bad X server
    connection. DISPLAY=:99" (seen in CI): each run starts its search at a fresh number, and a run that
    could not reach its server is tried again (the render itself is judged by the caller, unchanged)."""
    for _ in range(3):
        p = subprocess.run(["xvfb-run", "-a", "-n", str(next(_DISPLAYS)), PVPYTHON, *map(str, args)],
                           capture_output=True, text=True, timeout=300)
        if p.returncode == 0 or "X server" not in p.stderr:
            break
    return p


_DISPLAYS = itertools.count(100 + 7 * (os.getpid() % 1000))


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed (Debian: xvfb)")
def test_render_through_paraview(outputs, tmp_path):
    out = outputs[0]
    png = tmp_path / "tunnel.png"
    p = rendered(script("render_tunnel.py"), out, png)
    assert p.returncode == 0 and png.is_file(), p.stderr
    from _figures import count, read
    img = read(png)
    assert img.shape[:2] == (760, 900)
    # the discs coloured from the cool (blue) to the warm (red) end of the map, the interface in black
    r, b = img[..., 0], img[..., 2]
    assert np.count_nonzero(b > r + 0.3) > 2000 and np.count_nonzero(r > b + 0.3) > 2000
    assert count(img, "k", tol=0.1) > 200 and count(img, "w", tol=0.02) > 10000


@pytest.fixture(scope="module")
def excavated(outputs, tmp_path_factory):
    """The small tunnel's installation excavated (two stages), and what pvpython reads of its files."""
    from coupling.commands.excavate import excavate_scene
    scene = small_tunnel("dem")
    scene["excavation"] = {"stages": [0.5, 0.0]}
    out = tmp_path_factory.mktemp("pv") / "exc"
    report = excavate_scene(scene, out=out, start=outputs[0], progress=False).report
    files = ("particles.pvd", "bonds.vtp", "farfield.vtu")
    p = subprocess.run([PVPYTHON, str(script("inspect_outputs.py")), *[str(out / f) for f in files]],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out, report, json.loads(p.stdout.strip().splitlines()[-1])


def test_excavation_outputs_read_as_written(excavated):
    out, report, seen = excavated
    assert len(seen["particles.pvd"]["timesteps"]) == len(report["stages"])
    assert "displacement" in seen["particles.pvd"]["point_arrays"]
    b = written(out / "bonds.vtp")
    assert "state" in seen["bonds.vtp"]["cell_arrays"]
    compare(seen["bonds.vtp"], b, "cell")
    f = written(out / "farfield.vtu")
    assert {"excavation_displacement", "excavated"} <= set(seen["farfield.vtu"]["point_arrays"])
    compare(seen["farfield.vtu"], f, "point")


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed (Debian: xvfb)")
def test_render_the_excavation_through_paraview(excavated, tmp_path):
    out = excavated[0]
    png = tmp_path / "excavation.png"
    p = rendered(script("render_excavation.py"), out, png)
    assert p.returncode == 0 and png.is_file(), p.stderr
    from _figures import count, read
    img = read(png)
    assert img.shape[:2] == (760, 900)
    # the opening left white in the middle; the displacement's map (viridis: dark blue to yellow) around it
    h, w = img.shape[:2]
    centre = img[h // 2 - 20:h // 2 + 20, w // 2 - 20:w // 2 + 20, :3]
    assert np.all(centre > 0.95)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert np.count_nonzero((r > 0.7) & (g > 0.7) & (b < 0.4)) > 200        # yellow: the largest, at the wall
    assert np.count_nonzero((b > r + 0.2) & (b > 0.3)) > 10000              # blue-violet: the far field
    assert count(img, "w", tol=0.02) > 2000
