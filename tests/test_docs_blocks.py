"""The documentation runs as written.

1. Every ```python block of every page in docs/ runs (README's example is run and checked by
   tests/test_analysis.py::test_readme_example_runs): the blocks of one page in
   order, in one namespace (a block may use names an earlier block of the same page defined),
   in a scratch directory (blocks that write files write there).  A block is left out only when
   the line just before its fence is the visible marker ``<!-- not run: REASON -->``; the
   reasons are listed by :func:`test_the_not_run_list_is_short`, and the list stays short.
2. Every documented dotted name ``hbcore....``, ``hbcore_contact....`` or
   ``hbcore_coulomb_pwm....`` (prose, inline code and blocks alike, README too) imports as documented: the
   longest importable module prefix, then attribute by attribute.

A failure names the page and the line.
"""

import importlib
import pathlib
import re

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md"))
NAME_PAGES = PAGES + [ROOT / "README.md"]
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
_NOT_RUN = re.compile(r"<!--\s*not run:\s*(?P<reason>.*?)\s*-->\s*\Z", re.S)
# a dotted name: not a path (hbcore/x.py), a file (.hbcore.lock), an extra (hbcore[pandas]) or a distribution (hbcore-contact)
_NAME = re.compile(r"(?<![\w./\-\[])(hbcore(?:_contact|_coulomb_pwm)?(?:\.[A-Za-z_]\w*)+)")
_FROM = re.compile(r"^\s*from\s+(hbcore\w*(?:\.\w+)*)\s+import\s+([\w, ]+)", re.M)
_PLACEHOLDERS = {"NAME"}  # api.md: "use `help(hbcore.NAME)`"


def python_blocks(text):
    """``[(line_number, source, not_run_reason_or_None), ...]`` of the ```python blocks of a markdown text."""
    out = []
    for m in _BLOCK.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        reason = _NOT_RUN.search(before)
        out.append((text.count("\n", 0, m.start(1)) + 1, m.group(1), reason.group("reason") if reason else None))
    return out


def test_block_extraction():
    text = ("intro\n```python\nx = 1\n```\ntext\n```\nnot python\n```\n```python\ny = x + 1\n```\n"
            "<!-- not run: needs a cluster -->\n```python\nconnect()\n```\n")
    blocks = python_blocks(text)
    assert [src for _, src, _ in blocks] == ["x = 1\n", "y = x + 1\n", "connect()\n"]
    assert [line for line, _, _ in blocks] == [3, 10, 14]
    assert [why for _, _, why in blocks] == [None, None, "needs a cluster"]


def _pages_with_blocks():
    return [p for p in PAGES if any(why is None for _, _, why in python_blocks(p.read_text(encoding="utf-8")))]


@pytest.mark.parametrize("page", _pages_with_blocks(), ids=lambda p: p.name)
def test_page_blocks_run(page, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs_{page.stem}"}
    try:
        for line, source, reason in python_blocks(page.read_text(encoding="utf-8")):
            if reason is not None:
                continue
            code = compile(source, f"{page}:{line}", "exec")
            try:
                exec(code, namespace)
            except Exception as exc:  # re-raise with the location of the failing block
                raise AssertionError(f"{page.name}, block at line {line} failed: {type(exc).__name__}: {exc}") from exc
    finally:
        plt.close("all")


def test_the_not_run_list_is_short():
    skipped = [(p.name, line, why) for p in PAGES for line, _, why in python_blocks(p.read_text(encoding="utf-8"))
               if why is not None]
    assert all(why.strip() for _, _, why in skipped), skipped
    # the one block that does not run: benchmarks.md's map on a Dask cluster (a scheduler address)
    assert len(skipped) <= 2, f"keep the not-run blocks few; now: {skipped}"


def documented_names():
    """``{dotted name: [page:line, ...]}`` over every page and README."""
    found = {}
    for page in NAME_PAGES:
        text = page.read_text(encoding="utf-8")
        for i, line in enumerate(text.splitlines(), 1):
            for m in _NAME.finditer(line):
                name = m.group(1)
                if name.rsplit(".", 1)[-1] not in _PLACEHOLDERS:
                    found.setdefault(name, []).append(f"{page.name}:{i}")
        for m in _FROM.finditer(text):
            for attr in m.group(2).split(","):
                if attr.strip():
                    line = text.count("\n", 0, m.start()) + 1
                    found.setdefault(f"{m.group(1)}.{attr.strip()}", []).append(f"{page.name}:{line}")
    return found


def resolve(name):
    """The object a dotted name documents: the longest importable module, then attributes."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
            break
        except ModuleNotFoundError as exc:
            tried = ".".join(parts[:k])
            if not (tried == exc.name or tried.startswith(f"{exc.name}.")):
                raise  # the module exists but fails to import something of its own
    for attr in parts[k:]:
        obj = getattr(obj, attr)
    return obj


def test_name_resolution():
    assert resolve("hbcore.FourierBasis") is importlib.import_module("hbcore").FourierBasis
    assert resolve("hbcore.errors.AliasingWarning").__name__ == "AliasingWarning"
    with pytest.raises(AttributeError):
        resolve("hbcore.NoSuchName")
    names = documented_names()
    assert "hbcore_contact.Jenkins" in names and "hbcore_coulomb_pwm.model" in names


def test_every_documented_name_imports_as_documented():
    missing = []
    for name, where in sorted(documented_names().items()):
        try:
            resolve(name)
        except (ImportError, AttributeError) as exc:
            missing.append(f"{name} ({', '.join(where[:3])}): {type(exc).__name__}: {exc}")
    assert not missing, "documented names that do not import:\n" + "\n".join(missing)
