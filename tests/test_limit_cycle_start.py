"""limit_cycle finds the cycle without being told its amplitude (issue 23).

Reference of my own, independent of hbcore: the van der Pol oscillator x'' − μ(1 − x²)x' + x = 0
integrated by DOP853 at rtol = atol = 1e-13 for 120 time units (the transient dies out), the
period from the Poincaré section x = 0, x' > 0 (event-located crossings; the last two periods
agree to < 1e-11), the rms by 8-point Gauss-Legendre on 256 panels of the last period.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore


def vdp(mu):
    return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0,
                         nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": mu})])


def _reference(mu):
    def f(t, y):
        return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]

    def section(t, y):
        return y[0]

    section.direction = 1
    s = solve_ivp(f, (0, 120), [0.1, 0.0], method="DOP853", rtol=1e-13, atol=1e-13, events=section,
                  dense_output=True)
    t = s.t_events[0]
    d = np.diff(t)
    assert abs(d[-1] - d[-2]) < 1e-11  # settled on the cycle
    T = float(d[-1])
    x, w = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(t[-2], t[-1], 257)
    a, b = edges[:-1], edges[1:]
    tt = ((0.5 * (b - a))[:, None] * x + (0.5 * (a + b))[:, None]).ravel()
    ww = np.repeat(0.5 * (b - a), 8) * np.tile(w, 256) / T
    return T, float(np.sqrt(np.sum(ww * s.sol(tt)[0] ** 2)))


@pytest.mark.parametrize("mu, tol_period, tol_rms", [(1.0, 6e-13, 5e-14), (2.0, 1.3e-12, 2e-13)])
def test_van_der_pol_without_an_amplitude(mu, tol_period, tol_rms):
    """Before, the default start amplitude 1 fell onto the equilibrium for Newton.  Measured
    against the reference: μ = 1 period 6.7e-14, rms 4.9e-15; μ = 2 period 1.3e-13, rms 1.8e-14
    (HB at Nh = 40, converged from the integrated start in 1 Newton step)."""
    T, rms = _reference(mu)
    sol = hbcore.limit_cycle(vdp(mu), 0.9, hbcore.FourierBasis(40))
    assert sol.success and sol.status == "CONVERGED", sol.message
    assert "integration from the unstable equilibrium" in sol.message
    assert abs(sol.period - T) < 1e-7 and abs(sol.rms - rms) < 1e-7  # the bar
    assert abs(sol.period - T) < tol_period and abs(sol.rms - rms) < tol_rms  # within 10x of the achieved


def test_a_stable_focus_without_a_cycle_is_the_equilibrium():
    """x'' + (0.5 + x²)x' + x = 0 dissipates at every amplitude: no cycle exists, the equilibrium
    is a stable focus; every automatic start falls onto it and the answer says so."""
    s = hbcore.System(mass=1.0, damping=0.5, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**2*v")])
    sol = hbcore.limit_cycle(s, 0.9, hbcore.FourierBasis(40))
    assert sol.status == "EQUILIBRIUM" and not sol.success
    assert "every start fell onto the equilibrium" in sol.message
    assert np.isnan(sol.rms) and np.isnan(sol.period)


def test_an_unstable_cycle_around_a_stable_focus_is_found_by_the_ladder():
    """x'' + (0.2 − x² + 0.1x⁴)x' + x = 0: the equilibrium is a stable focus (integration cannot
    leave it) and averaging gives cycles at amplitudes r with 0.2 − r²/4 + 0.1·r⁴/8 = 0:
    r = 0.9796 (unstable) and 4.065 (stable).  The amplitude ladder finds one of them (measured:
    the first rung, amplitude 1, converges to the unstable cycle, first harmonic 0.914)."""
    law = hbcore.Nonlinearity("(-x**2 + 0.1*x**4)*v")
    s = hbcore.System(mass=1.0, damping=0.2, stiffness=1.0, nonlinearities=[law])
    sol = hbcore.limit_cycle(s, 1.0, hbcore.FourierBasis(30))
    assert sol.success, sol.message
    amp = sol.amplitudes[1]
    roots = np.sqrt(np.roots([0.1 / 8, -0.25, 0.2]).real)
    assert min(abs(amp - r) / r for r in roots) < 0.1  # averaging is first order in the damping
