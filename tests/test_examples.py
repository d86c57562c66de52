"""The examples run (fast mode, into tmp_path) and their numbers agree with the references.

Each bound is set by the physics or numerics being checked, not by the value observed:
round-off for exact agreements, the HB truncation error for regularised friction, O(ε) for
the regularisation.
"""

import importlib.util
import pathlib

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cache = {}

    def _run(name):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            cache[name] = (_load(name).main(out_dir=out, fast=True), out)
        return cache[name]

    return _run


def test_duffing(run):
    res, out = run("duffing")
    assert (out / "duffing.png").stat().st_size > 10_000
    assert res["all_converged"]
    w_lo, w_hi = res["fold_omegas"]
    # backbone Ω² = 1 + ¾αA² with A ≈ F/(cΩ) puts the upper fold near 1.27
    assert 1.05 < w_lo < w_hi < 1.35
    # Nh = 1 with an exact AFT is the one-term closed form: round-off only
    assert res["nh1_vs_closed_form"] < 1.5e-10  # measured 1.2e-11
    # Nh = 9 adds the 3Ω harmonic: a small but real change of the first harmonic
    assert 1e-5 < res["nh9_vs_closed_form"] < 0.05
    # the one-term approximation is visibly worse than Nh = 9 against time integration
    assert res["nh9_vs_simulate"] < 1e-7 < res["nh1_vs_simulate"]


def test_mathieu_forced(run):
    res, out = run("mathieu_forced")
    assert (out / "mathieu_forced.png").stat().st_size > 10_000
    assert res["all_converged"]
    assert res["hbm_vs_simulate"] < 4e-9          # linear periodic system: exponential in Nh
    assert res["rms_vs_simulate"] < 1.5e-8  # measured 1.3e-9
    assert res["max_multiplier"] < 1.0             # the compared orbits are attracting
    assert res["nh_convergence"] < 1e-3  # measured 9.4e-5
    assert 0.9 < res["peak_omega"] < 1.1           # primary resonance, stiffness mean 1


def test_coulomb_constant(run):
    res, out = run("coulomb_constant")
    assert (out / "coulomb_constant.png").stat().st_size > 10_000
    assert res["all_converged"]
    # the matrix-exponential construction reproduces Den Hartog's closed form for c = 0 ...
    assert abs(res["reference"][0.0] - res["closed_form_c0"]) < 3e-14  # measured 3.1e-15
    assert abs(res["reference"][0.0] - 2.626105) < 1e-6
    assert abs(res["reference"][0.1] - 2.346872) < 1e-6
    for c, err in res["errors"].items():
        # at the smallest ε, more harmonics reduce the error (algebraic convergence) ...
        assert np.all(np.diff(np.abs(err[-1])) < 0), (c, err)
        # ... to within 0.1 % of the exact peak
        assert res["best_error"][c] < 1e-3 * res["reference"][c]
        # at the largest Nh, the ε = 0.1 error is O(ε): of order ε/10, much more than at small ε
        assert 0.02 < abs(err[0, -1]) / 0.1 < 0.2
        assert abs(err[-1, -1]) < 0.5 * abs(err[0, -1])
        assert -0.2 < res["eps_slope"][c] < -0.02
        assert 0.5 < res["nh_order"][c] < 2.0


def test_coulomb_time_varying(run):
    res, out = run("coulomb_time_varying")
    assert (out / "coulomb_time_varying.png").stat().st_size > 10_000
    assert res["all_converged"] and res["simulate_periodic"]
    # same regularised system in both: the difference is the HB truncation (Nh = 40)
    assert res["rms_vs_simulate"] < 5e-3
    # the time-varying load changes the response substantially (Fig. 2a)
    assert res["ratio_at_0.5"] < 0.8
    assert res["peak"]["varying"][1] < res["peak"]["constant"][1]
    for omega_peak, _ in res["peak"].values():
        assert 0.85 < omega_peak < 1.1             # friction does not shift the resonance much


def test_van_der_pol(run):
    res, out = run("van_der_pol")
    assert (out / "van_der_pol.png").stat().st_size > 10_000
    for mu in (1.0, 2.0):
        assert res["period_error"][mu] < 2e-12        # vs DOP853 at rtol 1e-13
    err = np.asarray(res["errors"])
    assert np.all(np.diff(np.log10(err)) < -0.5)     # geometric: > 3x per 5 harmonics
    assert res["trivial_multiplier_error"] < 5e-12  # measured 5.4e-13
    assert res["liouville_error"] < 5e-15  # measured 4.4e-16
    assert abs(res["hopf_amplitude_ratio"] - 2.0) < 1e-6   # A = 2√μ near the Hopf point


def test_two_tone_duffing(run):
    res, out = run("two_tone_duffing")
    assert (out / "two_tone_duffing.png").stat().st_size > 10_000
    assert res["pointwise_error"] < 1e-6            # truncation of N = 8 (measured 1.5e-7)
    assert res["rms_window_change"] < 1e-6          # the time average is converged
    assert abs(res["rms_torus"] - res["rms_time"]) < 5e-7  # measured 5.2e-8
    assert res["sweep_converged"]


def test_mass_on_belt(run):
    res, out = run("mass_on_belt")
    assert (out / "mass_on_belt.png").stat().st_size > 10_000
    assert res["all_converged"]
    assert max(res["period_rel_error"]) < 1e-3      # exact DLFT, Nh = 40 (measured 4e-4)
    assert max(res["amplitude_rel_error"]) < 6e-3
    assert max(res["stick_fraction_error"]) < 0.015
    assert abs(res["hopf_v"] - res["hopf_closed_form"]) < 1e-9


def test_pwm_free_carrier(run):
    res, out = run("pwm_free_carrier")
    assert (out / "pwm_free_carrier.png").stat().st_size > 10_000
    assert res["n_converged"] + res["equal_frequency_points"] == res["n_points"]
    assert res["exact_vs_regularized"] < 0.02        # tanh ε = 1e-3·V vs exact DLFT (measured 4.5e-3)
    assert res["locked_ratio_error"] < 4e-4          # torus N = (20, 10) vs ν = 2 (measured 1.7e-4)


def test_refine_exact_friction(run):
    res, out = run("refine_exact_friction")
    assert (out / "refine_exact_friction.png").stat().st_size > 10_000
    assert res["all_converged"] and res["all_stable"] and res["max_mu"] < 1
    assert res["max_err_refined"] < 1e-6 < res["max_err_hb"]  # exact orbit vs HB's O(1/Nh)
    assert res["stick_fraction_err"] < 1e-12  # measured 1.1e-13
    assert res["stuck_status"] == ("STUCK_CONTINUUM", "STUCK_CONTINUUM")
    assert res["stuck_max_coefficient"] < 1e-12  # the least-offset member of |sin Ωτ − c| <= 1.5: θ ≡ 0


def test_linear_response_pwm(run):
    res, out = run("linear_response_pwm")
    assert (out / "linear_response_pwm.png").stat().st_size > 10_000
    assert (out / "linear_response_pwm.csv").read_text().startswith("probe_omega,abs_k-2")
    assert res["method"] == "saltation" and 0.4 < res["stick_fraction"] < 0.5  # measured 0.453
    # the stick phases modulate the probe: sidebands ±1 as large as the direct response
    assert res["max_sideband"][-1] > 0.5 * res["max_sideband"][0] and res["max_sideband"][1] > 0.3
    # −Ω_p² H_k -> the slip indicator's c_k, the gap falling like 1/Ω_p (measured 3.3e-2, 1.3e-2,
    # 7.1e-3, 3.7e-3 at Ω_p = 15, 30, 60, 120): 1.26e-2 at Ω_p = 30
    assert res["high_frequency_gap"] < 0.02
    # the regularised law cannot stick: its (Hill) linearisation differs visibly (measured 0.113)
    assert 0.02 < res["regularised_gap"] < 0.3


def test_verified_run(run):
    res, out = run("verified_run")
    [skipped] = res["skipped"]
    assert "'junk_plugin'" in skipped and "'junk': 42" in skipped
    # the duffing scene writes its sweeps, its steady states and its figure (issue 12); manifest last
    assert res["files"] == ["duffing.csv", "duffing_states.csv", "duffing.png", "duffing.json", "duffing.manifest.json"]
    assert res["verified"] and res["tampered_detected"]
    assert res["tampered_problems"] == ["duffing.csv does not match the manifest"]
    assert (out / "duffing.csv").read_text().count("\n") == 23  # header + 2 sweeps × n_omega = 11 rows, restored


def test_bifurcation_curves(run):
    res, out = run("bifurcation_curves")
    assert (out / "bifurcation_curves.png").stat().st_size > 20_000 and res["status"] == "FINISHED"
    # the folds continue_response locates at F = 0.2, 0.4, 0.8 are the curve's exact points there
    assert res["sweep_folds_vs_curve"] < 5e-11  # measured 8.5e-12 (the sweeps' location tolerance)
    # the cusp of tests/test_bifurcation.py (Nh = 9, shooting to 5e-15); Nh = 5 resolves it to 6e-12
    assert abs(res["cusp_F"] - 0.0937764957) < 1e-10 and abs(res["cusp_omega"] - 1.0901095026) < 1e-10


def test_modal_synthesis(run):
    """Single nonlinear mode theory against the full forced response (issue 25)."""
    res, out = run("modal_synthesis")
    assert (out / "modal_synthesis.png").stat().st_size > 20_000
    # Duffing: the synthesised Ω at the forced branch's own amplitudes (a > 0.05), both sides of
    # the resonance; the remaining difference is the theory's (higher harmonics and their phase)
    assert res["duffing_points"] > 20 and res["duffing_folds_forced"] == 2
    assert res["duffing_max_rel_omega_error"] < 1e-3  # measured 2.1e-4 (median 2.6e-5)
    # the Jenkins chain: one root at every Ω of the sweep; amplitude within a few % near resonance
    assert res["friction_sweep_status"] == "CONVERGED" and res["friction_all_omegas_answered"]
    assert res["friction_median_rel_amplitude_error"] < 2e-2  # measured 6.5e-3
    assert res["friction_max_rel_amplitude_error"] < 0.1  # measured 3.4e-2 (fast), 7.5e-2 (full)
    assert abs(res["friction_peak_synthesis"] / res["friction_peak_sweep"] - 1) < 5e-2  # measured 1.3e-2


def test_nlvib_friction_mode(run):
    """NLvib's EXAMPLES/05 (2-DOF chain, tanh dry friction, EPMC): HB, shooting, the ε → 0 limit."""
    res, out = run("nlvib_friction_mode")
    assert (out / "nlvib_friction_mode.png").stat().st_size > 10_000
    assert res["n_shooting"] == 2 and res["n_converged"] >= res["n_points"] - 2
    # macroslip: the free chain's first mode, ω/ω₀ = 0.954858 (measured 4.4e-6 away at a = 10)
    assert abs(res["hb_slip_limit"] - res["omega_free"]) < 4e-5
    # the regularised sign law is the tanh law: the same HB curve to round-off (measured 3.6e-15)
    assert res["tanh_equals_sign_hb"] < 1e-12
    # HB (H = 21) against the shooting of the same law: measured ω 1.2e-4, ξ 7.7e-4
    d_om, d_xi = res["hb_vs_shooting"]
    assert 1e-7 < d_om < 1.2e-3 and 1e-7 < d_xi < 7.7e-3
    # the exact Coulomb limit differs from the ε = 0.05 law by O(ε): measured ω 1.1e-5, ξ 6.4e-5
    d_om, d_xi = res["exact_vs_tanh"]
    assert 1e-8 < d_om < 1.1e-4 and 1e-8 < d_xi < 6.4e-4
    assert 2.0 < res["xi_max_percent"] < 6.0  # measured 3.66 % (the friction's peak damping)
