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


# the default run draws three scenes on tiny grids (the gallery's own small settings took ~45 s
# at load 6, mostly frf refining 24 points of the 50-harmonic series load by solve_ivp, 3.6 s a
# point; the exact pulse has closed-form segments); -m slow runs every scene at the gallery settings
TINY = {"duffing": {"n_omega": "9", "n_harmonics": "5"}, "fig3": {"n_points": "201"},
        "frf": {"n_omega": "5", "n_harmonics": "8", "refine": "1", "load_model": "pwm_exact"}}


def test_gallery_script_on_a_few_scenes(tmp_path):
    path = _gallery().main(tmp_path, only=["duffing", "fig3", "frf"], pm=_pm(), settings=TINY)
    _check(path, ["duffing", "fig3", "frf"])
    text = pathlib.Path(path).read_text()
    assert "`hbcore run frf --set n_omega=5 --set n_harmonics=8 --set refine=1 --set load_model=pwm_exact`" in text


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
