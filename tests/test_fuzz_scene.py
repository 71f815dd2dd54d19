"""The scene parser fuzzed: whatever an engineer writes, ``insitu check`` exits 0 or 2 with one clear message.

Generated documents go through the real command line (``coupling.cli.main``, in
process): random TOML documents, random bytes, and random mutations of the
shipped examples (keys deleted, renamed, retyped; NaN, inf, negative, huge and
empty values; units off by 1e6; polygons self-intersecting, open, clockwise,
with duplicate points; holes outside or crossing). Every case must end with
exit 0 ("scene valid") or exit 2 with exactly one stderr line naming what is
wrong -- never a traceback, and never a hang (a watchdog ends the test run
with every thread's stack if one case takes longer than ``HANG_SECONDS``).

The runs are derandomised: the same cases on every run. Counts (README
"Reliability"): 4 000 mutations + 1 000 random documents + 200 random byte/text
files through ``check --quick``, and 300 mutations through the full ``check``
(which packs a sample of 2 000 discs for the time step).
"""
import copy
import faulthandler
import math
import sys
import tomllib
import warnings
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="the fuzz tests need hypothesis (pip install '.[test]')")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from coupling import cli  # noqa: E402
from coupling.scene import SCHEMA  # noqa: E402

from _toml import dumps  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
DOCS = {p.stem: tomllib.loads(p.read_text()) for p in sorted(EXAMPLES.glob("*.toml"))}
HANG_SECONDS = 120
SECTIONS = [*SCHEMA, "name"]
KEYS = sorted({k for t in SCHEMA.values() for k in t} | {"width", "height", "depth", "radius", "ring",
                                                          "h_fine", "h_coarse", "shape", "core", "dem_polygon"})


def fuzz_settings(n):
    return settings(max_examples=n, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                           HealthCheck.data_too_large, HealthCheck.filter_too_much])


def check_exits_cleanly(text, tmp_path, capsys, quick=True):
    """Write ``text`` (str or bytes) as a scene, run ``insitu check``; assert exit 0 or 2 with one message."""
    path = tmp_path / "fuzzed.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    capsys.readouterr()
    faulthandler.dump_traceback_later(HANG_SECONDS, exit=True, file=sys.__stderr__)
    try:
        with warnings.catch_warnings():          # a warning would print lines of its own: a failure here
            warnings.simplefilter("error")
            warnings.simplefilter("default", DeprecationWarning)
            rc = cli.main(["check", "--quick", str(path)] if quick else ["check", str(path)])
    finally:
        faulthandler.cancel_dump_traceback_later()
    out, err = capsys.readouterr()
    if hypothesis.currently_in_test_context():
        hypothesis.event(f"exit {rc}")
    assert rc in (0, 2), (rc, err, text)
    assert "Traceback" not in err and "Traceback" not in out
    if rc == 0:
        assert "scene valid" in out and err == "", (out, err)
    else:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("insitu: ") and len(lines[0]) > 15, (err, text)
    return rc, err


# ----------------------------------------------------------------- values and documents
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 5e-324, 1e-300,
                           "", [], {}, True, False, 0, -1, 2**62, "nan"])
text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
scalars = st.one_of(finite, special, st.integers(-2**63, 2**63 - 1), st.booleans(), text)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(text, inner, max_size=3)),
                      max_leaves=8)
points = st.lists(st.lists(st.one_of(finite, special), min_size=0, max_size=3), max_size=7)


def names(known):
    return st.one_of(st.sampled_from(known), text)


tables = st.dictionaries(names(KEYS), st.one_of(values, points), max_size=8)
documents = st.dictionaries(names(SECTIONS), st.one_of(tables, values), max_size=8)


# ----------------------------------------------------------------- mutations of the examples
def paths(doc, prefix=()):
    """Every key path in the document: sections, keys, sub-table keys."""
    out = []
    for k, v in doc.items():
        out.append(prefix + (k,))
        if isinstance(v, dict):
            out += paths(v, prefix + (k,))
    return out


def parent(doc, path):
    for k in path[:-1]:
        doc = doc[k]
    return doc


def scaled(v, f):
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        return v * f
    if isinstance(v, list):
        return [scaled(x, f) for x in v]
    return v


def polygon_mutation(data, poly):
    """Broken or merely awkward outlines: clockwise, bow-tie, open, duplicate or collinear points..."""
    p = [[float(c) for c in q[:2]] for q in poly]
    n = len(p)
    kind = data.draw(st.sampled_from(["clockwise", "bowtie", "open", "duplicate", "closed", "empty", "collinear",
                                      "spike", "tiny", "shuffle", "one_nan", "three_d"]), label="polygon")
    if kind == "clockwise":
        return p[::-1]
    if kind == "bowtie":
        i = data.draw(st.integers(0, n - 1))
        j = (i + data.draw(st.integers(1, n - 1))) % n
        p[i], p[j] = p[j], p[i]
        return p
    if kind == "open":
        return p[:data.draw(st.integers(0, 2))]
    if kind == "duplicate":
        i = data.draw(st.integers(0, n - 1))
        return p[:i + 1] + [p[i]] * data.draw(st.integers(1, 3)) + p[i + 1:]
    if kind == "closed":
        return p + [p[0]]
    if kind == "empty":
        return []
    if kind == "collinear":
        return [[float(k), 0.0] for k in range(n)]
    if kind == "spike":
        i = data.draw(st.integers(0, n - 1))
        return p[:i + 1] + [[p[i][0] * 1e3 + 1.0, p[i][1]], p[i]] + p[i + 1:]
    if kind == "tiny":
        return [[q[0] * 1e-9, q[1] * 1e-9] for q in p]
    if kind == "shuffle":
        return data.draw(st.permutations(p))
    if kind == "one_nan":
        p[data.draw(st.integers(0, n - 1))][data.draw(st.integers(0, 1))] = math.nan
        return p
    return [q + [0.0] for q in p]                 # three coordinates per point


def mutate(data, doc):
    """One random change to the document, in place."""
    op = data.draw(st.sampled_from(["delete", "rename", "retype", "special", "scale", "polygon", "hole",
                                    "extra", "section"]), label="op")
    hypothesis.event(f"mutation {op}")
    if op in ("polygon", "hole"):
        if not isinstance(doc.get("domain"), dict):
            doc["domain"] = {}
        dom = doc["domain"]
        poly = dom.get("polygon")
        if not (isinstance(poly, list) and len(poly) >= 3
                and all(isinstance(q, list) and len(q) >= 2 and all(type(c) in (int, float) for c in q[:2])
                        for q in poly)):
            poly = [[-2.5, -2.5], [2.5, -2.5], [2.5, 2.5], [-2.5, 2.5]]
        if op == "polygon":
            dom["polygon"] = polygon_mutation(data, poly)
        else:
            xs, ys = [q[0] for q in poly], [q[1] for q in poly]
            cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
            w = data.draw(st.floats(0.01, 2.0)) * (max(xs) - min(xs))
            dx, dy = data.draw(st.floats(-1.5, 1.5)) * w, data.draw(st.floats(-1.5, 1.5)) * w
            hole = [[cx + dx - w / 2, cy + dy - w / 2], [cx + dx + w / 2, cy + dy - w / 2],
                    [cx + dx + w / 2, cy + dy + w / 2], [cx + dx - w / 2, cy + dy + w / 2]]
            if data.draw(st.booleans()):
                hole = polygon_mutation(data, hole)
            if not isinstance(dom.get("holes"), list):
                dom["holes"] = []
            dom["holes"].append(hole)
        return
    if op == "extra":
        table = data.draw(st.sampled_from([doc] + [v for v in doc.values() if isinstance(v, dict)]))
        table[data.draw(names(KEYS))] = data.draw(values)
        return
    if op == "section":
        doc[data.draw(names(SECTIONS))] = data.draw(st.one_of(tables, values))
        return
    all_paths = paths(doc)
    if not all_paths:
        return
    path = data.draw(st.sampled_from(all_paths), label="path")
    table, k = parent(doc, path), path[-1]
    if op == "delete":
        del table[k]
    elif op == "rename":
        new = data.draw(st.one_of(text, st.just(k[:-1]), st.just(k.upper()), st.just(k + "s"),
                                  st.sampled_from(KEYS)))
        table[new] = table.pop(k)
    elif op == "retype":
        table[k] = data.draw(values)
    elif op == "special":
        table[k] = data.draw(special)
    else:
        table[k] = scaled(table[k], data.draw(st.sampled_from([1e6, 1e-6, -1.0, 1e3, 1e-3])))


@fuzz_settings(4000)
@given(data=st.data())
def test_mutated_examples_exit_0_or_2_with_one_message(data, tmp_path, capsys):
    name = data.draw(st.sampled_from(sorted(DOCS)), label="example")
    doc = copy.deepcopy(DOCS[name])
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        mutate(data, doc)
    check_exits_cleanly(dumps(doc), tmp_path, capsys)


@fuzz_settings(1000)
@given(doc=documents)
def test_random_documents_exit_0_or_2_with_one_message(doc, tmp_path, capsys):
    check_exits_cleanly(dumps(doc), tmp_path, capsys)


@fuzz_settings(200)
@given(raw=st.one_of(st.binary(max_size=200), text.map(str), st.text(max_size=200)))
def test_random_bytes_and_text_exit_2_with_one_message(raw, tmp_path, capsys):
    if isinstance(raw, str):
        raw = raw.encode("utf-8")
    check_exits_cleanly(raw, tmp_path, capsys)


@fuzz_settings(300)
@given(data=st.data())
def test_mutated_examples_through_the_full_check(data, tmp_path, capsys):
    """The full check also packs a sample and measures the time step: still 0 or 2, one message."""
    doc = copy.deepcopy(DOCS[data.draw(st.sampled_from(["paper_square", "paper_arbitrary"]))])
    mutate(data, doc)
    check_exits_cleanly(dumps(doc), tmp_path, capsys, quick=False)


def test_the_fuzzer_reaches_both_outcomes_and_names_keys(tmp_path, capsys):
    """The generators are not vacuous: unmutated examples pass, classic mistakes are named."""
    for name, doc in DOCS.items():
        assert check_exits_cleanly(dumps(doc), tmp_path, capsys)[0] == 0, name
    square = DOCS["paper_square"]
    cases = [
        (("particles", "mean_radius"), math.nan, "particles.mean_radius"),
        (("material", "E"), -1.0, "material.E"),
        (("domain", "polygon"), [[0, 0], [1, 1], [1, 0], [0, 1]], "domain.polygon"),
        (("domain", "polygon"), [[0, 0], [1, 0]], "domain.polygon"),
        (("particles", "mean_radius"), 0.0406e-3, "particles.mean_radius"),     # mm taken for m: 5e9 discs
        (("virgin_stress", "syy"), -6.0e12, "virgin_stress.syy"),               # MPa written as if Pa were MPa
    ]
    for path, v, word in cases:
        doc = copy.deepcopy(square)
        parent(doc, path)[path[-1]] = v
        rc, err = check_exits_cleanly(dumps(doc), tmp_path, capsys)
        assert rc == 2 and word in err, (path, v, err)
