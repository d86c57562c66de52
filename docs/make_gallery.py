"""Regenerate docs/gallery.md: every registered scene's figures at small, fast settings.

Run ``python docs/make_gallery.py [OUT_DIR]`` (default: ``docs/``; the PNGs go to
``OUT_DIR/img/gallery/``).  Each scene runs through :meth:`hbcore.Scene.run` exactly as
``hbcore run SCENE --set ...`` would, with the overrides of :data:`SMALL` (coarse grids, few
harmonics, serial, few time-domain references), so the figures show what each scene draws, not
paper-quality numbers (``hbcore run`` at the defaults gives those).  A scene without an entry
in :data:`SMALL` runs at its defaults.  ``tests/test_gallery.py`` runs this script.
"""

import os
import shutil
import sys
import tempfile
import time

import hbcore
from hbcore import plugins

#: Small settings per scene (strings, as ``--set`` takes them).
SMALL = {
    "duffing": {"n_omega": "31"},
    "fig2": {"n_omega": "24", "n_validate": "4", "workers": "1", "n_harmonics": "12"},
    "fig3": {"n_points": "801"},
    "fig4": {"n_omega": "24", "n_validate": "4", "workers": "1", "n_harmonics": "12", "n_stability": "3"},
    "fig5": {"n_omega": "24", "n_alpha": "6", "n_harmonics": "12", "workers": "1"},
    "fig6": {"n_omega": "24", "n_alpha": "6", "n_harmonics": "12", "workers": "1"},
    "fig5_boundaries": {"n_omega": "24", "n_alpha": "6", "n_harmonics": "12", "workers": "1", "curve_harmonics": "8",
                        "n_scan": "1", "load_harmonics": "12"},
    "claims": {"band_n_omega": "8", "loads": "0.6", "opt_n_omega": "5", "opt_n_alpha": "4", "opt_n_alpha_ref": "3",
               "references": "exact", "workers": "1", "n_harmonics": "12"},
    "energy": {"n_alpha": "4", "workers": "1", "reference": "false", "n_harmonics": "12"},
    "frf": {"n_omega": "24", "n_harmonics": "12", "refine": "1"},  # the exact orbit's stability drawn
    "belt": {"n_v": "6", "validate": "0"},
    "contact_2d": {"n_omega": "24"},
    "contact_jenkins": {"n_omega": "24", "validate": "0"},
    "contact_modes": {"n_amplitudes": "30", "n_exact": "5"},
    "modes": {"n_amplitudes": "20", "n_exact": "4"},
    "contact_rub": {"n_omega": "24", "validate": "0"},
}


def _section(name, scene, figures, params, seconds):
    lines = [f"## `{name}`", "", scene.title, ""]
    sets = " ".join(f"--set {k}={v}" for k, v in params.items())
    lines += [f"`hbcore run {name} {sets}`".replace("  ", " ") + f" ({seconds:.1f} s here)", ""]
    lines += [f"![{name}: {stem}](img/gallery/{stem}.png)" for stem in figures] + [""]
    return lines


def main(out_dir=None, only=None, pm=None, settings=None):
    """Run the scenes (``only``: a list of names; ``pm``: a plugin manager, default every
    installed plugin; ``settings``: per-scene overrides replacing :data:`SMALL`'s, e.g. the
    tiny grids of the default test run) and write ``gallery.md``; returns its path."""
    out_dir = os.path.abspath(out_dir or os.path.dirname(os.path.abspath(__file__)))
    img = os.path.join(out_dir, "img", "gallery")
    os.makedirs(img, exist_ok=True)
    pm = pm if pm is not None else plugins.make_plugin_manager(load_entrypoints=True)
    scenes = plugins.get_registry("scenes", pm)
    names = [n for n in sorted(scenes) if only is None or n in only]
    lines = ["# Gallery", "",
             "Every scene's figure at small, fast settings (coarse grids, few harmonics: they show what",
             "each scene draws; `hbcore run` at the defaults gives the paper-quality numbers).",
             "Regenerate with `python docs/make_gallery.py` (tested by `tests/test_gallery.py`).", ""]
    failed = []
    for name in names:
        params = dict((settings or {}).get(name, SMALL.get(name, {})))
        work = tempfile.mkdtemp(prefix=f"hbcore-gallery-{name}-")
        try:
            t0 = time.perf_counter()
            try:
                res = scenes[name]().run(work, params, progress=False)
            except (ValueError, TypeError, hbcore.HBError) as exc:  # a scene refusing the settings
                failed.append(f"{name}: {exc}")
                continue
            stems = [os.path.splitext(os.path.basename(f))[0] for f in res.files if f.endswith(".png")]
            for f in res.files:
                if f.endswith(".png"):
                    shutil.copy(f, os.path.join(img, os.path.basename(f)))
            lines += _section(name, scenes[name](), stems, params, time.perf_counter() - t0)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    if failed:
        lines += ["## Not drawn", ""] + [f"- {f}" for f in failed] + [""]
    path = os.path.join(out_dir, "gallery.md")
    hbcore.scenes.atomic_write(path, "\n".join(lines))
    return path


if __name__ == "__main__":
    print(main(sys.argv[1] if len(sys.argv) > 1 else None))
