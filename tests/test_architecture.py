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


@pytest.mark.parametrize("module", ["newton", "continuation"])
def test_generic_solvers_import_nothing_about_harmonic_balance(module):
    imported = _hbcore_imports(HB / f"{module}.py")
    assert not imported & (HB_SPECIFIC | {"__init__"}), (
        f"hbcore/{module}.py must stay generic but imports {sorted(imported & (HB_SPECIFIC | {'__init__'}))}"
    )


def test_residual_is_the_only_core_stage_joining_basis_and_laws():
    """Stages below the residual do not reach up the pipeline."""
    assert "residual" not in _hbcore_imports(HB / "fourier.py")
    assert not _hbcore_imports(HB / "fourier.py") & {"elements", "compile", "system", "analysis"}
    assert not _hbcore_imports(HB / "elements.py") & {"residual", "analysis", "fourier"}
    assert not _hbcore_imports(HB / "compile.py") & {"residual", "analysis", "fourier", "system"}


def test_library_does_not_print():
    offenders = []
    for path in sorted(HB.glob("*.py")):
        if path.name == "cli.py":  # the command line writes to stdout by design
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                offenders.append(f"{path.name}:{node.lineno}")
    assert not offenders, f"use logging, not print: {offenders}"
