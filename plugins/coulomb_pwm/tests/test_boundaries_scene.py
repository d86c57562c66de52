"""Scene fig5_boundaries at a tiny size: the ridge curve on the map's pixels, no boundary found."""

import csv
import json

import numpy as np

from hbcore_coulomb_pwm.boundaries_scene import Fig5Boundaries

#: The map with the curves' own law and harmonics, so that both sample the same branches.
TINY = {"n_omega": "24", "n_alpha": "4", "alpha_min": "0.2", "alpha_max": "0.8", "loads": "0.6",
        "n_harmonics": "6", "curve_harmonics": "6", "friction": "regularized", "eps": "0.05", "curve_eps": "0.05",
        "load_harmonics": "8", "workers": "1", "n_scan": "1"}


def _read(path):
    return list(csv.DictReader(open(path)))


def test_ridge_falls_on_the_maps_row_maxima(tmp_path):
    Fig5Boundaries().run(tmp_path, TINY, progress=False)
    meta = json.load(open(tmp_path / "fig5_boundaries.json"))
    assert meta["boundary_points_found"] == {}  # no fold, period doubling or branch point: no jump region
    ridge = [r for r in _read(tmp_path / "fig5_boundaries.csv") if r["kind"] == "ridge"]
    a_r = np.array([float(r["alpha"]) for r in ridge])
    om_r = np.array([float(r["omega"]) for r in ridge])
    th_r = np.array([float(r["theta_rms"]) for r in ridge])
    assert a_r.min() == 0.2 and a_r.max() == 0.8  # the pieces cover the α range
    rows = _read(tmp_path / "fig5_boundaries_map.csv")
    alphas = sorted({float(r["alpha"]) for r in rows})
    omegas = np.array(sorted({float(r["omega"]) for r in rows}))
    step = omegas[1] - omegas[0]
    order = np.argsort(a_r)
    for a in alphas:
        row = sorted((float(r["omega"]), float(r["theta_rms"])) for r in rows if float(r["alpha"]) == a)
        th = np.array([t for _, t in row])
        j = int(np.argmax(th))
        om_ridge = np.interp(a, a_r[order], om_r[order])
        peak = np.interp(a, a_r[order], th_r[order])
        # the pixel of the row's maximum is the ridge's (measured: 0.19 .. 0.29 of a step off)
        assert abs(om_ridge - omegas[j]) <= 0.5 * step
        # no pixel of the row exceeds the peak (measured: the peak 1.7e-2 .. 2.2e-2 above the row's max)
        assert th[j] <= peak * (1 + 1e-6)
        assert peak - th[j] < 0.1 * peak
