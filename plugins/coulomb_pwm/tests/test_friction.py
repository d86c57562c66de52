"""Friction laws: DLFT Jacobian, accuracy against the exact oracle, ε → 0, penalty independence."""

import numpy as np
import pytest

import hbcore
from hbcore_coulomb_pwm import model as M, reference as R
from hbcore_coulomb_pwm.friction import ExactCoulomb, LoadSampler


def _solve(load, omega, nh, **kw):
    b = hbcore.FourierBasis(nh)
    return hbcore.solve(M.torsional_oscillator(load, **kw), omega, b, x0=np.zeros(b.n_coef))


@pytest.mark.parametrize("nh", [6, 25, 50, 101])
def test_dlft_jacobian_matches_finite_differences(nh):
    """Nh = 6, 25, 50, 101: full product tables and dense synthesis, strided product matrices (n_coef
    51 > PM_TABLE_MAX_COEF), the FFT synthesis (K = 256 > DENSE_DFT_MAX_SAMPLES) and column factors
    not broadcast to full blocks (n_coef 203 > residual.FULL_FACTOR_MAX_COEF)."""
    load = M.make_load("pwm_exact", Q=0.6, alpha=0.8)
    problem = hbcore.HBProblem(M.torsional_oscillator(load), hbcore.FourierBasis(nh))
    sol = hbcore.solve(problem.system, 0.45, problem.basis, x0=np.zeros(problem.n_coef))
    rng = np.random.default_rng(0)
    a = sol.coefficients.ravel() + 1e-2 * rng.standard_normal(problem.n_unknowns)  # generic point near stick-slip
    J = problem.jacobian(a, 0.45)
    h = 1e-7
    Jfd = np.column_stack([(problem.residual(a + h * e, 0.45) - problem.residual(a - h * e, 0.45)) / (2 * h)
                           for e in np.eye(problem.n_unknowns)])
    # A sample crossing the friction limit within ±h would spoil one column; the point is generic.
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=3e-7)  # measured 3.3e-8 (finite differences)
    grid = problem.grid(0.45)
    forces = problem.element_samples(a, 0.45)[0][2]
    F = problem.elements[0].limit(grid)
    assert np.all(np.abs(forces.force) <= F + 1e-14)   # the force stays in the friction cone


def test_dlft_newton_converges_faster_than_quadratically_along_a_sweep():
    """Order of convergence from each point's residual history, warm-started along a sweep.

    The exact DLFT law is piecewise smooth: once Newton has the right stick/slip pattern the last
    step lands on machine precision, so the order of the last step, p = log r_n / log r_(n-1),
    is above 2 at every point (measured: 4.2 to 16 on this sweep).
    """
    system = M.torsional_oscillator(M.make_load("pwm_exact", Q=0.6, alpha=0.8))
    basis = hbcore.FourierBasis(20)
    fr = hbcore.frequency_response(system, np.linspace(0.2, 1.5, 27), basis, x0=np.zeros(41))
    assert fr.success
    orders = []
    for i, om in enumerate(fr.omega):  # re-solve each point from its predecessor, keeping the history
        sol = hbcore.solve(system, om, basis, x0=fr.solution(i - 1) if i else np.zeros(41),
                           newton=hbcore.Newton(ftol=1e-14))
        r = np.asarray(sol.residual_norms)
        assert sol.success and r[-1] < 1e-14 and len(r) >= 2 and r[-2] < 1e-1, (om, r)
        orders.append(np.log(r[-1]) / np.log(r[-2]))
    assert min(orders) > 3.0, np.round(orders, 2)


# Paper cases (load, alpha) at stick-slip (0.2-0.53) and slip (1.0, 1.5) frequencies.
CASES = [(0.1, 0.8), (0.6, 0.8), (0.6, 1.0), (0.6, 0.4)]
OMEGAS = [0.2, 0.45, 0.53, 1.0, 1.5]


@pytest.fixture(scope="module")
def oracle():
    return {(L, a): [R.solve_periodic(om, L if a == 1 else R.pwm_load(L, a, "exact")) for om in OMEGAS]
            for L, a in CASES}


@pytest.mark.parametrize("case", CASES)
def test_hbm_matches_exact_reference_within_truncation(case, oracle):
    L, a = case
    load = L if a == 1 else M.make_load("pwm_exact", Q=L, alpha=a)
    errs = {}
    for nh in (10, 40):
        errs[nh] = np.array([abs(_solve(load, om, nh).rms - ref.theta_rms) / ref.theta_rms
                             for om, ref in zip(OMEGAS, oracle[case])])
        # measured: max error ~ 1.2/Nh (heavy load above resonance is the worst case);
        # at the stick-slip points below resonance it is < 0.4/Nh
        assert errs[nh].max() < 1.5 / nh, (nh, errs[nh])
        assert errs[nh][:3].max() < 0.5 / nh, (nh, errs[nh])
    assert errs[40].mean() < errs[10].mean()   # converges with the harmonic count


def test_regularized_law_tends_to_exact_law():
    load = M.make_load("pwm_exact", Q=0.6, alpha=0.8)
    exact = _solve(load, 0.45, 20).rms
    gaps = [abs(_solve(load, 0.45, 20, friction="regularized", eps=eps).rms - exact) for eps in (1.0, 1e-1, 1e-3)]
    # the gap to the exact (DLFT) law shrinks monotonically with ε (measured relative gaps 0.36, 1.1e-2, 2.3e-3)
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 5e-3 * exact and gaps[0] > 10 * gaps[2]


def test_penalty_does_not_change_the_answer_beyond_truncation():
    load = M.make_load("pwm_exact", Q=0.6, alpha=0.8)
    rms = [_solve(load, 0.45, 25, penalty=p).rms for p in (1.0, 3.0, 10.0)]
    assert max(rms) - min(rms) < 0.25 / 25 * max(rms)


def test_exact_pulse_is_cell_averaged_on_the_aft_grid():
    pulse = M.make_load("pwm_exact", Q=2.0, alpha=0.3)
    K = 64
    phi = 2 * np.pi * np.arange(K) / K
    samples = LoadSampler(pulse)(phi)
    assert np.all((samples >= 0) & (samples <= 2.0))
    assert samples.mean() == pytest.approx(2.0 * 0.3, rel=1e-12)   # cell averages keep the mean exactly


def test_bad_arguments():
    with pytest.raises(ValueError, match="penalty"):
        ExactCoulomb(0.6, penalty=0.0)
    with pytest.raises(ValueError, match="friction"):
        M.torsional_oscillator(0.6, friction="viscous")
    with pytest.raises(ValueError, match=">= 0"):
        LoadSampler(-1.0)
    with pytest.raises(ValueError, match="duty"):
        M.make_load("pwm", Q=1.0, alpha=1.2)
