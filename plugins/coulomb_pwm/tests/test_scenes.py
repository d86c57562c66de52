"""Scenes of the reference plugin on small grids: files, traceability of the claims table."""

import csv
import json
import re

import numpy as np
import pytest

from hbcore_coulomb_pwm import scenes as S


def _read(path):
    return list(csv.DictReader(open(path)))


def test_fig3_reports_gibbs_numbers(tmp_path):
    res = S.Fig3().run(tmp_path, {"n_points": "401"}, progress=False)
    summ = {r["quantity"]: float(r["value"]) for r in _read(tmp_path / "fig3_summary.csv")}
    assert 0.05 < summ["overshoot_max_N_minus_Q"] < 0.12        # Gibbs: ~9 % of the jump
    assert -0.12 < summ["negative_excursion_min_N"] < -0.05
    assert summ["mean_N"] == pytest.approx(0.8)
    assert res.metadata["overshoot"] == pytest.approx(summ["overshoot_max_N_minus_Q"])


def test_fig4_small_validates_against_the_oracle(tmp_path):
    # n_stability 0: refining the 50-harmonic series load takes ~3.6 s a point (the stability
    # columns are tested on the exact pulse: tests/test_refine_surfaces.py, test_fig4_and_frf_...)
    S.Fig4().run(tmp_path, {"n_omega": "5", "omega_min": "0.3", "omega_max": "1.5", "n_validate": "3",
                            "workers": "1", "n_harmonics": "20", "n_stability": "0"}, progress=False)
    meta = json.load(open(tmp_path / "fig4.json"))
    assert meta["hbm_vs_time_domain_rel_error"]["max"] < 0.05
    rows = _read(tmp_path / "fig4.csv")
    assert {r["alpha"] for r in rows if r["method"] == "hbm"} == {"0.4", "0.8", "1.0"}
    assert all(r["converged"] == "True" for r in rows)


def test_map_rows_and_executor_agree(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    params = S.Fig5().resolve({"n_omega": "4", "n_alpha": "2", "alpha_min": "0.8", "n_harmonics": "8"})
    serial, _, _ = S._map_rows(params, False, "t")
    jobs = [S._system_kwargs(params, load=L, alpha=a) for L in params["loads"] for a in (0.8, 1.0)]
    with ThreadPoolExecutor(2) as ex:
        par = S.response_map(jobs, np.linspace(0.1, 2.0, 4), S._basis(params), executor=ex)
    assert np.allclose([r["theta_rms"] for r in serial], np.concatenate([fr.rms for fr, _ in par]))


def test_claims_every_number_traceable(tmp_path):
    S.Claims().run(tmp_path, {"band_n_omega": "8", "loads": "0.6", "opt_n_omega": "5", "opt_n_alpha": "4",
                              "opt_n_alpha_ref": "3", "references": "exact", "workers": "1",
                              "n_harmonics": "12"}, progress=False)
    claims = _read(tmp_path / "claims.csv")
    points = {r["row_id"]: r for r in _read(tmp_path / "claims_points.csv")}
    assert len(claims) >= 9
    for c in claims:  # deviation from the paper and the verdict it implies (issue 12)
        dev = float(c["deviation_pct"])
        want = ("agrees" if abs(dev) <= 5 else "roughly agrees" if abs(dev) <= 15 else "differs") if dev == dev else "no value"
        assert c["agreement"] == want
    quoted = [c for c in claims if c["claim"].startswith("θ_rms(α=0.8) at Ω=")][0]
    assert float(quoted["deviation_pct"]) == pytest.approx(100 * (float(quoted["ours"]) - 0.591) / 0.591, abs=0.1)
    meta = json.loads((tmp_path / "claims.json").read_text())
    for table in ("claims", "claims_points"):  # every column documented in the JSON sidecar
        assert not [k for k, v in meta["columns"][table].items() if v["meaning"] == "undocumented"]
    assert "zeta" not in points["0"] and meta["parameters"]["zeta"] == 0.07  # constants in the JSON only
    for c in claims:
        ids = re.findall(r"\d+", c["rows"].split("row_id", 1)[1])
        assert ids and all(i in points for i in ids)
    # the exact orbits by refine, checked against the oracle at the quoted points (issue 22)
    td = [r for r in points.values() if r["method"] == "time_domain"]
    assert {r["solver"] for r in td if r["part"] != "oracle_check"} == {"refine"}
    assert [r["solver"] for r in td if r["part"] == "oracle_check"] == ["oracle"] * 4  # Ω 0.45, 0.53 × α 0.8, 1
    assert meta["oracle_check"]["points"] == 4
    assert meta["oracle_check"]["max_abs_theta_rms_difference"] < 1e-9  # measured 4e-13
    ratio = [c for c in claims if c["claim"].startswith("θ_rms(α=1)/θ_rms(α=0.8)") and c["method"] == "time_domain[exact]"][0]
    a, b = re.findall(r"\d+", ratio["rows"].split("row_id", 1)[1])
    assert float(ratio["ours"]) == pytest.approx(float(points[a]["theta_rms"]) / float(points[b]["theta_rms"]), abs=1e-3)


def test_claims_on_the_scenes_pool_are_the_serial_claims(tmp_path, monkeypatch):
    # every point on one pool for the scene (two batches), or here when no core is free: the same
    # files, digit for digit (issue 22); the chunks of a time-domain sweep follow `workers`
    import hbcore

    small = {"band_n_omega": "6", "loads": "0.3,0.6", "opt_n_omega": "4", "opt_n_alpha": "3",
             "opt_n_alpha_ref": "3", "workers": "2", "n_harmonics": "10", "references": "exact", "n_oracle": "2"}
    monkeypatch.setattr(hbcore.Scene, "pool_policy", "fixed")
    par = S.Claims().run(tmp_path / "pool", small, progress=False)
    monkeypatch.setattr(hbcore.Scene, "pool_policy", "auto")
    monkeypatch.setattr("os.getloadavg", lambda: (64.0, 64.0, 64.0))
    ser = S.Claims().run(tmp_path / "serial", small, progress=False)
    assert par.metadata["pool"] == "2 processes (pool='fixed')" and ser.metadata["pool"].startswith("serial")
    for name in ("claims.csv", "claims_points.csv"):
        a, b = _read(tmp_path / "pool" / name), _read(tmp_path / "serial" / name)
        assert len(a) == len(b) > 0
        for ra, rb in zip(a, b):
            ra.pop("time_s", None), rb.pop("time_s", None)
            assert ra == rb
    assert par.metadata["oracle_check"] == ser.metadata["oracle_check"]


def test_map_scene_says_what_its_pool_chose(tmp_path):
    """fig5 reports the schedule its response_map ran (the pool takes only free cores, and only
    when the rows pay for the workers' start: these 2 rows of 4 points never do)."""
    S.Fig5().run(tmp_path / "p", {"n_omega": "4", "n_alpha": "2", "n_harmonics": "4", "loads": "0.6"}, progress=False)
    pool = json.load(open(tmp_path / "p" / "fig5.json"))["pool"]
    assert pool["n_workers"] == 1 and pool["schedule"].startswith("serial: ")
    S.Fig5().run(tmp_path / "s", {"n_omega": "4", "n_alpha": "2", "n_harmonics": "4", "loads": "0.6", "workers": "1"},
                 progress=False)
    assert json.load(open(tmp_path / "s" / "fig5.json"))["pool"] == dict(pool, schedule="serial", n_workers=1,
                                                                        wall_time_s=pytest.approx(0, abs=60))


def test_map_progress_is_drawn_at_start_and_names_the_scene(capsys):
    params = S.Fig5().resolve({"n_omega": "3", "n_alpha": "2", "n_harmonics": "4", "workers": "1", "loads": "0.6"})
    S._map_rows(params, True, "fig5")
    frames = [f for f in capsys.readouterr().err.split("\r") if f]
    assert frames[0].startswith("fig5 [" + "-" * 30 + "] 0/2")  # named after the scene, drawn at once
    assert frames[-1].startswith("fig5 [" + "#" * 30 + "] 2/2")


def test_fig4_and_frf_draw_the_exact_orbit_stability(tmp_path):
    """fig4 marks the points whose exact-orbit stability was computed (filled o stable, x unstable)
    at their (Ω, θ_rms) and nowhere else, the curve between them dash-dot (no verdict); frf with refine=1 (a verdict everywhere) draws the
    classes as line styles: solid where every multiplier is inside the unit circle (all here)."""
    res = S.Fig4().run(tmp_path / "f4", {"n_omega": "8", "n_validate": "0", "workers": "1", "n_harmonics": "8",
                                         "load_harmonics": "16", "n_stability": "3", "alphas": "0.4,1.0"},
                       progress=False)
    rows = _read(tmp_path / "f4" / "fig4.csv")
    judged = [r for r in rows if r["stable"] in ("True", "False")]
    assert len(judged) == 6 and all(r["stable"] == "True" for r in judged)  # measured: stable
    ax = res.output.figures["fig4"].axes[0]
    marks = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and ln.get_linestyle() == "None"
             and len(ln.get_xdata()) and ln.get_markerfacecolor() != "none"]
    drawn = sorted((round(float(x), 9), round(float(y), 9)) for ln in marks for x, y in zip(*ln.get_data()))
    want = sorted((round(float(r["omega"]), 9), round(float(r["theta_rms"]), 9)) for r in judged)
    assert drawn == want
    assert "stable" in ax.get_legend_handles_labels()[1]
    styles = {ln.get_linestyle() for ln in ax.get_lines() if len(ln.get_xdata()) > 2 and ln.get_linestyle() != "None"}
    # α is told apart by colour; between the judged points no stability was computed: dash-dot
    assert styles == {"-."} and "stability not computed" in ax.get_legend_handles_labels()[1]
    res = S.Fig4().run(tmp_path / "f4v", {"n_omega": "4", "n_validate": "2", "workers": "1", "n_harmonics": "6",
                                          "load_harmonics": "12", "n_stability": "0", "alphas": "0.4,0.8"},
                       progress=False)
    ax = res.output.figures["fig4"].axes[0]
    colour = {ln.get_label(): ln.get_color() for ln in ax.get_lines()}
    assert colour[r"$\alpha$ = 0.8 (exact time domain)"] == colour[r"$\alpha$ = 0.8 (HBM)"] != colour[r"$\alpha$ = 0.4 (HBM)"]
    res = S.FRF().run(tmp_path / "frf", {"n_omega": "5", "n_harmonics": "8", "load_harmonics": "16", "refine": "1"},
                      progress=False)
    rows = _read(tmp_path / "frf" / "frf.csv")
    assert all(r["stable"] == "True" for r in rows)
    ax = res.output.figures["frf"].axes[0]
    curve = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 5]
    assert [ln.get_linestyle() for ln in curve] == ["-"]
    labels = ax.get_legend_handles_labels()[1]
    assert "stable" in labels and "unstable" not in labels


@pytest.mark.parametrize("kind", ["series", "exact"])
def test_exact_points_are_the_oracles_orbits(kind):
    """The references' exact orbits by refine (HB-seeded event-driven shooting; for the 50-harmonic
    series the slip segments in closed form) equal the plugin's own event-driven oracle: θ_rms,
    its mean, the stick fraction and the friction energy per period, under heavy load with stick."""
    params = S.Claims().resolve({})
    om = [0.3, 0.53]
    mine = S.exact_points(params, om, load=0.6, alpha=0.8, kind=kind)
    ref = S.oracle_points(params, om, load=0.6, alpha=0.8, kind=kind)
    assert [r["solver"] for r in mine] == ["refine", "refine"]
    for a, b in zip(mine, ref):
        assert b["stick_fraction"] > 0.2  # stick-slip orbits
        assert a["theta_rms"] == pytest.approx(b["theta_rms"], rel=0, abs=1e-11)  # measured 8e-13
        assert a["theta_mean"] == pytest.approx(b["theta_mean"], rel=0, abs=1e-11)
        assert a["stick_fraction"] == pytest.approx(b["stick_fraction"], rel=0, abs=1e-9)
        assert a["energy"] == pytest.approx(b["energy"], rel=0, abs=1e-9)
