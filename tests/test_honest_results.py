"""Results never show a number they did not earn (issue 23): a result that is not an answer
measures NaN everywhere, keeps its iterate as ``last_iterate`` and says so when printed."""

import numpy as np
import pytest

import hbcore
from hbcore.builtin import duffing

#: The issue's case: a lightly damped softening Duffing at Ω = 0.95, Nh = 5.  From the linear start
#: plain Newton ends MAX_ITER (|R| ~ 1e2, rms 5.05 of a garbage iterate beyond the softening
#: spring's escape amplitude 1/sqrt(0.05) = 4.5); steady_states finds one state there, rms 1.39293.
SOFT = dict(zeta=0.01, k3=-0.05, force=0.1)
OMEGA = 0.95
BASIS = hbcore.FourierBasis(5)


def _all_nan(x):
    return bool(np.all(np.isnan(np.asarray(x, dtype=float))))


def _assert_not_an_answer(sol):
    assert not sol.success and not sol.status.ok
    for name in ("rms", "rms_ac", "mean", "amplitudes", "coefficients"):
        assert _all_nan(getattr(sol, name)), name
    tau, x, v = sol.time_series(16)
    assert _all_nan(x) and _all_nan(v) and np.all(np.isfinite(tau) == np.isfinite(sol.omega))
    assert _all_nan(sol.displacement([0.0, 1.0])) and _all_nan(sol.velocity([0.3]))
    assert _all_nan(sol.acceleration([0.3]))
    assert np.isnan(sol.dissipated_energy())
    text = repr(sol)
    assert "not an answer" in text and "rms=" not in text and "last_iterate" in text


def test_unconverged_solve_measures_nan_and_keeps_its_iterate():
    system = duffing(**SOFT)
    # a start of the caller's own goes straight to Newton (no cold-start ladder)
    sol = hbcore.solve(system, OMEGA, BASIS, x0=np.zeros((1, BASIS.n_coef)), newton=hbcore.Newton(max_iter=2))
    assert sol.status == "MAX_ITER"
    _assert_not_an_answer(sol)
    # the iterate kept is the one Newton stopped at: its residual is the last one recorded
    prob = sol.problem
    r = prob.residual(sol.last_iterate.ravel(), OMEGA) / prob.residual_scale
    assert np.max(np.abs(r)) == pytest.approx(sol.residual_norm, rel=1e-12)
    assert np.all(np.isfinite(sol.last_iterate)) and sol.last_iterate.shape == (1, BASIS.n_coef)
    # ... and is a start a user can hand back: a solve from it starts where this one stopped
    again = hbcore.solve(system, OMEGA, BASIS, x0=sol, newton=hbcore.Newton(max_iter=1))
    assert again.residual_norms[0] == pytest.approx(sol.residual_norm, rel=1e-12)


def test_converged_solution_has_no_last_iterate():
    sol = hbcore.solve(duffing(), 1.0, BASIS)
    assert sol.success and sol.last_iterate is None and np.isfinite(sol.rms)
    assert "rms=" in repr(sol) and "not an answer" not in repr(sol)


def test_sweep_point_solution_is_the_same_nan_with_the_raw_iterate():
    fr = hbcore.frequency_response(duffing(**SOFT), [0.9, OMEGA], BASIS, newton=hbcore.Newton(max_iter=1),
                                   folds="ignore")
    bad = [i for i in range(fr.n_points) if not fr.status[i].ok]
    assert bad, fr.status
    for i in bad:
        s = fr.solution(i)
        _assert_not_an_answer(s)
        assert np.array_equal(s.last_iterate, fr.raw_coefficients[i])


def test_refine_of_a_zeno_or_failed_seed_is_not_an_answer():
    """``replace`` of a converged solution to a failure status (refine's ZENO path) holds the
    seed's coefficients as the iterate."""
    import dataclasses

    sol = hbcore.solve(duffing(), 1.0, BASIS)
    bad = dataclasses.replace(sol, success=False, status="ZENO", message="zeno")
    _assert_not_an_answer(bad)
    assert np.array_equal(bad.last_iterate, sol.coefficients)
    # replacing again keeps the iterate (idempotent)
    again = dataclasses.replace(bad, message="still zeno")
    assert np.array_equal(again.last_iterate, sol.coefficients) and _all_nan(again.coefficients)


def test_limit_cycle_on_the_equilibrium_measures_nan():
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": 1.0})])
    sol = hbcore.limit_cycle(vdp, 0.9, hbcore.FourierBasis(10), amplitude=1e-9)
    assert sol.status == "EQUILIBRIUM"
    _assert_not_an_answer(sol)
    assert np.isnan(sol.period)  # the cycle's frequency is an unknown: not earned either
    assert np.max(np.abs(sol.last_iterate)) < 1e-6


def test_unconverged_torus_solution_measures_nan():
    s = hbcore.System(mass=1.0, damping=0.2, stiffness=1.0, forcing={"cos": {1: 0.3, (0, 1): 0.3}},
                      nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    w = (1.0, np.sqrt(2.0))
    sol = hbcore.solve_quasiperiodic(s, w, hbcore.TorusBasis((3, 3)), newton=hbcore.Newton(max_iter=1))
    assert not sol.status.ok
    for name in ("rms", "rms_ac", "amplitudes", "coefficients"):
        assert _all_nan(getattr(sol, name)), name
    assert np.isnan(sol.amplitude(1, 0)) and _all_nan(sol.displacement([0.0, 0.5]))
    assert np.all(np.isfinite(sol.last_iterate)) and "not an answer" in repr(sol)
    # the iterate is a start: from it the solve converges
    assert hbcore.solve_quasiperiodic(s, w, hbcore.TorusBasis((3, 3)), x0=sol).success


def test_time_solution_without_a_periodic_orbit_measures_nan():
    ts = hbcore.simulate(duffing(), 1.0, max_periods=1, steady_state="integrate")
    assert ts.status == "MAX_PERIODS" and not ts.periodic
    for name in ("rms", "rms_ac", "mean", "amplitudes", "max_displacement", "x", "v", "coefficients"):
        assert _all_nan(getattr(ts, name)), name
    x, v = ts.last_period
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(ts.last_iterate))
    assert "not an answer" in repr(ts)


def test_adaptive_solution_that_failed_measures_nan():
    ad = hbcore.solve_adaptive(duffing(**SOFT), OMEGA, n_min=5, n_max=5, newton=hbcore.Newton(max_iter=2),
                               x0=np.zeros((1, BASIS.n_coef)))
    assert ad.status == "FAILED" and np.isnan(ad.rms)


# ----------------------------------------------------------------- a cold solve that finds the state
def _shooting_reference_rms():
    """The exact orbit by my own shooting: 20 periods from rest (DOP853, rtol = atol = 1e-12),
    then fsolve on the period map; rms by 8-point Gauss-Legendre on 256 panels of the closed
    period (|φ_T(y0) − y0| = 7e-16 measured)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import fsolve

    z, k3, F = SOFT["zeta"], SOFT["k3"], SOFT["force"]

    def f(t, y):
        return [y[1], F * np.cos(OMEGA * t) - 2 * z * y[1] - y[0] - k3 * y[0] ** 3]

    T = 2 * np.pi / OMEGA
    kw = dict(method="DOP853", rtol=1e-12, atol=1e-12)
    y = solve_ivp(f, (0, 20 * T), [0.0, 0.0], **kw).y[:, -1]
    y0 = fsolve(lambda y: solve_ivp(f, (0, T), y, **kw).y[:, -1] - y, y, xtol=1e-13)
    s = solve_ivp(f, (0, T), y0, dense_output=True, **kw)
    assert np.max(np.abs(s.y[:, -1] - y0)) < 1e-12
    x, w = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0, T, 257)
    a, b = edges[:-1], edges[1:]
    tt = ((0.5 * (b - a))[:, None] * x + (0.5 * (a + b))[:, None]).ravel()
    ww = np.repeat(0.5 * (b - a), 8) * np.tile(w, 256) / T
    return float(np.sqrt(np.sum(ww * s.sol(tt)[0] ** 2)))


def test_cold_solve_ramps_the_forcing_to_the_state_steady_states_finds():
    """Issue 23: from the linear start plain Newton and the retry ladder end MAX_ITER (|R| 1e2);
    the forcing ramp (continuation in the load from 2 %) reaches the one state at Ω = 0.95."""
    system = duffing(**SOFT)
    sol = hbcore.solve(system, OMEGA, BASIS)
    assert sol.success and sol.status == "CONVERGED", sol.message
    ss = hbcore.steady_states(system, np.linspace(0.5, 1.5, 41), BASIS)
    rows = [r for r in ss.table() if abs(r["omega"] - OMEGA) < 1e-12]
    assert len(rows) == 1  # one state at Ω = 0.95
    assert sol.rms == pytest.approx(rows[0]["rms"], abs=1e-10)  # measured 1.4e-12
    # against the exact orbit: measured 9.8e-11 (the Nh = 5 truncation; Nh = 20 gives 6e-13)
    assert sol.rms == pytest.approx(_shooting_reference_rms(), abs=1e-9)
