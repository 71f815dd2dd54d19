"""The LAMMPS export: the bond mapping on two discs and a lattice, the paper's square on 1 and 2 ranks.

The tests that run LAMMPS need ``lmp`` (``pip install "lammps[mpi]"``, in the
``test`` extra); without it they are skipped and say so.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from coupling.lammps import engine as lammps_engine
from coupling.cli import main
from coupling.commands.export import export_lammps
from coupling.physics.strategies import install_static
from coupling.physics.zone import Zone
from coupling.lammps.export import export
from coupling.lammps.results import compare, contact_micro_stress, read_bonds, read_dump
from coupling.physics.calibration import relations
from coupling.scene import load_scene
from coupling.physics.target import build_target
from dem.calibrate import lattice_moduli
from dem.lattice import hexagonal_lattice
from dem.stiffness import assemble
from fem.elasticity import stress_from_strain

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
needs_lmp = pytest.mark.skipif(lammps_engine.executable() is None,
                               reason='LAMMPS not installed: pip install "lammps[mpi]" (the test extra has it)')


# ---------------------------------------------------------------- two discs
TWO_DISCS = """units si
dimension 2
boundary f f p
atom_style bpm/sphere
newton on off
comm_modify vel yes cutoff 1.0
special_bonds lj 0.0 1.0 1.0 coul 1.0 1.0 1.0
read_data data.two
pair_style zero 0.5
pair_coeff * *
bond_style bpm/rotational break no smooth no
bond_coeff 1 {kr:.17g} {ks:.17g} 0.0 0.0 1e300 1e300 1e300 1e300 0.0 0.0 0.0 0.0
fix plane all enforce2d
run 0
{move}
compute stress all stress/atom NULL bond
dump d all custom 1 out.dump id type radius x y fx fy tqz c_stress[1] c_stress[2] c_stress[4]
dump_modify d sort id format float %.17g
run 0
"""


def _two_disc_forces(tmp_path, x, r, move, kr, ks):
    """LAMMPS's generalised forces (n, 3) on two bonded discs after ``move``."""
    tmp_path.mkdir(exist_ok=True)
    rows = "\n".join(f"{i + 1} 1 1 {2 * ri:.17g} 1000.0 {xi:.17g} {yi:.17g} 0.0" for i, (ri, (xi, yi)) in enumerate(zip(r, x)))
    (tmp_path / "data.two").write_text(
        f"two discs\n\n2 atoms\n1 atom types\n1 bonds\n1 bond types\n\n-1 1 xlo xhi\n-1 1 ylo yhi\n"
        f"-0.5 0.5 zlo zhi\n\nAtoms # bpm/sphere\n\n{rows}\n\nBonds\n\n1 1 1 2\n")
    (tmp_path / "in.two").write_text(TWO_DISCS.format(kr=kr, ks=ks, move=move))
    lammps_engine.run(tmp_path, script="in.two")
    d = read_dump(tmp_path / "out.dump")
    return np.column_stack([d["fx"], d["fy"], d["tqz"]]), d


@needs_lmp
@pytest.mark.parametrize("case", ["normal", "shear", "rotation"])
def test_two_unequal_discs_bpm_bond_is_the_midpoint_lever_model(tmp_path, case):
    """LAMMPS's bpm/rotational bond = insitu's springs with the lever at the bond's middle.

    Normal and translational shear loading give insitu's forces exactly; a rotation
    shears the BPM bond by theta d/2 where insitu's contact spring takes theta (r_i + g/2).
    """
    r = np.array([0.1, 0.06])
    phi = math.radians(30.0)
    n = np.array([math.cos(phi), math.sin(phi)])
    t = np.array([-n[1], n[0]])
    d0 = r.sum() + 0.002
    x = np.array([[0.0, 0.0], d0 * n])
    kr, ks = 1.0e9, 2.0e8
    delta, theta = 1e-5 * d0, 1e-5
    u = np.zeros((2, 3))
    if case == "normal":
        u[1, :2] = delta * n
        move = f"group two id 2\ndisplace_atoms two move {u[1, 0]:.17g} {u[1, 1]:.17g} 0.0 units box"
    elif case == "shear":
        u[1, :2] = delta * t
        move = f"group two id 2\ndisplace_atoms two move {u[1, 0]:.17g} {u[1, 1]:.17g} 0.0 units box"
    else:
        u[0, 2] = theta
        move = f"set atom 1 quat 0 0 1 {math.degrees(theta):.17g}"
    f_lmp, _ = _two_disc_forces(tmp_path, x, r, move, kr, ks)
    model = {lever: -(assemble(x, r, np.array([0]), np.array([1]), kr, ks, lever) @ u.ravel()).reshape(2, 3)
             for lever in ("midpoint", "contact")}
    scale = np.abs(model["midpoint"]).max()
    np.testing.assert_allclose(f_lmp, model["midpoint"], rtol=0, atol=1e-4 * scale)
    if case != "rotation":      # translations: the forces are insitu's
        np.testing.assert_allclose(f_lmp[:, :2], model["contact"][:, :2], rtol=0, atol=1e-4 * scale)
    gap = d0 - r.sum()
    lever_insitu, lever_bpm = r + gap / 2, d0 / 2
    if case == "normal":
        np.testing.assert_allclose(f_lmp[:, 2], 0.0, atol=1e-9 * scale)
        assert abs(np.dot(f_lmp[1, :2], n)) == pytest.approx(kr * delta, rel=1e-4)
    elif case == "shear":
        assert np.dot(f_lmp[1, :2], t) == pytest.approx(-ks * delta, rel=1e-4)
        # both discs turned by the shear force at d/2 (insitu: at r_i + g/2)
        np.testing.assert_allclose(f_lmp[:, 2], model["midpoint"][:, 2], rtol=1e-4)
        np.testing.assert_allclose(model["contact"][:, 2] / model["midpoint"][:, 2], lever_insitu / lever_bpm,
                                   rtol=1e-9)
    else:
        # a rotation of disc 1 shears the BPM bond by theta d/2, insitu's by theta (r_1 + g/2)
        assert abs(np.dot(f_lmp[1, :2], t)) == pytest.approx(ks * theta * lever_bpm, rel=1e-4)
        assert abs(np.dot(model["contact"][1, :2], t)) == pytest.approx(ks * theta * lever_insitu[0], rel=1e-9)


# ------------------------------------------------------------------ lattice
def _lattice_case(tmp_path, kt_kn=0.3, kn=2.0e9):
    """A hexagonal lattice of equal discs under an affine strain, exported as an installation."""
    R = 0.05
    x = hexagonal_lattice(24, 28, R)
    x -= x.mean(axis=0)
    r = np.full(len(x), R)
    strain = np.array([[-2e-4, 0.5e-4], [0.5e-4, -4e-4]])
    lo, hi = x.min(axis=0) - R, x.max(axis=0) + R
    rect = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    k = lattice_moduli(kt_kn)
    # the closed form per unit cell (voids included); E, nu plane strain
    sigma_cell = stress_from_strain(np.array([strain[0, 0], strain[1, 1], strain[0, 1]]),
                                    float(k["E_over_kn"]) * kn, float(k["nu"]))
    scene = load_scene(EXAMPLES / "paper_square.toml")
    scene["domain"]["polygon"] = rect.tolist()
    scene["virgin_stress"].update(sxx=float(sigma_cell[0]), syy=float(sigma_cell[1]), sxy=float(sigma_cell[2]))
    scene["install"]["rve_factor"] = 4.0
    target = build_target(scene)
    edge = np.minimum(np.abs(x - lo - R), np.abs(hi - R - x)).min(axis=1)
    boundary = edge < 2.5 * R
    x_target = x + x @ strain.T
    zone = Zone([rect + rect @ strain.T], [rect], x, r, x_target, boundary, 2600.0, False, 0.1, None)
    reference = install_static(zone, kn, kt_kn, scene)
    folder = tmp_path / "lattice"
    folder.mkdir()
    meta = export(folder, zone, kn, kt_kn, scene, target, reference, relations())
    return folder, meta, zone, sigma_cell, reference, edge, R


@needs_lmp
def test_a_regular_lattice_in_lammps_has_the_closed_form_moduli(tmp_path):
    """Equal discs: the BPM bond is insitu's, Kr = kn and Ks = kt, and the stress is the lattice's."""
    kn, kt_kn = 2.0e9, 0.3
    folder, meta, zone, sigma_cell, reference, edge, R = _lattice_case(tmp_path, kt_kn, kn)
    m = meta["mapping"]
    assert m["Kr"] == pytest.approx(kn, rel=1e-12) and m["Ks"] == pytest.approx(kt_kn * kn, rel=1e-12)
    assert len(m["tuning"]) == 1 and m["tuning"][0]["mismatch"] < 1e-9
    lammps_engine.run(folder)
    d = read_dump(folder / "final.dump")
    micro = np.column_stack([d["c_stress[1]"], d["c_stress[2]"], d["c_stress[4]"]]) / (np.pi * R**2)
    deep = edge > 5.0 * R
    # a disc's micro stress is the cell stress times cell area / disc area
    expected = sigma_cell * 2.0 * np.sqrt(3.0) / np.pi
    err = np.abs(micro[deep] - expected).max() / np.abs(expected).max()
    assert err < 1e-3
    # and equals insitu's own (static) state particle by particle
    diff = np.abs(micro - reference.micro)[~zone.boundary].max() / np.abs(expected).max()
    assert diff < 1e-3
    # the bond forces LAMMPS writes, at insitu's contact points, give LAMMPS's own per-atom stress
    # (equal discs: the contact point is the bond's middle)
    i, j, force = read_bonds(folder / "bonds.dump", len(d["id"]))
    assert len(i) == meta["n_bonds"]
    x = np.column_stack([d["x"], d["y"]])
    from_bonds = contact_micro_stress(x, d["radius"], i, j, force)
    np.testing.assert_allclose(from_bonds[:, :2], micro[:, :2], rtol=0, atol=1e-9 * np.abs(expected).max())
    # LAMMPS's xy is sum s_x F_y, insitu's the symmetric part: they differ by the discs' residual torques
    np.testing.assert_allclose(from_bonds[:, 2], micro[:, 2], rtol=0, atol=1e-4 * np.abs(expected).max())
    stats = compare(folder)
    assert stats["insitu_difference"]["norm"] < 1e-3
    assert stats["lammps"]["quasi_static"] is True


# ----------------------------------------------------------- the paper's square
@pytest.fixture(scope="module")
def square_export(tmp_path_factory):
    out = tmp_path_factory.mktemp("lmp") / "square"
    meta = export_lammps(EXAMPLES / "paper_square.toml", out, progress=False)
    return out, meta


@needs_lmp
@pytest.mark.slow
def test_paper_square_in_lammps_on_one_and_two_ranks(square_export, tmp_path):
    out, meta = square_export
    results = {}
    for ranks in (1, 2):
        folder = tmp_path / f"ranks{ranks}"
        folder.mkdir()
        for f in meta["files"]:
            (folder / f).write_bytes((out / f).read_bytes())
        lammps_engine.run(folder, ranks=ranks)
        results[ranks] = compare(folder)
    for ranks, s in results.items():
        assert s["lammps"]["ranks"] == ranks
        assert s["lammps"]["quasi_static"] is True
        assert s["insitu_difference"]["norm"] < 0.01          # insitu's own result
        assert s["relative_error"]["norm"] < 0.01             # the target
    a, b = (np.array([results[k]["averaged"][c]["mean"] for c in ("sxx", "syy", "sxy")]) for k in (1, 2))
    assert np.abs(a - b).max() / np.abs(a).max() < 1e-6        # 2 ranks as 1


# --------------------------------------------------------- files and errors
def test_export_writes_the_stress_free_packing_its_bonds_and_the_loading(square_export):
    out, meta = square_export
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(meta["files"])
    text = (out / "data.insitu").read_text().splitlines()
    n, nb = meta["n_particles"], meta["n_bonds"]
    assert f"{n} atoms" in text and f"{nb} bonds" in text
    atoms = text.index("Atoms # bpm/sphere") + 2
    rows = np.array([ln.split() for ln in text[atoms:atoms + n]], float)
    assert rows.shape == (n, 8)
    with np.load(out / "insitu_lammps.npz") as z:
        r = z["r"]
    np.testing.assert_allclose(rows[:, 3], 2 * r, rtol=1e-15)
    # LAMMPS gives a 2D sphere 4/3 pi r^3 rho: the density written makes it insitu's disc mass
    mass = 4.0 / 3.0 * np.pi * r**3 * rows[:, 4]
    rho = load_scene(EXAMPLES / "paper_square.toml")["material"]["density"]
    porosity = 1.0 - np.pi * np.sum(r**2) / 25.0
    assert np.median(mass / (np.pi * r**2)) == pytest.approx(rho / (1 - porosity), rel=0.05)
    script = (out / "in.insitu").read_text()
    for line in ("bond_style      bpm/rotational break no smooth no", "fix             move all nve/bpm/sphere disc",
                 "fix             plane all enforce2d", "damping/cundall", f"run             {meta['n_load']}"):
        assert line in script
    m = meta["mapping"]
    # Ks tuned to the midpoint lever: within a few per cent of kt, the averaged means matched
    assert abs(m["Ks"] / m["kt"] - 1) < 0.05 and m["tuning"][-1]["mismatch"] < 2e-4


def test_compare_names_what_is_missing(tmp_path, square_export, capsys):
    assert main(["compare", "lammps", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err
    out, meta = square_export
    folder = tmp_path / "copy"
    folder.mkdir()
    for f in meta["files"]:
        (folder / f).write_bytes((out / f).read_bytes())
    assert main(["compare", "lammps", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "final.dump" in err and "lmp -in in.insitu" in err
    (folder / "final.dump").write_text("ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n5\n")
    assert main(["compare", "lammps", str(folder)]) == 2
    assert "final.dump" in capsys.readouterr().err
    assert main(["export", "abaqus", str(EXAMPLES / "paper_square.toml")]) == 2


def test_run_with_output_lammps_writes_the_export_beside_the_report(tmp_path):
    scene = load_scene(EXAMPLES / "paper_square.toml")
    scene["domain"]["polygon"] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
    scene["install"].update(strategy="static", rve_factor=3.0)
    scene["output"].update(lammps=True, vtk=False)
    from coupling.commands.run import run_scene

    report = run_scene(scene, out=tmp_path / "run", progress=False).report
    assert "lammps" in report["files"]
    meta = json.loads((tmp_path / "run" / "lammps" / "insitu_lammps.json").read_text())
    assert meta["n_particles"] == report["n_particles"]
    assert meta["insitu"]["averaged"]["syy"]["mean"] == pytest.approx(report["averaged"]["syy"]["mean"], rel=1e-12)
    assert meta["strategy"] == "A"                 # static exports the explicit run of the same state


@needs_lmp
def test_a_geostatic_zone_under_gravity_strategy_b_in_lammps(tmp_path):
    """Weights, a field target and strategy B (the boundary pushed, the interior following) in LAMMPS."""
    scene = {"name": "geo", "material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0},
             "virgin_stress": {"kind": "geostatic", "K0": 0.5, "surface_y": 0.0},
             "domain": {"polygon": [[-1.5, -26.0], [1.5, -26.0], [1.5, -20.0], [-1.5, -20.0]],
                        "fixed_point": [0.0, -23.0]},
             "particles": {"mean_radius": 0.06, "cv": 0.25, "seed": 2},
             "damping": {"alpha": 0.7, "xi": 0.1},
             "install": {"strategy": "B", "rve_factor": 3.0, "accuracy": 0.01}}
    out = tmp_path / "geo"
    meta = export_lammps(scene, out, progress=False)
    assert meta["strategy"] == "B" and meta["mapping"]["gravity"] is True
    assert "fix weight all gravity" in (out / "in.insitu").read_text()
    lammps_engine.run(out, ranks=2)
    s = compare(out)
    assert s["lammps"]["quasi_static"] is True
    assert s["insitu_difference"]["norm"] < 0.01
    assert s["relative_error"]["norm"] < 0.01
    # the field with its gradient, as insitu's own state has it
    assert s["field_error"]["rms"] <= meta["insitu"]["field_error"]["rms"] + 0.005
