"""Tests for the normal-load models (no hbcore import)."""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from hbcore_coulomb_pwm import loads


TWO_PI = 2 * math.pi


def test_fourier_layout_sine_before_cosine():
    phi = np.linspace(0, TWO_PI, 7)
    np.testing.assert_allclose(loads.evaluate_fourier([0.5, 1.0, 0.0], phi), 0.5 + np.sin(phi))
    np.testing.assert_allclose(loads.evaluate_fourier([0.0, 0.0, 1.0], phi), np.cos(phi))
    np.testing.assert_allclose(loads.evaluate_fourier([0, 0, 0, 2.0, 0], phi), 2 * np.sin(2 * phi),
                               atol=1e-15)
    assert loads.evaluate_fourier([0.3, 0.1, 0.2], np.zeros((2, 3))).shape == (2, 3)


def test_fourier_load_kappa_and_clip():
    d = [0.2, 0.2, 0.1, 0.3, -0.4]          # paper's Fig. 2 harmonics, lower mean
    raw = loads.FourierLoad(d, kappa=2, clip=False)
    clipped = loads.FourierLoad(d, kappa=2)
    tau = np.linspace(0, 30, 301)
    np.testing.assert_allclose(raw.at_time(tau, 0.5), loads.evaluate_fourier(d, 0.25 * tau))
    np.testing.assert_allclose(clipped.at_time(tau, 0.5), np.maximum(raw.at_time(tau, 0.5), 0))
    assert np.min(raw.raw(np.linspace(0, TWO_PI, 1000))) < 0      # this load dips below 0


@pytest.mark.parametrize("alpha,beta", [(0.8, 0.0), (0.4, 1.3), (0.3, 5.5), (0.97, 3.0)])
def test_eq10_signs_match_numerical_projection(alpha, beta):
    """Eq. (10) is the projection of a pulse ON on [beta, beta + 2 pi alpha)."""
    pulse = loads.RectangularPulse(1.7, alpha, beta)
    d = loads.pwm_coefficients(1.7, alpha, beta, n_harmonics=6)
    edges = list(pulse.edge_phases())
    assert d[0] == pytest.approx(1.7 * alpha, abs=1e-15)
    for n in range(1, 7):
        p = quad(lambda x: pulse.value(x) * math.sin(n * x), 0, TWO_PI, points=edges,
                 epsabs=1e-13, limit=200)[0] / math.pi
        q = quad(lambda x: pulse.value(x) * math.cos(n * x), 0, TWO_PI, points=edges,
                 epsabs=1e-13, limit=200)[0] / math.pi
        assert d[2 * n - 1] == pytest.approx(p, abs=1e-14)  # measured 8.7e-16
        assert d[2 * n] == pytest.approx(q, abs=1e-14)  # measured 1.1e-15


def test_pulse_on_interval_is_half_open_and_wraps():
    p = loads.RectangularPulse.from_delay(2.0, 0.25, tau_g=3.0, omega=0.5)  # beta = 1.5
    beta = 1.5
    assert p.delay_phase == pytest.approx(beta)
    assert p.value(beta) == 2.0
    assert p.value(beta + TWO_PI * 0.25 - 1e-12) == 2.0
    assert p.value(beta + TWO_PI * 0.25) == 0.0
    assert p.value(beta - 1e-12) == 0.0
    assert p.value(beta + TWO_PI) == 2.0                   # periodic
    np.testing.assert_allclose(p.edge_times(0.5), np.array([beta, beta + TWO_PI * 0.25]) / 0.5)
    wrap = loads.RectangularPulse(1.0, 0.5, 5.0)
    np.testing.assert_allclose(wrap.edge_phases(), [5.0 + math.pi - TWO_PI, 5.0])
    assert wrap.value(0.0) == 1.0 and wrap.value(3.0) == 0.0


def test_no_edges_for_constant_pulses():
    assert loads.RectangularPulse(1.0, 1.0).edge_phases().size == 0
    assert loads.RectangularPulse(1.0, 0.0).edge_phases().size == 0
    assert np.all(loads.RectangularPulse(1.0, 1.0).value(np.linspace(0, 10, 50)) == 1.0)
    assert np.all(loads.RectangularPulse(1.0, 0.0).value(np.linspace(0, 10, 50)) == 0.0)


def test_cell_average_exact_and_conservative():
    p = loads.RectangularPulse(1.5, 0.37, 4.9)    # wraps through phi = 0
    k = 64
    h = TWO_PI / k
    phi = np.arange(k) * h
    avg = p.cell_average(phi, h)
    assert np.all(avg >= 0) and np.all(avg <= 1.5 + 1e-15)
    # the cells tile the period: total integral is exact
    assert np.sum(avg) * h == pytest.approx(1.5 * 0.37 * TWO_PI, rel=1e-13)
    # compare with a brute-force fine average
    fine = np.linspace(-h / 2, h / 2, 20001)[:-1] + h / 40000
    brute = np.array([p.value(c + fine).mean() for c in phi])
    np.testing.assert_allclose(avg, brute, rtol=0, atol=1.5e-4)  # measured 1.5e-5
    # cells fully on / off give exactly Q / 0 (no Gibbs)
    assert set(np.round(avg, 12)) >= {0.0, 1.5}


def test_series_converges_to_pulse_away_from_edges():
    p = loads.RectangularPulse(1.0, 0.8)
    phi = np.linspace(0.3, TWO_PI * 0.8 - 0.3, 200)
    err50 = np.max(np.abs(loads.evaluate_fourier(p.coefficients(50), phi) - 1.0))
    err400 = np.max(np.abs(loads.evaluate_fourier(p.coefficients(400), phi) - 1.0))
    assert err400 < err50 < 0.05


def test_fig3_gibbs_numbers():
    g = loads.gibbs_extremes()           # alpha = 0.8, tau_g = 0, 50 harmonics, Q = 1
    assert g.overshoot == pytest.approx(0.085355, abs=1e-6)  # the quoted value has 6 decimals; measured 9e-8
    assert g.undershoot == pytest.approx(-0.094137, abs=2e-6)
    # both extremes sit next to the falling edge at 2 pi * 0.8 or the rising one at 0
    assert min(abs(g.phase_min - TWO_PI * 0.8), abs(g.phase_min - TWO_PI)) < 0.2


@pytest.mark.parametrize("kwargs,name", [
    (dict(magnitude=1.0, duty=1.2), "duty"),
    (dict(magnitude=1.0, duty=-0.1), "duty"),
    (dict(magnitude=-1.0, duty=0.5), "magnitude"),
    (dict(magnitude=float("nan"), duty=0.5), "magnitude"),
    (dict(magnitude=1.0, duty=float("inf")), "duty"),
    (dict(magnitude=1.0, duty=0.5, delay_phase=7.0), "delay_phase"),
    (dict(magnitude=1.0, duty=0.5, n_harmonics=0), "n_harmonics"),
    (dict(magnitude=1.0, duty=0.5, n_harmonics=2.5), "n_harmonics"),
])
def test_pwm_validation(kwargs, name):
    with pytest.raises(ValueError, match=name):
        loads.pwm_coefficients(**kwargs)


def test_delay_validation_names_period():
    with pytest.raises(ValueError, match=r"tau_g .*\[0, P\)"):
        loads.RectangularPulse.from_delay(1.0, 0.5, tau_g=13.0, omega=0.5)   # P = 12.57
    with pytest.raises(ValueError, match="tau_g"):
        loads.RectangularPulse.from_delay(1.0, 0.5, tau_g=-0.1, omega=0.5)
    with pytest.raises(ValueError, match="omega"):
        loads.RectangularPulse.from_delay(1.0, 0.5, tau_g=0.0, omega=0.0)
    with pytest.raises(ValueError, match="d must"):
        loads.FourierLoad([1.0, 2.0])
    with pytest.raises(ValueError, match="kappa"):
        loads.FourierLoad([1.0], kappa=0)
    with pytest.raises(ValueError, match="h must"):
        loads.RectangularPulse(1.0, 0.5).cell_average([0.0], 0.0)
