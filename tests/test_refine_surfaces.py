"""Issue 10 surfaces: `hbcore run frf --set refine=1` (exact columns) and fig4's stability."""

import csv
import json

import numpy as np
import pytest

from hbcore import cli, plugins

pytest.importorskip("hbcore_coulomb_pwm")


@pytest.fixture(autouse=True)
def reference_plugin_only(monkeypatch):
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", "coulomb_pwm")
    monkeypatch.setattr(plugins, "_GLOBAL", None)


def test_run_frf_refine_adds_exact_columns_equal_to_the_oracle(tmp_path, capsys):
    code = cli.main(["run", "frf", "--set", "omegas=0.45,1.5", "--set", "n_harmonics=10", "--set", "validate=2",
                     "--set", "load_model=pwm_exact", "--set", "refine=1", "--out", str(tmp_path), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    rows = list(csv.DictReader(open(tmp_path / "frf.csv")))
    hbm = [r for r in rows if r["method"] == "hbm"]
    ref = [r for r in rows if r["method"] == "time_domain"]
    assert len(hbm) == len(ref) == 2
    for h, t in zip(hbm, ref):
        assert h["exact_status"] == "CONVERGED" and h["stable"] == "True"
        assert float(h["theta_rms_exact"]) == pytest.approx(float(t["theta_rms"]), rel=1e-6)
        assert 0 <= float(h["mu_max"]) < 1
        # Nh = 10 HB is off by far more than the exact column
        assert abs(float(h["theta_rms"]) / float(t["theta_rms"]) - 1) > 1e-4
        assert float(h["stick_fraction_exact"]) == pytest.approx(float(t["stick_fraction"]), abs=1e-6)


def test_fig4_reports_the_exact_orbits_stability(tmp_path):
    from hbcore_coulomb_pwm import scenes as S

    S.Fig4().run(tmp_path, {"n_omega": "3", "omega_min": "0.5", "omega_max": "1.5", "n_validate": "0",
                            "workers": "1", "n_harmonics": "10", "load_model": "pwm_exact", "n_stability": "2",
                            "alphas": "0.8"}, progress=False)
    meta = json.load(open(tmp_path / "fig4.json"))
    assert meta["stability"]["points"] == 2 and meta["stability"]["unstable"] == 0
    assert 0 < meta["stability"]["max_mu"] < 1
    rows = list(csv.DictReader(open(tmp_path / "fig4.csv")))
    with_stab = [r for r in rows if r.get("stable")]
    assert [float(r["omega"]) for r in with_stab] == [0.5, 1.5]
    assert np.all([r["stable"] == "True" for r in with_stab])
