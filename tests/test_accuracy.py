"""A-posteriori error estimates against true errors, and the adaptive harmonic count."""

import pathlib
import re

import numpy as np
import pytest

import hbcore
from hbcore import accuracy

model = pytest.importorskip("hbcore_coulomb_pwm.model")
from hbcore_coulomb_pwm import loads, reference  # noqa: E402

ZETA = 0.07


def _system(load, alpha):
    N = load if alpha >= 1 else loads.FourierLoad.pwm(load, alpha, 0.0, 50)
    return model.torsional_oscillator(N, zeta=ZETA, friction="exact"), N


# Stick-slip and slip points of the paper's cases, including the ones where two levels agree by
# accident (N=0.3, Ω=1.2) and where the error decays slowest (N=0.6, Ω=1.5).
CASES = [(0.6, 1.0, 0.4), (0.3, 1.0, 1.2), (0.6, 1.0, 1.5), (0.6, 0.8, 0.9), (0.1, 1.0, 0.6)]


def _documented_bounds():
    """The bounds docs/accuracy.md states for this test: ``(lower, upper)`` factors on the true error."""
    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "accuracy.md").read_text(encoding="utf-8")
    m = re.search(r"asserts `estimate ≥ ([0-9.]+) × true error` \(and `≤ ([0-9.]+) × true`", text)
    assert m, "docs/accuracy.md no longer states the bounds of test_estimate_bounds_true_error_of_friction_cases"
    return float(m.group(1)), float(m.group(2))


def test_the_documented_bounds_are_the_tested_ones():
    assert _documented_bounds() == (0.5, 150.0)


@pytest.mark.parametrize("load, alpha, omega", CASES)
def test_estimate_bounds_true_error_of_friction_cases(load, alpha, omega):
    system, N = _system(load, alpha)
    exact = reference.solve_periodic(omega, N, zeta=ZETA).theta_rms
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(50))
    est = sol.error_estimate()
    true = abs(sol.rms - exact)
    assert est.success and est.status == "OK" and est.levels == (50, 25, 12)
    # never underestimates by more than a factor 2, and stays useful (within 150x: the safety
    # factor 3 of the recalibration against exact orbits, issue 10, is 1.5x the first one's 2).
    # Measured ratios est/true on CASES: 3.26, 24.2, 1.49, 1.07, 103 (N = 0.1, Ω = 0.6).
    lower, upper = _documented_bounds()
    assert est.value >= lower * true, (est.value, true)
    assert est.value <= upper * max(true, 1e-6 * exact), (est.value, true)
    assert est.relative == pytest.approx(est.value / sol.rms)


def test_estimate_of_smooth_duffing_is_conservative_and_small():
    cubic = hbcore.Nonlinearity("x**3")
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 0.5}}, nonlinearities=[cubic])
    fine = hbcore.solve(system, 1.2, hbcore.FourierBasis(40))
    est = {}
    for nh in (8, 16):
        sol = hbcore.solve(system, 1.2, hbcore.FourierBasis(nh), x0=fine)
        est[nh] = accuracy.estimate_error(sol).value
        assert est[nh] >= abs(sol.rms - fine.rms)
    # exponential convergence of a smooth law shows in the estimate too
    assert est[16] < 1e-2 * est[8] and est[16] < 1e-4 * sol.rms


def test_linear_system_has_zero_estimate_and_nh1_cannot_be_estimated():
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}})
    est = hbcore.solve(system, 0.9, hbcore.FourierBasis(8)).error_estimate()
    assert est.value < 1e-12
    est1 = hbcore.solve(system, 0.9, hbcore.FourierBasis(1)).error_estimate()
    assert not est1.success and est1.status == "TOO_FEW_HARMONICS" and np.isinf(est1.value)


def test_unconverged_solution_gets_infinite_estimate():
    system, _ = _system(0.6, 1.0)
    sol = hbcore.solve(system, 0.4, hbcore.FourierBasis(20), newton=hbcore.Newton(max_iter=1))
    assert not sol.success
    est = sol.error_estimate()
    assert not est.success and np.isinf(est.value)


def test_sweep_estimates_match_point_estimates():
    system, _ = _system(0.6, 1.0)
    omegas = np.array([0.4, 0.8, 1.5])
    fr = hbcore.frequency_response(system, omegas, hbcore.FourierBasis(20))
    E = fr.error_estimate()
    assert E.success and E.value.shape == (3,)
    for i, om in enumerate(omegas):
        e = accuracy.estimate_error(fr.solution(i))
        assert E.value[i] == pytest.approx(e.value, rel=1e-6, abs=1e-12)


def test_solve_adaptive_meets_tolerance_against_oracle():
    system, N = _system(0.6, 0.8)
    exact = reference.solve_periodic(0.9, N, zeta=ZETA).theta_rms
    res = hbcore.solve_adaptive(system, 0.9, rtol=1e-2)
    assert res.success and res.status == "CONVERGED"
    assert len(res.ladder) >= 3 and res.ladder[0] == 4
    assert abs(res.rms - exact) <= 1e-2 * exact
    assert res.estimate >= 0.5 * abs(res.rms - exact)


def test_adaptive_response_spends_harmonics_where_needed():
    system, _ = _system(0.6, 1.0)
    omegas = np.array([0.4, 0.6, 1.0, 1.5])  # N=0.6: Ω = 1 is easy, the others need Nh = 64
    A = hbcore.adaptive_response(system, omegas, rtol=1e-2, n_max=64)
    assert A.n_harmonics.shape == (4,) and set(A.status) <= {"CONVERGED", "TOLERANCE_NOT_MET", "FAILED"}
    assert A.n_harmonics[2] < A.n_harmonics[0] == 64
    assert A.status[1] == "TOLERANCE_NOT_MET" and not A.success
    # an answer that missed rtol keeps its numbers, and its Solution says what it missed
    assert np.isfinite(A.rms[1]) and "did not meet the accuracy target" in A.solution(1).message
    assert A.solution(1).rms == A.solutions[1].rms and A.solution(2).message == "converged"
    # a point that does not meet rtol says so; one that does has an estimate below rtol
    for st, e, r in zip(A.status, A.estimate, A.rms):
        if st == "CONVERGED":
            assert e <= 1e-2 * r


def test_adaptive_argument_checks():
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}})
    with pytest.raises(ValueError, match="n_max"):
        hbcore.solve_adaptive(system, 1.0, n_min=16, n_max=8)
    with pytest.raises(ValueError, match="rtol"):
        hbcore.solve_adaptive(system, 1.0, rtol=0.0)
    res = hbcore.solve_adaptive(system, 1.0, rtol=1e-6)
    assert res.success and res.n_harmonics == 16  # linear: third level at the earliest
