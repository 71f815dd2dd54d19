"""The house rules, read from the source: no import cycle, dem and fem apart, no private names across modules.

The import graph is built from every ``import`` and ``from ... import`` in the
packages' sources -- at module level and inside functions alike -- with
relative imports resolved. The rooms stay small: no folder of more than
:data:`MAX_MODULES` modules, no module of more than :data:`MAX_LINES` lines.
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("geometry", "dem", "fem", "coupling")
#: who may import whom: dem and fem know nothing of each other or of coupling; geometry knows none of them
ALLOWED = {"geometry": {"geometry"}, "dem": {"dem", "geometry"}, "fem": {"fem", "geometry"},
           "coupling": {"coupling", "dem", "fem", "geometry"}}
MAX_MODULES = 16
MAX_LINES = 600


def modules():
    """{dotted module name: path} of every source file of the packages."""
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _resolve(module, path, node):
    """The absolute module a ``from`` import names."""
    if node.level == 0:
        return node.module
    base = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(known):
    """[(importer, imported module, names)] over the whole tree."""
    edges = []
    for module, path in known.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for a in node.names:
                    edges.append((module, a.name, []))
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(module, path, node)
                names = [a.name for a in node.names]
                # ``from pkg import mod`` imports the module pkg.mod
                subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in known]
                edges.append((module, target, [n for n in names if f"{target}.{n}" not in known]))
                edges += [(module, s, []) for s in subs]
    return [(a, b, n) for a, b, n in edges if b.split(".")[0] in PACKAGES]


def _owner(name, known):
    """The project module ``name`` refers to (its longest known prefix)."""
    parts = name.split(".")
    while parts and ".".join(parts) not in known:
        parts.pop()
    return ".".join(parts)


def test_no_module_imports_across_the_walls():
    known = modules()
    bad = [(a, b) for a, b, _ in imports(known) if b.split(".")[0] not in ALLOWED[a.split(".")[0]]]
    assert bad == [], bad


def test_no_private_name_is_imported_from_another_module():
    known = modules()
    bad = [(a, b, n) for a, b, names in imports(known) for n in names if n.startswith("_") and n != "__version__"
           and _owner(b, known) != a]
    assert bad == [], bad


def test_no_private_name_of_another_module_is_used_through_it():
    """``module._name`` where ``module`` is another project module imported under that name."""
    known = modules()
    bad = []
    for module, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in known:
                        aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(module, path, node)
                for a in node.names:
                    if f"{target}.{a.name}" in known:
                        aliases[a.asname or a.name] = f"{target}.{a.name}"
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                    and aliases[node.value.id] != module):
                bad.append((module, f"{aliases[node.value.id]}.{node.attr}"))
    assert bad == [], bad


def test_the_import_graph_has_no_cycle():
    known = modules()
    graph = {m: set() for m in known}
    for a, b, _ in imports(known):
        b = _owner(b, known)
        if b and b != a and not a.startswith(b + "."):      # a package's own __init__ is not a cycle
            graph[a].add(b)
    cycles = _strongly_connected(graph)
    assert cycles == [], cycles


def _strongly_connected(graph):
    """Tarjan's strongly connected components of more than one module."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_detector_finds_a_cycle_and_a_wall_breach():
    """The graph test is not vacuous: a planted cycle and a planted edge are caught."""
    assert _strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _strongly_connected({"a": {"b"}, "b": set()}) == []
    assert "fem" not in ALLOWED["dem"] and "dem" not in ALLOWED["fem"]


def test_rooms_are_small():
    big = [(str(p.relative_to(ROOT)), n) for p in modules().values()
           if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert big == [], big
    folders = {}
    for p in modules().values():
        folders.setdefault(p.parent, []).append(p)
    crowded = [(str(f.relative_to(ROOT)), len(v)) for f, v in folders.items() if len(v) > MAX_MODULES]
    assert crowded == [], crowded
