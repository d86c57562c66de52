"""Every public name (read from ``hbcore.__all__`` and ``hbcore.ELSEWHERE`` at test time) is documented.

A name needs a docstring of its own and a heading ``### `name` `` in docs/api.md.  When you add
a public name, add its entry to docs/api.md; the failure message lists exactly what is missing.
"""

import inspect
import pathlib
import re

import hbcore

API = pathlib.Path(__file__).resolve().parents[1] / "docs" / "api.md"
PUBLIC = set(hbcore.__all__) | set(hbcore.ELSEWHERE)  # the top level and the sub-namespace names


def _documented_names():
    return set(re.findall(r"^### `([A-Za-z_][A-Za-z0-9_]*)`", API.read_text(encoding="utf-8"), re.M))


def _own_docstring(obj):
    """The object's own docstring: not inherited, not a dataclass's generated signature."""
    doc = (obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)) or ""
    if inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("):
        return ""  # dataclasses write "Name(field: type, ...)" when the class has no docstring
    return doc.strip()


def test_every_public_name_has_a_docstring():
    missing = sorted(n for n in PUBLIC if not _own_docstring(getattr(hbcore, n)))
    assert not missing, f"public names without a docstring: {missing}"


def test_every_public_name_is_in_api_md():
    missing = sorted(PUBLIC - _documented_names())
    assert not missing, (
        f"public names without a '### `name`' entry in {API}: {missing}. "
        "Add an entry (signature + one-paragraph summary) for each."
    )


def test_api_md_lists_no_stale_names():
    stale = sorted(_documented_names() - PUBLIC)
    assert not stale, f"{API} documents names that are neither in hbcore.__all__ nor in hbcore.ELSEWHERE: {stale}"
