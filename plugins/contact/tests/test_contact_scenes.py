"""Scenes of the contact plugin on small grids: files written, numbers that could be wrong."""

import csv
import json

import numpy as np

import hbcore
from hbcore_contact import scenes as S


def _rows(path):
    return list(csv.DictReader(open(path)))


def test_scenes_models_and_elements_are_registered_through_the_entry_point():
    pm = hbcore.make_plugin_manager(load_entrypoints={"contact"})
    reg = hbcore.get_registry("scenes", pm)
    for cls in S.SCENES:
        assert reg[cls.name] is cls
    assert "two_dof_jenkins" in hbcore.get_registry("models", pm)
    assert {"jenkins", "iwan", "unilateral_gap", "friction_contact_2d", "radial_rub"} <= set(
        hbcore.get_registry("elements", pm))


def test_jenkins_scene_validates_against_the_reference(tmp_path):
    S.JenkinsFRF().run(tmp_path, {"n_omega": "9", "validate": "1", "omega_min": "24.5", "omega_max": "25.5"},
                       progress=False)
    meta = json.load(open(tmp_path / "contact_jenkins.json"))
    assert meta["max_rel_error_vs_time_domain"] < 1e-2
    rows = _rows(tmp_path / "contact_jenkins.csv")
    assert sum(r["method"] == "hbm" for r in rows) == 9 and all(r["converged"] == "True" for r in rows)
    assert (tmp_path / "contact_jenkins.png").stat().st_size > 5000


def test_jenkins_scene_refine_columns(tmp_path):
    """`hbcore run contact_jenkins --set refine=1`: exact-orbit columns on every HB row."""
    S.JenkinsFRF().run(tmp_path, {"refine": "1", "n_omega": "3", "omega_min": "24.5", "omega_max": "26.5",
                                  "validate": "2"}, progress=False)
    rows = _rows(tmp_path / "contact_jenkins.csv")
    meta = json.load(open(tmp_path / "contact_jenkins.json"))
    assert set(rows[0]) <= set(meta["columns"]["contact_jenkins"])  # every exact column described
    hb = [r for r in rows if r["method"] == "hbm"]
    td = {float(r["omega"]): r for r in rows if r["method"] == "time_domain"}
    assert [r["exact_status"] for r in hb] == ["CONVERGED", "CONVERGED", "STUCK_CONTINUUM"]
    for r in hb:
        assert r["stable"] == "True" and float(r["mu_max"]) <= 1 + 1e-9
        if float(r["omega"]) in td:  # the exact orbit is the event-driven reference's
            ref = td[float(r["omega"])]
            assert abs(float(r["rms_1_exact"]) - float(ref["rms_1"])) < 1e-9 * float(ref["rms_1"])


def test_iwan_scene_microslip_slope(tmp_path):
    S.IwanMicroslip().run(tmp_path, {"amplitudes": "0.05,0.1,0.2,0.3,1.5"}, progress=False)
    meta = json.load(open(tmp_path / "contact_iwan.json"))
    assert abs(meta["microslip_slope"] - 3.0) < 0.02
    rows = _rows(tmp_path / "contact_iwan.csv")
    big = [r for r in rows if float(r["amplitude_rel"]) == 1.5][0]
    assert float(big["energy"]) == float(big["energy"])  # finite
    assert abs(float(big["energy"]) / float(big["energy_closed_form"]) - 1) < 5e-5  # measured 5.0e-6


def test_contact2d_and_rub_scenes(tmp_path):
    S.Contact2DFRF().run(tmp_path, {"n_omega": "5", "n_harmonics": "7"}, progress=False)
    rows = _rows(tmp_path / "contact_2d.csv")
    assert all(r["converged"] == "True" for r in rows)
    assert all(float(r["min_normal_load"]) >= 0 for r in rows)
    S.RubFRF().run(tmp_path, {"n_omega": "5", "validate": "1", "n_harmonics": "15"}, progress=False)
    meta = json.load(open(tmp_path / "contact_rub.json"))
    assert meta["max_rel_error_vs_time_domain"] < 1e-10  # measured 9.3e-12


def test_gap_scene_reports_the_two_folds_for_both_laws(tmp_path):
    S.GapFRF().run(tmp_path, {}, progress=False)
    meta = json.load(open(tmp_path / "contact_gap.json"))
    assert len(meta["folds_exact"]) == 2 and len(meta["folds_regularized"]) == 2
    assert np.allclose(sorted(meta["folds_exact"]), sorted(meta["folds_regularized"]), atol=0.05)
    # the CSV carries the stability it computed (issue 23)
    with open(tmp_path / "contact_gap.csv") as f:
        header = f.readline().strip().split(",")
    assert header == ["law", "omega", "rms", "stable"]


def test_gap_scene_draws_the_unstable_middle_branch_dashed_with_fold_markers():
    """Read back from the figure: per law, the points between the two turning points of the
    branch (the middle branch) are the unstable ones (measured: all of them but the fold point
    itself and, for the exact law, its neighbour, where |μ| crosses 1), they are drawn dashed
    and every other point solid (but the end points a solid and a dashed run share), and a fold
    marker sits at each fold."""
    scene = S.GapFRF()
    out = scene.compute(scene.resolve({}))
    rows = out.tables["contact_gap"]
    ax = out.figures["contact_gap"].axes[0]
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1 and ln.get_linestyle() in ("-", "--")]
    for law in ("exact", "regularized"):
        w = np.array([r["omega"] for r in rows if r["law"] == law])
        y = np.array([r["rms"] for r in rows if r["law"] == law])
        st = np.array([r["stable"] for r in rows if r["law"] == law])
        d = np.sign(np.diff(w))
        turns = np.flatnonzero(d[1:] != d[:-1]) + 1
        assert turns.size == 2
        middle = np.zeros(w.size, dtype=bool)
        middle[turns[0] + 2:turns[1]] = True  # off the folds, where the multiplier crosses 1
        outside = np.ones(w.size, dtype=bool)
        outside[turns[0]:turns[1] + 1] = False
        assert not st[middle].any() and st[outside].all(), (law, np.flatnonzero(~st))
        for i in np.flatnonzero(middle | outside):
            if i in (0, w.size - 1) or not st[i - 1] == st[i] == st[i + 1]:
                continue  # a run ends on the point where the next begins: drawn both ways
            style = {ln.get_linestyle() for ln in lines if np.any((ln.get_xdata() == w[i]) & (ln.get_ydata() == y[i]))}
            assert style == ({"--"} if middle[i] else {"-"}), (law, i, style)
        folds = out.metadata[f"folds_{law}"]
        marks = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_marker() == "o" and len(ln.get_xdata()) == 1]
        assert all(np.min(np.abs(np.array(marks) - f)) < 1e-12 for f in folds)
    assert "model units" in ax.get_ylabel()


def test_contact_modes_scene_hb_and_exact(tmp_path):
    """`hbcore run contact_modes`: the HB backbone and modal damping, refined points beside them."""
    S.ContactModes().run(tmp_path, {"n_amplitudes": "4", "n_exact": "2", "a_min": "0.05", "a_max": "2"},
                         progress=False)
    rows = _rows(tmp_path / "contact_modes.csv")
    meta = json.load(open(tmp_path / "contact_modes.json"))
    assert set(rows[0]) <= set(meta["columns"]["contact_modes"])
    hb = [r for r in rows if r["method"] == "hbm"]
    ex = [r for r in rows if r["method"] == "exact"]
    assert len(hb) == 4 and len(ex) == 2 and all(r["converged"] == "True" for r in rows)
    # a = 0.05: full stick, HB exact (the stuck linear mode); a = 2: macroslip, Nh = 7 off by 1e-4
    stick, slip = ex
    assert float(stick["stick_fraction"]) == 1.0 and float(stick["omega_rel_error"]) < 1e-12  # measured 0
    assert 0 < float(slip["stick_fraction"]) < 0.1
    assert 1e-6 < float(slip["omega_rel_error"]) < 1e-4  # measured 1.5e-5
    # the modal damping at macroslip: the Jenkins element adds to C's (ξ = 0.0249 stuck)
    assert float(slip["damping_ratio"]) > float(stick["damping_ratio"])
    assert (tmp_path / "contact_modes.png").stat().st_size > 5000
