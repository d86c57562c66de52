"""docs/make_gallery.py runs the scenes and writes a gallery whose every image exists and opens."""

import importlib.util
import pathlib
import re

import pytest

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "docs" / "make_gallery.py"


def _gallery():
    spec = importlib.util.spec_from_file_location("make_gallery", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check(path, expected):
    import matplotlib.image

    text = pathlib.Path(path).read_text()
    images = re.findall(r"!\[[^\]]*\]\((img/gallery/[^)]+\.png)\)", text)
    for name in expected:
        assert f"## `{name}`" in text
    assert len(images) >= len(expected) and "Not drawn" not in text
    for rel in images:
        img = matplotlib.image.imread(pathlib.Path(path).parent / rel)
        assert img.shape[0] > 100 and img[..., :3].std() > 0.02  # drawn, not blank


def _pm():
    from hbcore import plugins

    return plugins.make_plugin_manager(load_entrypoints=True)  # every installed plugin's scenes


def test_gallery_script_on_a_few_scenes(tmp_path):
    path = _gallery().main(tmp_path, only=["duffing", "fig3", "frf"], pm=_pm())
    _check(path, ["duffing", "fig3", "frf"])


@pytest.mark.slow
def test_gallery_script_every_scene(tmp_path):
    from hbcore import plugins

    pm = _pm()
    path = _gallery().main(tmp_path, pm=pm)
    _check(path, sorted(plugins.get_registry("scenes", pm)))


def test_docs_gallery_is_current():
    """docs/gallery.md lists every registered scene and its images are committed."""
    from hbcore import plugins

    docs = SCRIPT.parent
    text = (docs / "gallery.md").read_text()
    for name in plugins.get_registry("scenes", _pm()):
        assert f"## `{name}`" in text, f"{name} missing: run python docs/make_gallery.py"
    for rel in re.findall(r"\((img/gallery/[^)]+\.png)\)", text):
        assert (docs / rel).is_file()
