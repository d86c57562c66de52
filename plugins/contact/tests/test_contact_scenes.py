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
    assert abs(float(big["energy"]) / float(big["energy_closed_form"]) - 1) < 1e-3


def test_contact2d_and_rub_scenes(tmp_path):
    S.Contact2DFRF().run(tmp_path, {"n_omega": "5", "n_harmonics": "7"}, progress=False)
    rows = _rows(tmp_path / "contact_2d.csv")
    assert all(r["converged"] == "True" for r in rows)
    assert all(float(r["min_normal_load"]) >= 0 for r in rows)
    S.RubFRF().run(tmp_path, {"n_omega": "5", "validate": "1", "n_harmonics": "15"}, progress=False)
    meta = json.load(open(tmp_path / "contact_rub.json"))
    assert meta["max_rel_error_vs_time_domain"] < 1e-2


def test_gap_scene_reports_the_two_folds_for_both_laws(tmp_path):
    S.GapFRF().run(tmp_path, {}, progress=False)
    meta = json.load(open(tmp_path / "contact_gap.json"))
    assert len(meta["folds_exact"]) == 2 and len(meta["folds_regularized"]) == 2
    assert np.allclose(sorted(meta["folds_exact"]), sorted(meta["folds_regularized"]), atol=0.05)
