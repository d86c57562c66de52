"""Validation of the exact event-driven stick-slip oracle."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hbcore_coulomb_pwm import loads, reference as R

TWO_PI = 2 * math.pi


def _linear(omega, zeta, tp, tau, phase=0.0):
    z0 = tp / (1 - omega**2 + 2j * zeta * omega)
    z = z0 * np.exp(1j * (omega * tau + phase))
    return z.imag, (1j * omega * z).imag, abs(z0)


# ---------------------------------------------------------------------------
# (a) no friction -> closed-form linear response
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("omega", [0.45, 1.0, 1.7])
@pytest.mark.parametrize("load", [0.0, loads.RectangularPulse(0.8, 0.0),
                                  loads.FourierLoad([0.0, 0.0, 0.0])])
def test_no_friction_matches_closed_form(omega, load):
    res = R.solve_periodic(omega, load, zeta=0.07, tp=1.3, n_harmonics=3)
    assert res.status == 0, res.message
    th, dth, amp = _linear(omega, 0.07, 1.3, res.grid_tau)
    np.testing.assert_allclose(res.grid_theta, th, rtol=0, atol=3e-11 * amp)  # measured 2.8e-12·amp at most
    np.testing.assert_allclose(res.grid_dtheta, dth, rtol=0, atol=2e-11 * amp * omega)  # measured 2.1e-12·amp·Ω
    assert res.theta_rms == pytest.approx(amp / math.sqrt(2), rel=3e-12)  # measured 3.1e-13
    assert res.theta_rms_ac == pytest.approx(amp / math.sqrt(2), rel=3e-12)
    # harmonics: theta = Im(z e^{i w t}) = Re(z) sin + Im(z) cos
    z = 1.3 / (1 - omega**2 + 2j * 0.07 * omega)
    np.testing.assert_allclose(res.harmonics[:3], [0.0, z.real, z.imag], rtol=0, atol=3e-12 * amp)  # measured 2.9e-13·amp
    np.testing.assert_allclose(res.harmonics[3:], 0.0, rtol=0, atol=5e-13 * amp)  # measured 4.7e-14·amp
    assert res.e_friction == 0.0
    assert res.stick_fraction == 0.0 and res.n_stick_intervals == 0


# ---------------------------------------------------------------------------
# (b) Den Hartog (1930) continuous-motion solution
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("zeta,peak", [(0.0, 2.626105), (0.05, 2.346872)])
def test_den_hartog_continuous_slip(zeta, peak):
    # x'' + 2 zeta x' + x + 0.3 sgn(x') = cos(0.8 t): cosine forcing = phase pi/2
    res = R.solve_periodic(0.8, 0.3, zeta=zeta, forcing_phase=math.pi / 2)
    assert res.status == 0, res.message
    assert res.stick_fraction == 0.0                 # continuous motion, two stops
    assert res.theta_max_abs == pytest.approx(peak, abs=1e-6)
    # sine forcing only shifts time: the peak is unchanged
    res_sin = R.solve_periodic(0.8, 0.3, zeta=zeta)
    assert res_sin.theta_max_abs == pytest.approx(res.theta_max_abs, abs=5e-12)  # measured 5.5e-13
    assert res_sin.theta_rms == pytest.approx(res.theta_rms, abs=4e-12)  # measured 3.4e-13


# ---------------------------------------------------------------------------
# (c) energy balance: friction + viscous dissipation = forcing work
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("omega,load", [
    (0.3, 0.6),                                                  # stick-slip, constant load
    (0.45, R.pwm_load(0.6, 0.8)),                                # exact pulse, stick-slip
    (1.0, R.pwm_load(0.6, 0.4)),                                 # exact pulse, slip
    (0.45, R.pwm_load(0.6, 0.8, "series")),                      # clipped 50-harmonic series
    (0.45, R.pwm_load(0.6, 0.8, "series_raw")),                  # raw series (dips < 0)
    (0.5, loads.FourierLoad([0.6, 0.2, 0.1, 0.3, -0.4], kappa=2)),   # paper Fig. 2, kappa = 2
])
def test_energy_balance(omega, load):
    res = R.solve_periodic(omega, load)
    assert res.status == 0, res.message
    assert res.residual <= 1e-11
    assert abs(res.energy_residual) <= 1e-8 * max(1.0, res.w_forcing)
    assert res.e_friction > 0 and res.e_viscous > 0


def test_fixed_point_and_trajectory_consistency():
    load = R.pwm_load(0.6, 0.8)
    res = R.solve_periodic(0.45, load)
    x1 = R.period_map(res.state0, 0.45, load)
    np.testing.assert_allclose(x1, res.state0, rtol=0, atol=2e-14)  # measured 1.9e-15
    th0, dth0 = res.trajectory(np.array([0.0, res.period]))
    np.testing.assert_allclose(th0, res.state0[0], atol=1e-12)
    np.testing.assert_allclose(dth0, res.state0[1], atol=1e-12)
    # stick segments really have theta' = 0 and respect the friction limit
    for t0, t1, kind, payload in res.trajectory.segments:
        if kind == "stick":
            tt = np.linspace(t0, t1, 50)
            g = np.sin(0.45 * tt) - payload
            f = load.at_time(tt, 0.45)          # r_mu = 1
            assert np.all(np.abs(g) <= f + 1e-9)
    assert 0.0 < res.stick_fraction < 1.0 and res.n_stick_intervals >= 1


def test_harmonics_reconstruct_theta():
    res = R.solve_periodic(0.45, R.pwm_load(0.6, 0.8), n_harmonics=60, n_grid=256)
    a = res.harmonics
    w = 0.45 * np.arange(1, 61)
    rec = a[0] + np.sin(np.outer(res.grid_tau, w)) @ a[1::2] + np.cos(np.outer(res.grid_tau, w)) @ a[2::2]
    assert np.max(np.abs(rec - res.grid_theta)) < 1e-4
    # Parseval: rms_ac^2 = sum (a_s^2 + a_c^2)/2 (up to truncation)
    assert res.theta_rms_ac**2 == pytest.approx(0.5 * np.sum(a[1:] ** 2), rel=3e-9)  # measured 7e-10
    assert res.theta_mean == a[0]
    assert res.theta_rms**2 == pytest.approx(res.theta_rms_ac**2 + a[0] ** 2, rel=1e-12)


def test_subharmonic_period_gives_same_orbit():
    load = R.pwm_load(0.6, 0.8)
    r1 = R.solve_periodic(0.45, load)
    r2 = R.solve_periodic(0.45, load, nu=2, n_harmonics=4)
    assert r2.period == pytest.approx(2 * r1.period)
    assert r2.theta_rms == pytest.approx(r1.theta_rms, abs=3e-14)  # measured 2.8e-15
    assert r2.e_friction == pytest.approx(2 * r1.e_friction, abs=3e-13)  # measured 3.4e-14
    # the nu=2 harmonics of the 1-periodic orbit live at even indices only
    np.testing.assert_allclose(r2.harmonics[1:3], 0.0, rtol=0, atol=1e-13)  # measured 1.3e-14
    np.testing.assert_allclose(r2.harmonics[3:5], r1.harmonics[1:3], rtol=0, atol=5e-14)  # measured 4.8e-15


def test_slip_from_rest_that_ends_within_first_step():
    """Regression: a reversal whose slip ends before the first solver step used
    to be reported as an event at its own start time (endless event loop)."""
    res = R.solve_periodic(0.66, R.pwm_load(0.4, 0.4))
    assert res.status == 0, res.message
    assert abs(res.energy_residual) < 2e-11  # measured 1.5e-12


def test_full_stick_is_flagged():
    res = R.solve_periodic(0.5, 1.5)              # F = 1.5 > Tp = 1: never slips
    assert res.status == 1 and "full stick" in res.message
    assert res.stick_fraction == pytest.approx(1.0)
    assert np.all(res.grid_dtheta == 0.0)
    assert res.theta_rms_ac == pytest.approx(0.0, abs=1e-14)
    assert np.all(np.abs(np.sin(0.5 * res.grid_tau) - res.state0[0]) <= 1.5)
    assert res.e_friction == 0.0 and res.w_forcing == pytest.approx(0.0, abs=1e-14)


def test_sweep_warm_start_matches_cold():
    load = R.pwm_load(0.6, 0.8)
    oms = np.array([0.40, 0.42, 0.44])
    warm = R.sweep(oms, load)
    for om, w in zip(oms, warm):
        cold = R.solve_periodic(om, load)
        assert w.theta_rms == pytest.approx(cold.theta_rms, abs=3e-15)  # measured 2.2e-16
    # a load factory, e.g. for a fixed *time* delay
    fac = R.sweep(oms[:1], lambda om: loads.RectangularPulse.from_delay(0.6, 0.8, 1.0, om))
    assert fac[0].status == 0


def test_paper_anchor_values():
    """Regression anchors used by the calibration (load 0.6, zeta 0.07)."""
    r1 = R.solve_periodic(0.53, 0.6)
    assert r1.theta_rms == pytest.approx(0.591 / 0.65, abs=2e-3)      # paper: 0.591 is 35 % below
    ratio = R.solve_periodic(0.45, 0.6).theta_rms / R.solve_periodic(0.45, R.pwm_load(0.6, 0.8)).theta_rms
    assert ratio == pytest.approx(1.5, abs=0.02)                        # paper: 1.5


# ---------------------------------------------------------------------------
# (d) stick-slip against a tanh-regularised brute-force integration
# ---------------------------------------------------------------------------
def _regularised_rms(omega, friction, eps, n_periods, zeta=0.07, edges=()):
    """rms over the last period of theta''+2 zeta theta'+theta+F(t) tanh(theta'/eps)=sin."""
    T = TWO_PI / omega

    def rhs(t, y, F):
        return [y[1], math.sin(omega * t) - 2 * zeta * y[1] - y[0] - F * math.tanh(y[1] / eps)]

    def jac(t, y, F):
        th = math.tanh(y[1] / eps)
        return [[0.0, 1.0], [-1.0, -2 * zeta - F / eps * (1 - th * th)]]

    # break the integration at load discontinuities
    cuts = sorted({0.0, n_periods * T} | {k * T + e for k in range(n_periods) for e in edges})
    y = [0.0, 0.0]
    sols = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        F = friction(0.5 * (a + b))
        s = solve_ivp(rhs, (a, b), y, method="LSODA", rtol=1e-10, atol=1e-12, jac=jac,
                      args=(F,), dense_output=True)
        sols.append((a, b, s.sol))
        y = s.y[:, -1]
    x, w = np.polynomial.legendre.leggauss(40)
    grid = np.linspace((n_periods - 1) * T, n_periods * T, 241)
    grid = np.unique(np.concatenate([grid, [c for c in cuts if c >= grid[0]]]))
    total = 0.0
    for a, b in zip(grid[:-1], grid[1:]):
        nodes = 0.5 * (a + b) + 0.5 * (b - a) * x
        sol = next(s for (p, q, s) in sols if p <= 0.5 * (a + b) <= q)
        total += 0.5 * (b - a) * (w @ sol(nodes)[0] ** 2)
    return math.sqrt(total / T)


def test_stick_slip_vs_tanh_regularisation_constant_load():
    res = R.solve_periodic(0.3, 0.6)
    assert res.stick_fraction > 0.3                    # genuinely stick-slip
    errs = []
    for eps in (1e-4, 1e-5):
        errs.append(abs(_regularised_rms(0.3, lambda t: 0.6, eps, 8) - res.theta_rms))
        assert errs[-1] < 3 * eps
    assert errs[1] < errs[0] / 4                       # converges at ~O(eps)


@pytest.mark.slow
def test_stick_slip_vs_tanh_regularisation_pulse():
    load = R.pwm_load(0.6, 0.8)
    res = R.solve_periodic(0.45, load)
    T = TWO_PI / 0.45
    edges = tuple(load.edge_times(0.45))
    fr = lambda t: float(load.at_time(t, 0.45))      # Q = 0.6 already, r_mu = 1
    errs = [abs(_regularised_rms(0.45, fr, eps, 25, edges=edges) - res.theta_rms)
            for eps in (1e-4, 1e-5)]
    assert errs[1] < 1e-5, (errs, T)
    assert errs[1] < errs[0] / 4


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("args,kwargs,match", [
    ((0.0, 0.6), {}, "omega"),
    ((-1.0, 0.6), {}, "omega"),
    ((0.5, -0.6), {}, "normal_load"),
    ((0.5, 0.6), dict(zeta=-0.1), "zeta"),
    ((0.5, 0.6), dict(nu=0), "nu"),
    ((0.5, 0.6), dict(state0=[1.0]), "state0"),
    ((0.5, loads.FourierLoad([0.6, 0.1, 0.0], kappa=2)), dict(nu=3), "nu"),
    ((0.5, 0.6), dict(n_harmonics=-1), "n_harmonics"),
    ((float("nan"), 0.6), {}, "omega"),
])
def test_validation(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        R.solve_periodic(*args, **kwargs)


def test_validation_load_kinds():
    with pytest.raises(TypeError, match="normal_load"):
        R.solve_periodic(0.5, "0.6")
    with pytest.raises(ValueError, match="kind"):
        R.pwm_load(0.6, 0.8, "square")
    with pytest.raises(ValueError, match="level"):
        R.pwm_load(-0.6, 0.8)
