"""The EPMC shooting problem of the orbit layer (`hbcore.orbit.mode_shooting`) on a Jenkins oscillator.

No harmonic balance: the Jacobian against finite differences, and Newton from a rough seed
against an independent event-driven EPMC shooting (`_epmc_reference.JenkinsChain`: solve_ivp
with the slider's events, fsolve, the orbit started at the slider's reversal).
"""

import sys
from pathlib import Path

import numpy as np

import hbcore
from hbcore.orbit.mode_shooting import ModeShooting, mode_shooting_problem
from hbcore_contact.jenkins import Jenkins

sys.path.insert(0, str(Path(__file__).parent))
from _epmc_reference import JenkinsChain  # noqa: E402

M1, C1, K1, KT1, FS1 = 1.0, 0.01, 1.0, 1.0, 0.2


def one_dof():
    return hbcore.System(mass=[[M1]], damping=[[C1]], stiffness=[[K1]], nonlinearities=[Jenkins(KT1, FS1)])


def test_mode_shooting_jacobian_against_finite_differences():
    # analytic: Φ(T) − I with saltations, F·dT/dω; forward difference in c = 2ξω for ∂y/∂c
    sh = ModeShooting(one_dof())
    X, om = 0.3, 1.35
    ystar = np.array([0.0, om * X, -X + FS1 / KT1])
    prob = mode_shooting_problem(sh, ystar, np.array([1.0, 0.0]), X)
    x0 = np.concatenate([ystar, [om, 0.02]])
    J = prob.jacobian(x0, None)
    fd = np.empty_like(J)
    for j in range(x0.size):
        h = 1e-6 * max(1.0, abs(x0[j]))
        e = np.zeros_like(x0)
        e[j] = h
        fd[:, j] = (prob.residual(x0 + e, None) - prob.residual(x0 - e, None)) / (2 * h)
    d = sh.dim
    # measured: state columns 2.9e-8 (the central difference's own error), the ω and ξ columns
    # 3.1e-5 (the forward difference in c)
    assert np.max(np.abs(J[:, :d] - fd[:, :d])) < 2e-7
    assert np.max(np.abs(J[:, d:] - fd[:, d:])) < 3e-4


def test_mode_shooting_from_a_rough_seed_converges_to_the_reference():
    # the orbit layer alone (no harmonic balance): seed a sinusoid of the stuck frequency
    sh = ModeShooting(one_dof())
    X, om = 0.3, 1.35
    ystar = np.array([0.0, om * X, -X + FS1 / KT1])
    prob = mode_shooting_problem(sh, ystar, np.array([1.0, 0.0]), X)
    res = hbcore.newton(lambda x: prob.residual(x, None), np.concatenate([ystar, [om, 0.02]]),
                        jac=lambda x: prob.jacobian(x, None), options=hbcore.Newton(ftol=1e-12, max_iter=30))
    assert res.success
    omega, xi = float(res.x[3]), float(res.x[4])
    guess = [X, omega, xi]
    w_ref, x_ref, _ = JenkinsChain([[M1]], [[C1]], [[K1]], KT1, FS1).mode(X, guess)
    assert abs(omega - w_ref) < 9e-11  # measured 8.8e-12
    assert abs(xi - x_ref) < 1.5e-11  # measured 1.5e-12
