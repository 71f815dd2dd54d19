"""The scene file: defaults filled in; every bad input named by key or file."""
import copy
import math

import pytest

from coupling.scene import SceneError, domain_loops, load_scene

BASE = {
    "material": {"E": 16.5e9, "nu": 0.19, "density": 2600.0},
    "virgin_stress": {"kind": "uniform", "sxx": -1.33e6, "syy": -6.0e6},
    "domain": {"polygon": [[-2.5, -2.5], [2.5, -2.5], [2.5, 2.5], [-2.5, 2.5]]},
    "particles": {"mean_radius": 0.0406},
}


def with_(section, key, value):
    s = copy.deepcopy(BASE)
    s.setdefault(section, {})[key] = value
    return s


def test_defaults_are_those_of_the_contract():
    s = load_scene(BASE)
    assert s["name"] == "scene"
    assert s["particles"] == {"mean_radius": 0.0406, "cv": 0.25, "seed": 1}
    assert s["contact"]["tolerance"] == 0.2 and s["contact"]["friction"] == 0.5
    assert math.isinf(s["contact"]["tensile_strength"])
    assert s["damping"] == {"alpha": 0.4, "xi": 0.8}
    assert s["install"]["strategy"] == "A" and s["install"]["dt_safety"] == 0.5
    assert s["install"]["accuracy"] == 0.005 and s["install"]["rve_factor"] == 4.0
    assert s["domain"]["fixed_point"] == [0.0, 0.0]
    assert domain_loops(s)[0].shape == (4, 2)


@pytest.mark.parametrize("section, key, value, named", [
    ("material", "E", -1.0, "material.E"),
    ("material", "E", float("inf"), "material.E"),
    ("material", "nu", 0.5, "material.nu"),
    ("material", "density", "heavy", "material.density"),
    ("particles", "cv", 0.7, "particles.cv"),
    ("particles", "seed", 1.5, "particles.seed"),
    ("particles", "mean_radius", float("nan"), "particles.mean_radius"),
    ("contact", "tolerance", -0.1, "contact.tolerance"),
    ("contact", "kn_typo", 1e9, "contact.kn_typo"),
    ("install", "strategy", "C", "install.strategy"),
    ("install", "calibrate", 1, "install.calibrate"),
    ("damping", "alpha", 1.0, "damping.alpha"),
    ("domain", "polygon", [[0, 0], [1, 0]], "domain.polygon"),
    ("domain", "polygon", [[0, 0], [1, 0], [1, "a"]], "domain.polygon[2][1]"),
    ("domain", "fixed_point", [0.0], "domain.fixed_point"),
    ("virgin_stress", "kind", "lithostatic", "virgin_stress.kind"),
])
def test_bad_values_are_named(section, key, value, named):
    with pytest.raises(SceneError) as e:
        load_scene(with_(section, key, value))
    assert str(e.value).startswith(named + ":")


def test_missing_and_unknown_sections():
    s = copy.deepcopy(BASE)
    del s["material"]
    with pytest.raises(SceneError, match=r"^\[material\]: required"):
        load_scene(s)
    s = copy.deepcopy(BASE)
    del s["particles"]["mean_radius"]
    with pytest.raises(SceneError, match=r"^particles.mean_radius: required"):
        load_scene(s)
    with pytest.raises(SceneError, match=r"^materials: unknown section or key; did you mean 'material'\?"):
        load_scene(dict(BASE, materials={}))
    with pytest.raises(SceneError, match=r"^particles.mean_radii: unknown key; did you mean 'mean_radius'\?"):
        load_scene(with_("particles", "mean_radii", 0.04))
    with pytest.raises(SceneError, match=r"^install.xyz: unknown key \(known: "):        # nothing near: no guess
        load_scene(with_("install", "xyz", 1))
    s = copy.deepcopy(BASE)
    del s["domain"]
    with pytest.raises(SceneError, match=r"^domain.polygon: required"):
        load_scene(s)


def test_files(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[material\nE = 1")
    with pytest.raises(SceneError, match=r"bad.toml: not valid TOML"):
        load_scene(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SceneError, match=r"bin.toml: not"):
        load_scene(binary)
    good = tmp_path / "tunnel-a.toml"
    good.write_text('[material]\nE = 1e9\nnu = 0.2\ndensity = 2500.0\n'
                    '[virgin_stress]\nkind = "farfield"\n'
                    '[domain]\npolygon = [[0, 0], [1, 0], [1, 1]]\n'
                    '[particles]\nmean_radius = 0.01\n'
                    '[farfield]\npoints = "missing.csv"\n')
    with pytest.raises(SceneError, match=r"^farfield.points: file not found"):
        load_scene(good)
    good.write_text(good.read_text().replace('[farfield]\npoints = "missing.csv"\n', "")
                    .replace('"farfield"', '"geostatic"'))
    assert load_scene(good)["name"] == "tunnel-a"


def test_shipped_examples_are_valid():
    from pathlib import Path
    for f in sorted((Path(__file__).parent.parent / "examples").glob("*.toml")):
        s = load_scene(f)
        assert s["name"] == f.stem
