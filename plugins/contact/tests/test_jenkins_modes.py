"""Exact nonlinear modes (EPMC) of Jenkins friction systems: `hbcore.refine` of a mode point.

The check is an independent event-driven EPMC shooting written for these tests
(`_epmc_reference.JenkinsChain`: solve_ivp with the slider's stick/slip events, the orbit started
at the slider's reversal, fsolve on (q(0), q'(0), ω, ξ), the amplitude integrated as ODE states),
the full-stick limit in closed form, finite differences of the shooting problem's Jacobian, and
the convergence of harmonic balance's (ω, ξ) to the exact ones as Nh grows.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import hbcore
from hbcore_contact import models
from hbcore_contact.jenkins import Jenkins

sys.path.insert(0, str(Path(__file__).parent))
from _epmc_reference import JenkinsChain  # noqa: E402

M1, C1, K1, KT1, FS1 = 1.0, 0.01, 1.0, 1.0, 0.2


def one_dof():
    return hbcore.System(mass=[[M1]], damping=[[C1]], stiffness=[[K1]], nonlinearities=[Jenkins(KT1, FS1)])


def two_dof():
    return models.two_dof_jenkins(forcing=0.0).replace(forcing=None)


def _reference(system):
    el = system.nonlinearities[0]
    return JenkinsChain(system.mass, system.damping, system.stiffness, el.stiffness, el.slip_force)


def _reference_mode(system, exact):
    """The reference's (ω, ξ) at the exact point's amplitude, started from the exact orbit's
    state at its maximum of DOF 0 (the reference's own time origin)."""
    tau = np.linspace(0.0, exact.orbit.period, 4001)
    y = exact.orbit.states(tau)
    k = int(np.argmax(y[0]))
    n = system.n_dof
    guess = np.concatenate([y[:n, k], y[n + 1:2 * n, k], [exact.omega, exact.damping_ratio]])
    omega, xi, _ = _reference(system).mode(exact.modal_amplitude, guess)
    return omega, xi


@pytest.fixture(scope="module")
def curve_1dof():
    # from full stick (a < Fs/kt·√m = 0.2) through micro to macro slip
    return hbcore.nonlinear_mode(one_dof(), np.geomspace(0.05, 2.0, 10), hbcore.FourierBasis(15, n_samples=1024))


@pytest.fixture(scope="module")
def curve_2dof():
    return hbcore.nonlinear_mode(two_dof(), np.geomspace(0.01, 10.0, 10), hbcore.FourierBasis(7, n_samples=512))


@pytest.mark.parametrize("index", [5, 9])  # a = 0.39 (stick-slip), 2.0 (macro slip)
def test_refined_1dof_mode_equals_an_independent_epmc_shooting(curve_1dof, index):
    hb = curve_1dof.solution(index)
    exact = hbcore.refine(hb)
    assert exact.success and isinstance(exact, hbcore.results.ModeSolution)
    assert 0.0 < exact.stick_fraction[0] < 1.0
    omega, xi = _reference_mode(one_dof(), exact)
    # measured: |Δω| 5.5e-13, 5.4e-12; |Δξ| 2.7e-12, 1.3e-11
    assert abs(exact.omega - omega) < 5e-11
    assert abs(exact.damping_ratio - xi) < 1.5e-10
    assert abs(exact.modal_amplitude - hb.modal_amplitude) < 1e-10 * hb.modal_amplitude  # measured 1.9e-11
    # and harmonic balance is near, not equal (Nh = 15: |Δω|/ω 1.6e-8, 1.9e-7)
    assert 1e-9 < abs(hb.omega - omega) / omega < 1e-3


@pytest.mark.parametrize("index", [6, pytest.param(4, marks=pytest.mark.slow), pytest.param(5, marks=pytest.mark.slow),
                                   pytest.param(7, marks=pytest.mark.slow), pytest.param(8, marks=pytest.mark.slow),
                                   pytest.param(9, marks=pytest.mark.slow)])
def test_refined_2dof_chain_mode_equals_an_independent_epmc_shooting(curve_2dof, index):
    # a = 0.22 ... 10: the slider sticks 16 % ... 2.7 % of the period (a = 1: 8 %)
    hb = curve_2dof.solution(index)
    exact = hbcore.refine(hb)
    assert exact.success and 0.0 < exact.stick_fraction[0] < 1.0
    omega, xi = _reference_mode(two_dof(), exact)
    # measured: |Δω| 1.1e-13..2.2e-11 (ω ≈ 24.2; a = 1: 1.8e-12), |Δξ| 8e-14..1.1e-12 (a = 1: 2.3e-13)
    assert abs(exact.omega - omega) < 2e-10
    assert abs(exact.damping_ratio - xi) < 1e-11
    # every measure is the exact orbit's: the amplitude by quadrature equals the asked one,
    # the rms those of the orbit's trajectory
    tau = np.linspace(0, exact.orbit.period, 20001)[:-1]
    q = exact.orbit.displacement(tau)
    assert np.allclose(exact.rms, np.sqrt(np.mean(q**2, axis=1)), rtol=1e-12, atol=0)  # measured 1.1e-16
    qm = q - q.mean(axis=1, keepdims=True)
    a_direct = np.sqrt(2 * np.mean(np.einsum("ik,ij,jk->k", qm, two_dof().mass, qm)))
    assert abs(a_direct - hb.modal_amplitude) < 1e-12 * hb.modal_amplitude  # measured 1.4e-15 (a = 1)


def test_full_stick_limit_is_the_stuck_linear_mode_in_closed_form(curve_1dof):
    # every amplitude below Fs/kt (√m = 1) sticks: M q'' + (C − 2ξωM) q' + (K + kt) q = 0 is
    # periodic for ω = √((K + kt)/M), ξ = C/(2Mω) exactly
    exact = hbcore.refine(curve_1dof.solution(1))
    assert exact.success and exact.stick_fraction[0] == 1.0
    w = np.sqrt((K1 + KT1) / M1)
    assert abs(exact.omega - w) < 1e-11  # measured 0 (harmonic balance is exact in stick)
    assert abs(exact.damping_ratio - C1 / (2 * M1 * w)) < 1e-12


def test_full_stick_limit_of_the_chain_is_the_stuck_system_s_eigenvalue(curve_2dof):
    # the stuck chain's damping (C = 0.002·K) is not proportional to K + kt e0e0ᵀ: the EPMC
    # point is the root (ω, ξ) of det(−ω²M + iω(C − 2ξωM) + K_s) = 0, two real equations
    from scipy.optimize import fsolve

    s = two_dof()
    Ks = s.stiffness + 200.0 * np.outer([1, 0], [1, 0])

    def eq(u):
        w, x = u
        d = np.linalg.det(-w * w * s.mass + 1j * w * (s.damping - 2 * x * w * s.mass) + Ks)
        return [d.real, d.imag]

    w0 = np.sqrt(np.linalg.eigvalsh(np.linalg.solve(s.mass, Ks)).min())
    w, x = fsolve(eq, [w0, 0.02], xtol=1e-14)
    exact = hbcore.refine(curve_2dof.solution(1))
    assert exact.success and exact.stick_fraction[0] == 1.0
    assert abs(exact.omega - w) < 1e-10 * w  # measured 1.4e-15 relative
    assert abs(exact.damping_ratio - x) < 1e-11


def _hb_errors(system, amps, index, exact, harmonics, n_samples):
    out = []
    for nh in harmonics:
        hb = hbcore.nonlinear_mode(system, amps, hbcore.FourierBasis(nh, n_samples=n_samples)).solution(index)
        out.append((abs(hb.omega - exact.omega) / exact.omega, abs(hb.damping_ratio - exact.damping_ratio)
                    / exact.damping_ratio))
    return np.array(out)


def test_harmonic_balance_converges_to_the_exact_mode_at_order_about_three():
    # AFT samples fixed and many (the play operator between samples is exact at 4096: the
    # error is truncation's); measured slopes on Nh = 5, 9, 17: ω 2.55, ξ 2.89 (errors 1.1e-5 ->
    # 4.7e-7 in ω, 1.6e-4 -> 4.8e-6 in ξ)
    system, amps = one_dof(), np.geomspace(0.05, 1.0, 8)
    exact = hbcore.refine(hbcore.nonlinear_mode(system, amps, hbcore.FourierBasis(9, n_samples=4096)).solution(5))
    nh = np.array([5, 9, 17])
    err = _hb_errors(system, amps, 5, exact, nh, 4096)
    for k in range(2):
        assert np.all(np.diff(np.log(err[:, k])) < 0)
        slope = -np.polyfit(np.log(nh), np.log(err[:, k]), 1)[0]
        assert 2.0 < slope < 4.0, slope


@pytest.mark.slow
@pytest.mark.parametrize("which", ["1dof", "2dof"])
def test_convergence_order_study(which):
    # measured slopes (n_samples 16384, Nh 3..31): 1-DOF ω 3.5, ξ 3.7; 2-DOF ω 3.1, ξ 3.2
    system = one_dof() if which == "1dof" else two_dof()
    amps = np.geomspace(0.05, 1.0, 8) if which == "1dof" else np.geomspace(1e-2, 3.0, 10)
    index = len(amps) - 3
    exact = hbcore.refine(hbcore.nonlinear_mode(system, amps, hbcore.FourierBasis(15, n_samples=16384))
                          .solution(index))
    nh = np.array([3, 5, 7, 11, 15, 21, 31])
    err = _hb_errors(system, amps, index, exact, nh, 16384)
    for k in range(2):
        slope = -np.polyfit(np.log(nh), np.log(err[:, k]), 1)[0]
        assert 2.0 < slope < 4.5, (k, slope, err[:, k])


def test_nonlinear_mode_refine_true_reports_harmonic_balance_s_error_per_point(tmp_path):
    amps = np.geomspace(0.1, 2.0, 3)  # full stick, stick-slip, macroslip
    curve = hbcore.nonlinear_mode(one_dof(), amps, hbcore.FourierBasis(15, n_samples=1024), refine=True)
    assert curve.exact_converged.all()
    # each exact point is hbcore.refine of the HB point, and its error the difference of the two
    exact = hbcore.refine(curve.solution(2))
    assert curve.omega_exact[2] == exact.omega and curve.damping_ratio_exact[2] == exact.damping_ratio
    assert curve.omega_error[2] == abs(curve.omega[2] - exact.omega) / exact.omega
    # stuck: HB is exact (measured 0); slipping: 1e-7..1e-3 (measured 9e-7, 5.6e-5 in ω)
    assert curve.omega_error[0] < 1e-12 and curve.damping_ratio_error[0] < 1e-12
    assert np.all((1e-8 < curve.omega_error[1:]) & (curve.omega_error[1:] < 1e-3))
    assert np.all(curve.damping_ratio_error[1:] > curve.omega_error[1:])  # ξ is the harder one
    # hbcore.refine(curve) is the same refinement
    again = hbcore.refine(hbcore.nonlinear_mode(one_dof(), amps, hbcore.FourierBasis(15, n_samples=1024)))
    assert np.array_equal(again.omega_exact, curve.omega_exact)
    rows = curve.table()
    assert {"omega_exact", "damping_ratio_exact", "rms_exact", "omega_error", "exact_status"} <= set(rows[1])
    curve.to_csv(tmp_path / "mode.csv")
    assert "omega_error" in (tmp_path / "mode.csv").read_text().splitlines()[0]


def test_refine_flag_is_checked():
    with pytest.raises(hbcore.ArgumentTypeError, match="refine"):
        hbcore.nonlinear_mode(one_dof(), [0.1, 0.2], refine="yes")
    with pytest.raises(AttributeError, match="not refined"):
        hbcore.nonlinear_mode(one_dof(), [0.1, 0.2], hbcore.FourierBasis(5)).omega_exact


def test_first_harmonic_definition_is_met_by_the_exact_orbit():
    # definition='first': a² = ψ₁ᴴMψ₁ of the exact orbit (its harmonics by quadrature) is the HB point's
    curve = hbcore.nonlinear_mode(two_dof(), [0.2, 1.0], hbcore.FourierBasis(7, n_samples=512), definition="first")
    hb = curve.solution(1)
    exact = hbcore.refine(hb)
    assert exact.success and exact.amplitude_definition == "first"
    c = exact.orbit.coefficients(hbcore.FourierBasis(31), exact.omega)  # many harmonics of the exact orbit
    M = two_dof().mass
    first = np.sqrt(c[:, 1] @ M @ c[:, 1] + c[:, 2] @ M @ c[:, 2])
    every = np.sqrt(sum(c[:, k] @ M @ c[:, k] for k in range(1, c.shape[1])))
    assert abs(first - hb.modal_amplitude) < 3e-14 * hb.modal_amplitude  # measured 3.1e-15
    assert every > first * (1 + 1e-6)  # the higher harmonics are not counted (measured +1.06e-5)


def test_a_mode_refinement_that_runs_out_of_budget_says_so(curve_1dof):
    exact = hbcore.refine(curve_1dof.solution(9), max_periods=2)
    assert not exact.success and exact.status == "BUDGET"
    assert "max_periods" in exact.message


def test_a_point_reported_as_minus_omega_is_refined_to_the_same_orbit(curve_1dof):
    # (−ω, −ξ) with the sine coefficients negated is the same q(τ) and the same C − 2ξωM: the
    # refinement returns ω > 0 and the same (ω, ξ) as from the point written with ω > 0
    from dataclasses import replace

    hb = curve_1dof.solution(7)
    coef = hb.coefficients.copy()
    coef[:, 1::2] *= -1.0
    alias = replace(hb, omega=-hb.omega, damping_ratio=-hb.damping_ratio, coefficients=coef)
    assert np.allclose(alias.displacement(np.linspace(0, 5, 7)), hb.displacement(np.linspace(0, 5, 7)))
    a, b = hbcore.refine(alias), hbcore.refine(hb)
    assert a.success and a.omega > 0
    # both within the refinement tolerance (tol = 1e-10): measured 4e-11 apart
    assert abs(a.omega - b.omega) < 4e-10 and abs(a.damping_ratio - b.damping_ratio) < 4e-10
