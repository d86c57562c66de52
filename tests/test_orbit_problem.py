"""The OrbitProblem contract, checked on every discretisation: harmonic balance, condensed HB,
the torus and shooting on the event-driven flow.

Each check compares with something computed independently: ``dlam`` with a central difference of
``residual``, ``states`` with the orbit's own time series (the Solution's Fourier series, the
torus solution's series, a fresh integration of the flow) and ``q'`` with a central difference
of ``q`` in time.
"""

import numpy as np
import pytest

import hbcore
from hbcore.orbit.shooting import PeriodFlow, ShootingProblem
from hbcore.orbit.hybrid import HybridSystem
import hbcore.orbit.torus


def duffing(omega_forcing=0.3):
    return hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: omega_forcing}},
                         nonlinearities=[hbcore.Nonlinearity("0.2*x**3")])


def _hb(omega=1.2):
    sol = hbcore.solve(duffing(), omega, hbcore.FourierBasis(7))
    assert sol.success
    return sol.problem, sol.coefficients.ravel(), omega, sol


def _central(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_every_discretisation_is_an_orbit_problem():
    sys2 = hbcore.models.duffing_chain(n_dof=3, cubic_springs=[2])
    problems = [hbcore.HBProblem(duffing(), hbcore.FourierBasis(3)),
                hbcore.CondensedProblem(sys2, hbcore.FourierBasis(3)),
                hbcore.orbit.torus.QuasiPeriodicProblem(duffing(), hbcore.TorusBasis((2, 2))),
                ShootingProblem(PeriodFlow(HybridSystem(duffing(), 1.2)))]
    for p in problems:
        assert isinstance(p, hbcore.OrbitProblem) and p.at(1.0) is p
    assert hbcore.orbit.OrbitProblem is hbcore.OrbitProblem


def test_hb_dlam_is_the_frequency_derivative_and_states_are_the_series():
    p, a, omega, sol = _hb()
    fd = _central(lambda w: p.residual(a, w), omega, 1e-6)
    np.testing.assert_allclose(p.dlam(a, omega), fd, atol=2e-9)  # measured 2.1e-10
    assert p.frequencies(a, omega) == (omega,) and p.period(a, omega) == pytest.approx(2 * np.pi / omega)
    tau = np.linspace(0.0, 2 * np.pi / omega, 17)
    q, dq = p.states(a, omega, tau)
    np.testing.assert_allclose(q, sol.displacement(tau).reshape(q.shape), atol=1e-14)
    h = 1e-5
    dq_fd = (p.states(a, omega, tau + h)[0] - p.states(a, omega, tau - h)[0]) / (2 * h)
    np.testing.assert_allclose(dq, dq_fd, atol=5e-10)  # measured 5.2e-11


def test_condensed_states_are_those_of_the_full_problem():
    chain = hbcore.models.duffing_chain(n_dof=4, cubic_springs=[3])
    b = hbcore.FourierBasis(5)
    omega = 0.9
    full = hbcore.solve(chain, omega, b)
    cp = hbcore.CondensedProblem(chain, b)
    y = cp.reduce(full.coefficients)
    assert np.max(np.abs(cp.residual(y, omega))) < 1e-12  # the same orbit, condensed: measured 2e-17
    tau = np.linspace(0.0, 2 * np.pi / omega, 9)
    q, dq = cp.states(y, omega, tau)
    q_full, dq_full = full.problem.states(full.coefficients.ravel(), omega, tau)
    assert q.shape == (4, 9)
    np.testing.assert_allclose(q, q_full, atol=1e-15)  # measured 6e-17
    np.testing.assert_allclose(dq, dq_full, atol=1e-15)  # measured 6e-17


def test_torus_dlam_and_states():
    w = (1.0, np.sqrt(2.0))
    ts = hbcore.solve_quasiperiodic(duffing(), w, hbcore.TorusBasis((4, 4)))
    assert ts.success
    p = hbcore.orbit.torus.QuasiPeriodicProblem(duffing(), ts.basis)
    a = ts.coefficients.ravel()
    fd = _central(lambda w1: p.residual(a, (w1, w[1])), w[0], 1e-6)
    np.testing.assert_allclose(p.dlam(a, w), fd, atol=4e-10)  # measured 3.7e-11
    assert p.frequencies(a, w) == w and p.period(a, w) == np.inf
    tau = np.linspace(0.0, 7.0, 11)
    q, dq = p.states(a, w, tau)
    np.testing.assert_allclose(q, ts.displacement(tau).reshape(q.shape), atol=1e-13)
    np.testing.assert_allclose(dq, ts.velocity(tau).reshape(dq.shape), atol=1e-13)


def test_shooting_states_are_the_integrated_period():
    p_hb, a, omega, sol = _hb()
    prob = ShootingProblem(PeriodFlow(HybridSystem(duffing(), omega)))
    y0 = np.concatenate([sol.displacement(np.array([0.0])).ravel(), sol.velocity(np.array([0.0])).ravel()])
    res = hbcore.newton(lambda y: prob.residual(y, None), y0, jac=lambda y: prob.jacobian(y, None))
    assert res.success
    assert prob.period(res.x, None) == pytest.approx(2 * np.pi / omega)
    tau = np.linspace(0.0, 2 * np.pi / omega, 13)
    q, dq = prob.states(res.x, None, tau)
    np.testing.assert_allclose([q[0, 0], dq[0, 0]], res.x, atol=1e-12)
    np.testing.assert_allclose([q[0, -1], dq[0, -1]], res.x, atol=3e-10)  # periodic: measured 3.3e-11
    # HB with 7 harmonics of a weak cubic: the same orbit to its truncation error
    q_hb, dq_hb = p_hb.states(a, omega, tau)
    np.testing.assert_allclose(q, q_hb, atol=2e-9)  # measured 1.6e-10
    J = prob.jacobian(res.x, None)
    cols = [(prob.residual(res.x + 1e-6 * e, None) - prob.residual(res.x - 1e-6 * e, None)) / 2e-6 for e in np.eye(2)]
    np.testing.assert_allclose(J, np.column_stack(cols), atol=6e-9)  # measured 5.9e-10


def test_hill_refuses_an_orbit_that_is_not_harmonic_and_monodromy_takes_its_states():
    """Stability methods take an OrbitProblem: Hill needs the harmonic one (a clear TypeError
    otherwise); the monodromy method needs only ``states``, so it matches Hill on HB."""
    p, a, omega, _ = _hb()
    shooting = ShootingProblem(PeriodFlow(HybridSystem(duffing(), omega)))
    with pytest.raises(TypeError, match="harmonic-balance problem.*ShootingProblem"):
        hbcore.Hill().multipliers(shooting, np.zeros(2), omega)
    hill = np.sort_complex(hbcore.Hill().multipliers(p, a, omega))
    mono = np.sort_complex(hbcore.Monodromy().multipliers(p, a, omega))
    np.testing.assert_allclose(hill, mono, atol=6e-11)  # measured 6.1e-12
