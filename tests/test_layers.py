"""The layers of hbcore, enforced (docs/architecture.md draws them).

Every module of ``hbcore/`` belongs to one layer; a module may import from its own layer and
from the layers below it, never from a layer above (function-level imports count: a lazy import
hides a dependency, it does not remove it).  Bottom to top::

    foundation      errors, validation, memory guard, threads, atomic I/O, progress, the safe
                    parser, the linear-solver kernels, the moved-module aliases, hookspecs
    results         status, curves, results, plot: data and drawing, no solver
    declaration     system, elements, compile, switching laws, the Fourier basis
    solvers         newton, continuation: generic, know nothing about harmonic balance
    orbit           hbcore.orbit, the discretisations: the orbit problems, their element
                    assembly and constraints
    analysis        hbcore.analysis, stability, the torus and time-domain drivers
    application     plugins, scenes, built-in plugin, models, command line, the package root

``declaration`` and ``solvers`` are side by side: neither imports the other.
"""

import ast
import functools
import pathlib
import re

import pytest

HB = pathlib.Path(__file__).resolve().parents[1] / "hbcore"

#: layer -> module names (a package name covers its submodules).
LAYERS = {
    "foundation": {"errors", "_validate", "_memory", "_threads", "_io", "_progress", "_parse", "_krylov",
                   "_moved", "_fft", "hookspecs", "stability_method"},
    "results": {"status", "curves", "results", "time_results", "plot", "modal"},
    "declaration": {"compile", "switching", "elements", "system", "fourier", "fourier_lowrank"},
    "solvers": {"newton", "continuation", "solvers"},
    "orbit": {"orbit"},
    "analysis": {"analysis", "stability", "torus", "timedomain"},
    "application": {"plugins", "scenes", "builtin", "models", "cli", "hbcore"},
}
ORDER = ["foundation", "results", "declaration", "solvers", "orbit", "analysis", "application"]
#: imports across a layer boundary that are part of the design, each with its reason
ALLOWED = {
    ("stability.select", "plugins"): "a stability method given by name is looked up in the plugin registry "
                                     "(lazily, at call time): plugins may register their own methods",
}
#: pairs of layers at the same height that must not import each other
SIDE_BY_SIDE = {("declaration", "solvers"), ("solvers", "declaration")}
#: names of plugins that the core must never mention (it knows plugins only through hooks)
PLUGIN_NAMES = ("hbcore_contact", "hbcore_coulomb_pwm", "coulomb_pwm", "plugins/contact", "contact plugin",
                "reference plugin")


def _name(path):
    parts = list(path.relative_to(HB).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts) or "hbcore"


def _layer(module):
    head = module.split(".")[0]
    for layer, members in LAYERS.items():
        if module in members or head in members:
            return layer
    return None


def _modules():
    return {_name(p): p for p in sorted(HB.rglob("*.py"))}


def _imports(module, path):
    """(target module, imported names, line) for every relative or absolute hbcore import."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    if module == "hbcore":
        package = []
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] + ([node.module] if node.module else [])
            elif (node.module or "").split(".")[0] == "hbcore":
                base = node.module.split(".")[1:]
            else:
                continue
            out.append((".".join(base) or "hbcore", [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "hbcore":
                    out.append((".".join(alias.name.split(".")[1:]) or "hbcore", [], node.lineno))
    return out


def _targets(target, names, modules):
    """The hbcore modules an import statement loads: ``from .orbit import harmonic`` is
    ``orbit.harmonic``, ``from .orbit import refine`` is ``orbit``."""
    subs = [f"{target}.{n}" if target != "hbcore" else n for n in names]
    found = [s for s in subs if s in modules]
    return found if found else [target]


def _violations(modules):
    out = []
    for module, path in modules.items():
        mine = _layer(module)
        for target, names, line in _imports(module, path):
            for t in _targets(target, names, modules):
                theirs = _layer(t)
                if t == "hbcore" or theirs is None or t.startswith(module + ".") or module.startswith(t + "."):
                    continue  # the package root's re-exports, a package and its own submodules
                if (module, t) in ALLOWED:
                    continue
                if ORDER.index(theirs) > ORDER.index(mine) or (mine, theirs) in SIDE_BY_SIDE:
                    out.append(f"{module} ({mine}) imports {t} ({theirs}) at line {line}")
    return out


def test_every_module_has_a_layer():
    unplaced = [m for m in _modules() if _layer(m) is None]
    assert not unplaced, f"place these modules in a layer of tests/test_layers.py: {unplaced}"


def test_no_module_imports_from_a_higher_layer():
    violations = _violations(_modules())
    assert not violations, "\n".join(violations)


def test_the_layer_check_finds_a_planted_upward_import(tmp_path):
    """The check can fail: a results module importing the sweep is found."""
    modules = _modules()
    planted = tmp_path / "curves.py"
    planted.write_text("from .analysis import sweep\n")
    modules["curves"] = planted
    # _imports needs only the module's name and its file; the planted file lies outside hbcore
    assert any("curves (results) imports analysis.sweep" in v for v in _violations(modules))


@functools.lru_cache(maxsize=None)
def _parsed(path):
    return ast.parse(path.read_text())


@functools.lru_cache(maxsize=None)
def _defined_in(path):
    return frozenset(_defined_names(_parsed(path)))


def _defined_names(tree):
    """Every name a module defines or assigns (functions, classes, attributes it stores)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Call):  # setattr(obj, "_x", v), object.__setattr__(self, "_x", v), put("_x", v)
            out.update(a.value for a in node.args[:2] if isinstance(a, ast.Constant) and isinstance(a.value, str))
    return out


def _private_reaches(module, path):
    """``obj._name`` where ``obj`` is not ``self``/``cls`` and ``_name`` is defined nowhere in this
    module: a private name of another module's object or of another module."""
    tree = ast.parse(path.read_text())
    defined = _defined_names(tree)
    out = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                and node.attr not in defined
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            out.append(f"{module}:{node.lineno} reaches {ast.unparse(node.value)}.{node.attr}")
    return out


def _package_private(module, path, modules):
    """The reaches of :func:`_private_reaches` that stay inside one package (a package is one
    unit: ``continuation.events`` may call the stepper's private corrector) are allowed."""
    reaches = _private_reaches(module, path)
    package = module.rsplit(".", 1)[0] if "." in module else None
    if package is None:
        return reaches
    siblings = [p for m, p in modules.items() if m.startswith(package + ".") and m != module]
    inside = set().union(*(_defined_in(p) for p in siblings)) if siblings else set()
    return [r for r in reaches if r.rsplit(".", 1)[1] not in inside]


def test_no_module_reaches_into_another_modules_private_names():
    modules = _modules()
    reaches = [r for m, p in modules.items() for r in _package_private(m, p, modules)]
    assert not reaches, "\n".join(reaches)


def test_the_private_reach_check_finds_a_planted_reach(tmp_path):
    planted = tmp_path / "cli.py"
    planted.write_text("from . import scenes\n\ndef f(problem):\n    return problem._synthesise(scenes._lock)\n")
    found = _private_reaches("cli", planted)
    assert found == ["cli:4 reaches problem._synthesise", "cli:4 reaches scenes._lock"] or sorted(found) == sorted(
        ["cli:4 reaches problem._synthesise", "cli:4 reaches scenes._lock"])


def test_the_core_names_no_plugin():
    pattern = re.compile("|".join(re.escape(n) for n in PLUGIN_NAMES), re.IGNORECASE)
    hits = [f"{_name(p)}:{i}: {line.strip()}" for p in sorted(HB.rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, "the core knows plugins only through hooks:\n" + "\n".join(hits)


def test_every_module_docstring_names_its_layer():
    missing = []
    for module, path in _modules().items():
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        if not doc.startswith(f"Layer: {_layer(module)}."):
            missing.append(f"{module} ({_layer(module)})")
    assert not missing, "begin the module docstring with 'Layer: <layer>.': " + ", ".join(missing)


#: the limits of docs/architecture.md: a file a reader can hold, a function a screen can show
MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 100


def test_no_core_file_is_longer_than_the_limit():
    long = {_name(p): n for p in sorted(HB.rglob("*.py")) if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES}
    assert not long, f"split these modules (over {MAX_FILE_LINES} lines): {long}"


def _body_lines(node):
    """Lines of a function below its docstring."""
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    return 0 if not body else node.end_lineno - body[0].lineno + 1


def test_no_function_is_longer_than_the_limit():
    long = [f"{_name(p)}.{n.name} ({_body_lines(n)} lines)" for p in sorted(HB.rglob("*.py"))
            for n in ast.walk(ast.parse(p.read_text()))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and _body_lines(n) > MAX_FUNCTION_LINES]
    assert not long, f"split these functions (over {MAX_FUNCTION_LINES} lines below the docstring): {long}"
