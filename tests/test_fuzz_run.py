"""Fuzzing past the scene parser: whole runs of small scenes, and the mesh and stress-points readers.

* ``insitu run`` on mutated small scenes (about 200 discs, static or explicit):
  exit 2 with one line, or a complete report whose verdict matches the exit
  status -- ``converged`` only when every figure it judges holds, every
  number finite (JSON has no NaN), the output folder whole;
* ``fem.read_msh`` on damaged meshes (truncated, bytes flipped, numbers
  replaced, node tags of 0 or below): a mesh whose every index is a node it
  has, or a ``MeshError`` naming the file;
* ``fem.PointStress.from_file`` on damaged CSV and NPZ files: finite points
  and stresses, or a ``ValueError`` naming the file.

Derandomised (the same cases every run). Counts in README "Reliability".
"""
import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="the fuzz tests need hypothesis (pip install '.[test]')")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from coupling import cli  # noqa: E402

from _scenes import SMALL_RUN  # noqa: E402
from _toml import dumps  # noqa: E402

SMALL = tomllib.loads(SMALL_RUN.format(nu=0.19).replace("1.0", "0.55") + """
[install]
strategy = "static"
accuracy = 0.02
loading_time = 2e-4
relax_time = 1e-3
[damping]
alpha = 0.7
xi = 0.1
""")
SMALL["virgin_stress"]["sxy"] = 0.5e6

#: what a mutation may set, per key: values a careless user writes, and edge values
CHOICES = {
    ("virgin_stress", "kind"): ["uniform", "geostatic"],
    ("virgin_stress", "sxx"): [0.0, -1.0, 1e6, -1e9, 3e6],
    ("virgin_stress", "syy"): [0.0, -2.0, -6e6, 5e6, -1e10],
    ("virgin_stress", "sxy"): [0.0, 2e6, -1e3],
    ("virgin_stress", "K0"): [0.0, 1.0, 3.0],
    ("virgin_stress", "surface_y"): [10.0, 1.0, -1.0],
    ("material", "E"): [1e3, 1e6, 1e11, 1e13],
    ("material", "nu"): [0.0, 0.1, 0.25, 0.49, -0.5],
    ("material", "density"): [1.0, 1e5],
    ("particles", "mean_radius"): [0.02, 0.08, 0.3, 1.0, 1000.0],
    ("particles", "cv"): [0.0, 0.1, 0.6],
    ("particles", "seed"): [0, 7, 2**31],
    ("contact", "kn"): [1e3, 1e9, 1e16],
    ("contact", "kt_kn"): [0.0, 0.5, 10.0],
    ("contact", "tensile_strength"): [0.0, 1e3, 1e12],
    ("contact", "shear_strength"): [0.0, 1e4],
    ("contact", "tolerance"): [0.0, 1.0],
    ("install", "strategy"): ["static", "static", "A", "B", "auto"],
    ("install", "accuracy"): [1e-9, 0.5],
    ("install", "calibrate"): [True, False],
    ("install", "rve_factor"): [0.5, 2.0, 50.0],
    ("install", "loading_time"): [1e-5, 1e-3],
    ("install", "relax_time"): [0.0, 1e-4],
    ("install", "dt_safety"): [0.2, 1.0],
    ("damping", "alpha"): [0.0, 0.9],
    ("damping", "xi"): [0.0, 2.0],
    ("domain", "fixed_point"): [[0.0, 0.0], [-5.0, 3.0], [1e3, 1e3]],
    ("domain", "polygon"): [[[0.0, 0.0], [2.0, 0.0], [0.0, 1.2]], [[0, 0], [1.4, 0], [1.4, 0.2], [0, 0.2]],
                            [[0, 0], [1.5, 0], [1.5, 1.5], [0.75, 0.3], [0, 1.5]]],
    ("domain", "holes"): [[[[0.5, 0.5], [0.9, 0.5], [0.9, 0.9], [0.5, 0.9]]]],
}


def finite_numbers(obj, where="report"):
    """Assert every number in a JSON document is finite (null allowed)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            finite_numbers(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for k, v in enumerate(obj):
            finite_numbers(v, f"{where}[{k}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), where


def judged(report):
    """What ``converged`` promises, checked from the report's own figures."""
    ok = report["relative_error"]["norm"] <= report["accuracy"]
    ok &= report["quasi_static"]["reached"] and report["bonds"]["n_broken"] == 0
    ok &= report["field_error"]["n_interior"] > 0
    return bool(ok)


def run_exits_cleanly(doc, tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(dumps(doc), encoding="utf-8")
    out = tmp_path / "out"
    capsys.readouterr()
    rc = cli.main(["run", str(path), "--out", str(out)])
    stdout, err = capsys.readouterr()
    if hypothesis.currently_in_test_context():
        hypothesis.event(f"exit {rc}")
    assert rc in (0, 2, 3, 4), (rc, err)
    assert "Traceback" not in err
    messages = [ln for ln in err.splitlines() if ln.startswith("insitu: ")]
    if rc in (2, 4):
        assert len(messages) == 1, err
        assert not out.exists() or (out / "report.json").is_file()        # never half a folder
        return rc
    assert messages == [], err
    text = (out / "report.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    report = json.loads(text)
    finite_numbers(report)
    assert report["converged"] == (rc == 0) and report["strategy"] in ("static", "A", "B")
    if report["converged"]:
        assert judged(report), report["reason"]
    listed = json.loads((out / ".insitu-output.json").read_text())["files"]
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(listed)
    return rc


@settings(max_examples=40, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_runs_of_mutated_small_scenes_end_cleanly(data, tmp_path, capsys):
    doc = copy.deepcopy(SMALL)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        (section, key) = data.draw(st.sampled_from(sorted(CHOICES)), label="key")
        doc.setdefault(section, {})[key] = data.draw(st.sampled_from(CHOICES[(section, key)]), label="value")
    if doc["virgin_stress"]["kind"] == "geostatic":
        for k in ("sxx", "syy", "sxy"):
            doc["virgin_stress"].pop(k, None)
    else:
        for k in ("K0", "surface_y", "sxx_tectonic"):
            doc["virgin_stress"].pop(k, None)
    run_exits_cleanly(doc, tmp_path, capsys)


def test_the_run_fuzzer_reaches_every_outcome(tmp_path, capsys):
    """Not vacuous: the base scene converges, a weak bond strength does not, a huge radius is refused."""
    assert run_exits_cleanly(copy.deepcopy(SMALL), tmp_path, capsys) == 0
    weak = copy.deepcopy(SMALL)
    weak["contact"] = {"tensile_strength": 1e3, "shear_strength": 1e3}
    weak["install"]["strategy"] = "A"
    assert run_exits_cleanly(weak, tmp_path, capsys) == 3
    big = copy.deepcopy(SMALL)
    big["particles"]["mean_radius"] = 1000.0
    assert run_exits_cleanly(big, tmp_path, capsys) == 2


# ----------------------------------------------------------------- the mesh reader
@pytest.fixture(scope="module")
def mesh_text(tmp_path_factory):
    from fem import tunnel_mesh
    path = tunnel_mesh(tmp_path_factory.mktemp("m") / "t.msh", width=20, height=20, depth=10, radius=1.0,
                       ring=0.6, h_fine=1.0, h_coarse=5.0)
    return Path(path).read_bytes()


def damage(data, raw):
    kind = data.draw(st.sampled_from(["truncate", "flip", "number", "tag", "line", "zero_tag"]), label="damage")
    hypothesis.event(f"mesh {kind}")
    if kind == "truncate":
        return raw[:data.draw(st.integers(0, len(raw) - 1))]
    if kind == "flip":
        k = data.draw(st.integers(0, len(raw) - 1))
        return raw[:k] + bytes([raw[k] ^ data.draw(st.integers(1, 255))]) + raw[k + 1:]
    text = raw.decode()
    lines = text.splitlines()
    k = data.draw(st.integers(0, len(lines) - 1))
    if kind == "line":
        del lines[k]
    else:
        words = lines[k].split()
        if words:
            j = data.draw(st.integers(0, len(words) - 1))
            words[j] = {"number": data.draw(st.sampled_from(["nan", "1e400", "x", "-1", "99999999"])),
                        "tag": str(-data.draw(st.integers(0, 5))),
                        "zero_tag": "0"}[kind]
            lines[k] = " ".join(words)
    return ("\n".join(lines) + "\n").encode()


@settings(max_examples=1000, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_damaged_mesh_is_read_whole_or_refused_naming_the_file(data, mesh_text, tmp_path):
    from fem import MeshError, read_msh
    path = tmp_path / "damaged.msh"
    path.write_bytes(damage(data, mesh_text))
    try:
        m = read_msh(path)
    except MeshError as e:
        assert "damaged.msh" in str(e)
        hypothesis.event("refused")
        return
    hypothesis.event("read")
    assert np.all(np.isfinite(m.p)) and m.t.min() >= 0 and m.t.max() < len(m.p)
    for edges in m.lines.values():
        assert edges.min(initial=0) >= 0 and edges.max(initial=0) < len(m.p)


def test_a_mesh_whose_node_section_lists_no_nodes_is_refused_naming_the_file(mesh_text, tmp_path):
    # found by the fuzzer above: "$Nodes" declaring -1 blocks left no node tags, and the refusal
    # itself crashed taking the minimum of none
    from fem import MeshError, read_msh
    lines = mesh_text.decode().splitlines()
    k = lines.index("$Nodes") + 1
    lines[k] = " ".join(["-1"] + lines[k].split()[1:])
    path = tmp_path / "no-nodes.msh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshError, match="no-nodes.msh"):
        read_msh(path)


# ----------------------------------------------------------------- the stress-points reader
CSV = "x,y,sxx,syy,sxy\n" + "\n".join(f"{x},{y},{-1e6 - y},{-2e6},{0.0}" for x in range(4) for y in range(4)) + "\n"


@settings(max_examples=1000, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_damaged_stress_points_are_read_whole_or_refused_naming_the_file(data, tmp_path):
    from fem import PointStress
    kind = data.draw(st.sampled_from(["csv_bytes", "csv_cell", "csv_line", "npz_bytes", "npz_array"]))
    hypothesis.event(kind)
    if kind.startswith("csv"):
        path = tmp_path / "p.csv"
        if kind == "csv_bytes":
            raw = bytearray(CSV.encode())
            for _ in range(data.draw(st.integers(1, 4))):
                raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
            path.write_bytes(bytes(raw))
        else:
            lines = CSV.splitlines()
            k = data.draw(st.integers(0, len(lines) - 1))
            if kind == "csv_line":
                lines.insert(k, data.draw(st.sampled_from(["", ",,,,", "1,2,3", "# note", "1,2,3,4,5,6", "x,y"])))
            else:
                cells = lines[k].split(",")
                cells[data.draw(st.integers(0, len(cells) - 1))] = data.draw(
                    st.sampled_from(["nan", "inf", "", "1e999", "0x10", " 3 ", "1,5", "é"]))
                lines[k] = ",".join(cells)
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    else:
        path = tmp_path / "p.npz"
        cols = {c: np.arange(16.0) + k for k, c in enumerate(("x", "y", "sxx", "syy", "sxy"))}
        cols["y"] = np.repeat(np.arange(4.0), 4)
        cols["x"] = np.tile(np.arange(4.0), 4)
        if kind == "npz_array":
            c = data.draw(st.sampled_from(sorted(cols)))
            cols[c] = data.draw(st.sampled_from([np.array(["a"] * 16), np.zeros(3), np.full(16, np.nan),
                                                 np.zeros((4, 4)), np.array([], float)]))
        np.savez(path, **cols)
        if kind == "npz_bytes":
            raw = path.read_bytes()
            cut = data.draw(st.integers(0, len(raw)))
            path.write_bytes(raw[:cut] + bytes(data.draw(st.binary(max_size=16))))
    try:
        ps = PointStress.from_file(path)
    except ValueError as e:
        assert path.name in str(e) and "\n" not in str(e)
        hypothesis.event("refused")
        return
    hypothesis.event("read")
    assert np.all(np.isfinite(ps.xy)) and np.all(np.isfinite(ps.stress)) and len(ps.xy) >= 3
