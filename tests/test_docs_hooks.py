"""docs/plugins.md documents every hookspec with its exact signature (datasette-style)."""

import inspect
import pathlib
import re

import pytest

from hbcore import hookspecs

DOC = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text()
SPECS = [name for name, fn in vars(hookspecs).items()
         if name.startswith("hbcore_") and callable(fn) and hasattr(fn, "hbcore_spec")]


def test_there_are_hookspecs():
    assert {"hbcore_register_elements", "hbcore_register_loads", "hbcore_register_models",
            "hbcore_register_scenes"} <= set(SPECS)


@pytest.mark.parametrize("name", SPECS)
def test_hook_is_documented_with_exact_signature(name):
    fn = getattr(hookspecs, name)
    signature = f"{name}{inspect.signature(fn)}"
    assert re.search(rf"^#+ .*`{re.escape(name)}", DOC, re.M), f"no heading for {name} in docs/plugins.md"
    assert signature in DOC, f"signature {signature!r} not in docs/plugins.md"


@pytest.mark.parametrize("name", SPECS)
def test_hookspec_has_one_line_purpose(name):
    doc = inspect.getdoc(getattr(hookspecs, name))
    assert doc and doc.splitlines()[0].endswith(".")


def test_registry_table_matches_hookspecs():
    assert set(hookspecs.REGISTRY_HOOKS.values()) <= set(SPECS)
