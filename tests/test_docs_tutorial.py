"""The ```python blocks of docs/index.md, docs/tutorial.md and docs/laws.md run, in order, in one namespace.

The pages are executed index first, then the tutorial, all blocks sharing one namespace, so a
block may use names defined by any earlier block.  A failure names the page and the block's
first line number.
"""

import pathlib
import re

import matplotlib

matplotlib.use("Agg")

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"
PAGES = ["index.md", "tutorial.md", "laws.md"]
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def python_blocks(text):
    """``[(line_number, source), ...]`` of the fenced ```python blocks of a markdown text."""
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in _BLOCK.finditer(text)]


def test_block_extraction():
    text = "intro\n```python\nx = 1\n```\ntext\n```\nnot python\n```\n```python\ny = x + 1\n```\n"
    blocks = python_blocks(text)
    assert [src for _, src in blocks] == ["x = 1\n", "y = x + 1\n"]
    assert [line for line, _ in blocks] == [3, 10]


def test_page_blocks_run():
    namespace = {"__name__": "docs_pages"}
    for page in PAGES:
        path = DOCS / page
        blocks = python_blocks(path.read_text(encoding="utf-8"))
        assert blocks, f"{page} has no ```python blocks"
        for line, source in blocks:
            code = compile(source, f"{path}:{line}", "exec")
            try:
                exec(code, namespace)
            except Exception as exc:  # re-raise with the location of the failing block
                raise AssertionError(
                    f"{page}, block at line {line} failed: {type(exc).__name__}: {exc}"
                ) from exc
