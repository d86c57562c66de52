"""Codimension-2 points on bifurcation curves (issue 21): fold–Hopf on a Hopf curve of an
equilibrium, fold–flip on a period-doubling curve of a forced orbit.

References independent of harmonic balance: the characteristic polynomial of the linearisation
written out by hand (fold–Hopf, in closed form), and time-domain shooting with the variational
equations of both blocks (fold–flip: a multiplier +1 and a multiplier −1 of one orbit).
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

import hbcore

# ---------------------------------------------------------------- fold–Hopf
KAPPA = 0.5


def coupled(lam, mu=0.0):
    """x'' − (λ − x²) x' + x + κ y = 0,  y'' + y' + κ x + y² − μ = 0.

    Equilibria: x* = −κ y*, y*² − κ² y* = μ; ``K_t = [[1, κ], [κ, 2y*]]``, ``C_t = diag(x*² − λ, 1)``.
    A real eigenvalue is zero where det K_t = 0 (y* = κ²/2: the fold of the equilibria, μ = −κ⁴/4);
    there the characteristic polynomial det(s²I + sC_t + K_t) is s·(s³ + a s² + b s + c) with
    a = 1 + c₁, b = κ² + c₁ + 1, c = c₁κ² + 1 (c₁ = x*² − λ), which has the pair ±iω iff ab = c:
    c₁ = −1 + √(1 − κ²), ω² = b.  Hence the fold–Hopf point λ = κ⁶/4 + 1 − √(1 − κ²),
    μ = −κ⁴/4, ω = √(κ² + √(1 − κ²)), q* = (−κ³/2, κ²/2).
    """
    return hbcore.System(mass=np.eye(2), damping=np.diag([-lam, 1.0]), stiffness=np.array([[1.0, KAPPA], [KAPPA, 0.0]]),
                         nonlinearities=[hbcore.Nonlinearity("x**2*v", direction=[1.0, 0.0]),
                                         hbcore.Nonlinearity("x**2 - mu", params={"mu": mu}, direction=[0.0, 1.0])])


def test_a_hopf_curve_crosses_the_fold_of_the_equilibria_at_the_closed_form_fold_hopf_point():
    (hopf,) = hbcore.find_hopf(coupled(0.3), (-0.01, 0.3), "mu", q0=[-0.2, 0.4])
    curve = hbcore.bifurcation_curve(coupled, hopf, (0.0, 0.5), lam0=0.3, parameter="mu")
    assert curve.success and curve.kind == "hopf"
    (zh,) = curve.points("fold_hopf")
    lam_c = KAPPA**6 / 4 + 1 - np.sqrt(1 - KAPPA**2)
    omega_c = np.sqrt(KAPPA**2 + np.sqrt(1 - KAPPA**2))
    mu = float(zh.raw.x[2])  # z = (q*, μ, ω)
    assert zh.located
    assert abs(zh.value - lam_c) < 5e-14 and abs(zh.omega - omega_c) < 2e-13  # measured 8.4e-15, 4.0e-14
    assert abs(mu + KAPPA**4 / 4) < 1e-13  # measured 1.6e-14
    np.testing.assert_allclose(zh.coefficients[:, 0], [-KAPPA**3 / 2, KAPPA**2 / 2], rtol=0, atol=3e-14)  # 3.9e-15
    # the linearisation there, written out and given to numpy: a zero eigenvalue beside ±iω
    x, y = zh.coefficients[:, 0]
    A = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-np.array([[1.0, KAPPA], [KAPPA, 2 * y]]), -np.diag([x * x - zh.value, 1.0])]])
    eig = np.linalg.eigvals(A)
    assert np.min(np.abs(eig)) < 5e-14 and np.min(np.abs(eig - 1j * zh.omega)) < 2e-13  # measured 8.1e-15, 3.9e-14
    # the curve passes through it (no turn in λ there): the equilibria on both sides of the fold
    ys = curve.coefficients[:, 1, 0]
    i = zh.index
    assert (ys[i] - KAPPA**2 / 2) * (ys[i + 1] - KAPPA**2 / 2) < 0
    assert all(abs(t.value - zh.value) > 0.01 for t in curve.points("turning_point"))
    assert not curve.points("bogdanov_takens")


# ---------------------------------------------------------------- fold–flip
K2, G3, KY, CY = 0.05, 0.3, 0.49, 0.02


def pair(F):
    """Two oscillators and the laws k(x + y)² on (1, 1) and k(x − y)² on (1, −1): the forces
    F_x = 2k(x² + y²), F_y = 4k x y, and a cubic 0.3x³ on x.  y = 0 is invariant, and on it y's variational equation
    δ'' + 0.02δ' + (0.49 + 4k x(t))δ = 0 is a Mathieu equation driven by the forced orbit x(t)
    at Ω (its first tongue near Ω = 2·0.7: a multiplier −1, period doubling); the forced
    quadratic–cubic Duffing x'' + 0.1x' + x + 2k x² + 0.3x³ = F cos Ωt has its folds
    (a multiplier +1).  Where the period-doubling curve meets a fold the orbit has both."""
    return hbcore.System(mass=np.eye(2), damping=np.diag([0.1, CY]), stiffness=np.diag([1.0, KY]),
                         forcing={"cos": {1: np.array([F, 0.0])}},
                         nonlinearities=[hbcore.Nonlinearity(f"{K2}*x**2", direction=[1.0, 1.0]),
                                         hbcore.Nonlinearity(f"{K2}*x**2", direction=[1.0, -1.0]),
                                         hbcore.Nonlinearity(f"{G3}*x**3", direction=[1.0, 0.0])])


def _fold_flip_equations(u):
    """x periodic, det(Φ_x − I) = 0 (fold) and det(Φ_y + I) = 0 (flip) over (x0, v0, Ω, F)."""
    x0, v0, om, F = u

    def rhs(t, s):
        x, v = s[0], s[1]
        Ax = np.array([[0.0, 1.0], [-1.0 - 4 * K2 * x - 3 * G3 * x * x, -0.1]])
        Ay = np.array([[0.0, 1.0], [-KY - 4 * K2 * x, -CY]])
        return np.concatenate([[v, -0.1 * v - x - 2 * K2 * x * x - G3 * x**3 + F * np.cos(om * t)],
                               (Ax @ s[2:6].reshape(2, 2)).ravel(), (Ay @ s[6:].reshape(2, 2)).ravel()])

    s = solve_ivp(rhs, (0.0, 2 * np.pi / om), np.concatenate([[x0, v0], np.eye(2).ravel(), np.eye(2).ravel()]),
                  method="DOP853", rtol=1e-12, atol=1e-13)
    e = s.y[:, -1]
    return [e[0] - x0, e[1] - v0, np.linalg.det(e[2:6].reshape(2, 2) - np.eye(2)),
            np.linalg.det(e[6:].reshape(2, 2) + np.eye(2))]


def test_a_period_doubling_curve_meets_the_fold_curve_at_the_shooting_fold_flip_points():
    basis = hbcore.FourierBasis(7)
    br = hbcore.continue_response(pair(0.3), (1.0, 1.6), basis, stability="hill")
    start = br.points("period_doubling")[1]  # on the middle branch, next to the lower fold
    curve = hbcore.bifurcation_curve((pair(0.3), "forcing_scale"), start, (0.5, 1.3))
    assert curve.success and curve.kind == "period_doubling"
    assert np.max(np.abs(curve.coefficients[:, 1])) == 0.0  # on y = 0 all along
    flips = curve.points("fold_flip")
    assert len(flips) == 2 and all(p.located for p in flips)
    for p in flips:
        sol = hbcore.Solution(omega=p.omega, coefficients=p.coefficients, basis=basis, success=True,
                              status="CONVERGED", message="")
        guess = [float(np.ravel(sol.displacement(np.array([0.0])))[0]), float(np.ravel(sol.velocity(np.array([0.0])))[0]),
                 p.omega, 0.3 * p.value]
        u, info, ier, msg = fsolve(_fold_flip_equations, guess, xtol=1e-13, full_output=True)
        assert ier == 1, msg
        # measured: F 7.5e-13 / 1.4e-12, Ω 2.2e-13 / 4.2e-14 (Nh = 7; Nh = 9: 3.4e-13 / 1.4e-12 in F)
        assert abs(u[3] - 0.3 * p.value) < 1e-11 and abs(u[2] - p.omega) < 2e-12, (u[3] - 0.3 * p.value, u[2] - p.omega)
    # HB's own view at each point: Hill's multipliers of the orbit include +1 and −1
    for p in flips:
        mult = np.asarray(hbcore.floquet(hbcore.HBProblem(pair(0.3 * p.value), basis), p.coefficients, p.omega).multipliers)
        # measured |μ − 1| 5.3e-15 / 7.8e-16, |μ + 1| 8.0e-14 / 1.1e-12
        assert np.min(np.abs(mult - 1.0)) < 5e-14 and np.min(np.abs(mult + 1.0)) < 1e-11

