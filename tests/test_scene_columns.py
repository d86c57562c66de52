"""Every CSV column of every registered scene (built-in, reference plugin, contact plugin) is described.

Each scene runs through :meth:`hbcore.Scene.run` at tiny settings (what ``hbcore run NAME --set ...``
would do); the JSON sidecar must describe every column of every CSV it wrote, with a meaning and a
unit (issue 12, item 5), and docs/outputs.md must have a table row for every column.  A scene added later without an entry in :data:`TINY` runs at its
defaults, so it is checked too (slowly) until it gets one.
"""

import csv
import json
import pathlib

import pytest

OUTPUTS_MD = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text(encoding="utf-8")

from hbcore import plugins

#: Tiny settings per scene (strings, as ``--set`` takes them); variants of one scene by "name:tag".
TINY = {
    "belt": {"n_v": "2", "validate": "1", "n_harmonics": "12", "alpha": "0.8", "load_harmonics": "6",
             "v_min": "0.3", "v_max": "0.4"},
    "claims": {"band_n_omega": "4", "loads": "0.6", "opt_n_omega": "3", "opt_n_alpha": "3", "opt_n_alpha_ref": "3",
               "references": "exact", "workers": "1", "n_harmonics": "6", "load_harmonics": "12"},
    "contact_2d": {"n_omega": "3", "n_harmonics": "5"},
    "contact_gap": {"n_harmonics": "5"},
    "contact_iwan": {"n_sliders": "20", "amplitudes": "0.1,1.5"},
    "contact_jenkins": {"n_omega": "3", "validate": "1", "omega_min": "24.5", "omega_max": "25.5"},
    "contact_modes": {"n_amplitudes": "3", "n_exact": "1", "a_min": "0.05", "a_max": "2"},
    "contact_rub": {"n_omega": "3", "validate": "1", "n_harmonics": "9"},
    "duffing": {"n_omega": "9"},
    "energy": {"omegas": "0.5", "n_alpha": "2", "workers": "1", "n_harmonics": "6", "load_harmonics": "12"},
    "fig2": {"n_omega": "4", "n_validate": "1", "workers": "1", "n_harmonics": "6", "load_harmonics": "12"},
    "fig3": {"n_points": "64", "load_harmonics": "8"},
    "fig4": {"n_omega": "4", "n_validate": "1", "workers": "1", "n_harmonics": "6", "load_harmonics": "12",
             "n_stability": "1", "alphas": "0.8"},
    "fig5": {"n_omega": "3", "n_alpha": "2", "n_harmonics": "4", "workers": "1", "loads": "0.6", "load_harmonics": "8"},
    "fig5_boundaries": {"n_omega": "4", "n_alpha": "2", "alpha_min": "0.4", "alpha_max": "0.6", "loads": "0.6",
                        "n_harmonics": "4", "curve_harmonics": "4", "load_harmonics": "8", "workers": "1", "n_scan": "0"},
    "fig6": {"n_omega": "3", "n_alpha": "2", "n_harmonics": "4", "workers": "1", "loads": "0.2", "load_harmonics": "8"},
    "frf": {"n_omega": "4", "n_harmonics": "6", "load_harmonics": "12", "validate": "1", "refine": "1"},
    "modes": {"n_amplitudes": "3", "n_exact": "1", "n_harmonics": "9"},
    "frf:load_omega": {"load_omega": "0.7", "omegas": "0.5,1.0", "torus_harmonics": "4,2"},
}


def _scenes():
    pm = plugins.make_plugin_manager(load_entrypoints=True)  # every installed plugin's scenes
    return plugins.get_registry("scenes", pm)


def _cases():
    names = sorted(_scenes())
    return names + sorted(k for k in TINY if ":" in k and k.split(":")[0] in names)


def test_the_three_scene_sources_are_all_checked():
    names = set(_scenes())
    assert {"duffing", "fig4", "belt", "frf", "contact_jenkins", "contact_gap"} <= names


@pytest.mark.parametrize("case", _cases())
def test_every_csv_column_is_described(case, tmp_path):
    name = case.split(":")[0]
    res = _scenes()[name]().run(tmp_path, TINY.get(case, {}), progress=False)
    meta = json.loads(pathlib.Path(tmp_path, f"{name}.json").read_text())
    tables = [pathlib.Path(f) for f in res.files if f.endswith(".csv")]
    assert tables, f"{case} wrote no CSV"
    for path in tables:
        with open(path, newline="") as fh:
            header = next(csv.reader(fh))
        described = meta["columns"][path.stem]
        assert set(header) == set(described), f"{case}: {path.name} columns not in the JSON"
        bad = {c: d for c, d in described.items()
               if d["meaning"] in ("", "undocumented") or d["unit"] in ("", "undocumented")}
        assert not bad, f"{case}: {path.name} has undescribed columns {sorted(bad)}"
        missing = sorted(c for c in header if f"| `{c}` |" not in OUTPUTS_MD)
        assert not missing, f"{case}: {path.name} columns missing from docs/outputs.md: {missing}"
