"""The import graph keeps Newton and continuation generic (they know nothing about harmonic balance)."""

import ast
import pathlib

import pytest

HB = pathlib.Path(__file__).resolve().parents[1] / "hbcore"
HB_SPECIFIC = {"fourier", "system", "compile", "residual", "elements", "analysis", "results",
               "timedomain", "condensation", "stability", "branches", "scenes", "plugins", "models"}


def _hbcore_imports(path):
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level >= 1:  # relative: from .x import y / from . import x
                if mod:
                    out.add(mod.split(".")[0])
                else:
                    out.update(alias.name for alias in node.names)
            elif mod.startswith("hbcore"):
                parts = mod.split(".")
                out.add(parts[1] if len(parts) > 1 else "__init__")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("hbcore"):
                    parts = alias.name.split(".")
                    out.add(parts[1] if len(parts) > 1 else "__init__")
    return out


def _sources(module):
    """The file of a module, or every file of a package."""
    path = HB / module
    return sorted(path.glob("*.py")) if path.is_dir() else [HB / f"{module}.py"]


@pytest.mark.parametrize("module", ["newton", "continuation"])
def test_generic_solvers_import_nothing_about_harmonic_balance(module):
    files = _sources(module)
    assert files and all(f.is_file() for f in files)
    for path in files:
        imported = _hbcore_imports(path)
        # (``plot`` is allowed: Branch.plot draws with hbcore.plot, which imports nothing)
        forbidden = HB_SPECIFIC | {"__init__", "sweep", "steady"}
        assert not imported & forbidden, f"{path} must stay generic but imports {sorted(imported & forbidden)}"


def _module_graph():
    """Edges module -> hbcore module for every relative import, function-level ones included,
    and the private names (``_x``) imported from another module."""
    def name(p):
        parts = list(p.relative_to(HB).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts) or "hbcore"

    modules = {name(p): p for p in HB.rglob("*.py")}
    graph, private = {}, []
    for mod, path in modules.items():
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        if mod == "hbcore":
            package = []
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.level):
                continue
            base = package[:len(package) - (node.level - 1)] + ([node.module] if node.module else [])
            target = ".".join(base) or "hbcore"
            for alias in node.names:
                full = f"{target}.{alias.name}" if target != "hbcore" else alias.name
                if full in modules:
                    deps.add(full)
                    continue
                deps.add(target)
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    private.append(f"{mod} imports {target}.{alias.name}")
        graph[mod] = deps - {mod}
    return graph, private


def _cycle_through(graph, start):
    """A shortest import cycle through ``start`` (package __init__ re-exports ignored), or None."""
    frontier, seen = [[start]], {start}
    while frontier:
        path = frontier.pop(0)
        for dep in sorted(graph.get(path[-1], ())):
            if dep == "hbcore" or dep == start.split(".")[0] and "." in start:
                continue
            if dep == start:
                return path + [dep]
            if dep not in seen:
                seen.add(dep)
                frontier.append(path + [dep])
    return None


def test_the_result_and_sweep_layers_have_no_import_cycle():
    """results -> accuracy -> analysis -> results was one (issue 12): results import no solver."""
    graph, _ = _module_graph()
    assert not graph["results"] & {"accuracy", "analysis", "sweep", "steady", "branches", "maps"}
    for module in ("results", "analysis", "accuracy", "sweep", "steady", "branches", "maps", "plot",
                   "continuation.stepper", "continuation.drivers", "continuation.events"):
        assert _cycle_through(graph, module) is None, " -> ".join(_cycle_through(graph, module))


def _import_cycles(graph):
    """Every strongly connected component of more than one module (Tarjan), sorted.

    Edges to the package root ``hbcore`` and from a submodule to its own package (``continuation.x``
    -> ``continuation``: the package's ``__init__`` only re-exports) are left out; every other edge
    counts, function-level (lazy) imports included, since a lazy import hides a cycle, not removes it.
    """
    def deps(mod):
        return sorted(d for d in graph.get(mod, ()) if d != "hbcore" and d in graph and not mod.startswith(d + "."))

    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in deps(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for mod in sorted(graph):
        if mod != "hbcore" and mod not in index:
            visit(mod)
    return sorted(out)


def test_no_import_cycle_among_hbcore_modules():
    """Any cycle fails (elements <-> switching and plugins <-> stability were the last two)."""
    graph, _ = _module_graph()
    cycles = _import_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(
        " -> ".join(_cycle_through(graph, c[0]) or c) for c in cycles)


def test_the_cycle_check_finds_a_planted_cycle():
    """The check itself can fail: a planted two-module and three-module cycle are both found."""
    graph, _ = _module_graph()
    planted = {k: set(v) for k, v in graph.items()}
    planted["fourier"].add("orbit.harmonic")     # orbit.harmonic -> fourier exists
    planted["newton"].add("continuation.stepper")  # stepper -> options -> newton exists
    cycles = _import_cycles(planted)
    assert any({"fourier", "orbit.harmonic"} <= set(c) for c in cycles), cycles
    assert any({"newton", "continuation.stepper"} <= set(c) for c in cycles), cycles


def test_no_module_imports_another_modules_private_names():
    _, private = _module_graph()
    assert not private, private


def test_residual_is_the_only_core_stage_joining_basis_and_laws():
    """Stages below the residual do not reach up the pipeline."""
    assert "residual" not in _hbcore_imports(HB / "fourier.py")
    assert not _hbcore_imports(HB / "fourier.py") & {"elements", "compile", "system", "analysis"}
    for path in _sources("elements"):
        assert not _hbcore_imports(path) & {"residual", "orbit", "analysis", "fourier"}, path
    assert not _hbcore_imports(HB / "compile.py") & {"residual", "analysis", "fourier", "system"}


def test_library_does_not_print():
    offenders = []
    for path in sorted(HB.rglob("*.py")):
        if path.name == "cli.py":  # the command line writes to stdout by design
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                offenders.append(f"{path.name}:{node.lineno}")
    assert not offenders, f"use logging, not print: {offenders}"
