"""Bifurcation curves (issue 21): a special point followed in a second parameter.

References are independent of harmonic balance: time-domain shooting with the variational
equations (solve_ivp, DOP853 at rtol 1e-12; a fold is a Floquet multiplier +1 of the monodromy
matrix), and dense sweeps (continue_response) locating the folds at the same λ values.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

import hbcore
from hbcore.analysis import BifurcationCurve

C, K3 = 0.1, 0.3
BASIS = hbcore.FourierBasis(9)


def duffing(F):
    """x'' + 0.1 x' + x + 0.3 x³ = F cos Ωt, the forcing amplitude F being λ."""
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: F}},
                         nonlinearities=[hbcore.Nonlinearity(f"{K3}*x**3")])


@pytest.fixture(scope="module")
def fold_curve():
    br = hbcore.continue_response(duffing(0.5), (0.5, 3.0), BASIS)
    assert len(br.folds) == 2
    return br, hbcore.bifurcation_curve(duffing, br.folds[0], (0.05, 1.0), lam0=0.5)


# ---------------------------------------------------------------- the shooting reference
def _flow(y0, omega, F):
    """State and monodromy after one forcing period, from the variational equations."""
    def rhs(t, s):
        x, v = s[0], s[1]
        A = np.array([[0.0, 1.0], [-1.0 - 3 * K3 * x * x, -C]])
        return np.concatenate([[v, -C * v - x - K3 * x**3 + F * np.cos(omega * t)], (A @ s[2:].reshape(2, 2)).ravel()])

    s = solve_ivp(rhs, (0.0, 2 * np.pi / omega), np.concatenate([y0, np.eye(2).ravel()]), method="DOP853",
                  rtol=1e-12, atol=1e-13)
    return s.y[:2, -1], s.y[2:, -1].reshape(2, 2)


def _fold_equations(y0, omega, F):
    """Periodicity and det(Φ − I) = 0: a periodic orbit with a multiplier +1."""
    yT, phi = _flow(y0, omega, F)
    return np.concatenate([yT - y0, [np.linalg.det(phi - np.eye(2))]])


def _solve(equations, guess):
    u, _, ier, msg = fsolve(equations, guess, xtol=1e-13, full_output=True)
    assert ier == 1, msg
    return u


def _state0(solution):
    return [float(np.ravel(solution.displacement(np.array([0.0])))[0]),
            float(np.ravel(solution.velocity(np.array([0.0])))[0])]


def test_fold_curve_of_duffing_in_the_forcing_amplitude_matches_shooting(fold_curve):
    """Each point is a fold of the exact orbit (multiplier +1 of the monodromy), to 1e-12 in Ω."""
    _, curve = fold_curve
    assert isinstance(curve, BifurcationCurve) and curve.kind == "fold" and curve.success
    # from λ0 = 0.5 both ways: through the cusp onto the other fold, up to the end of the span both times
    assert curve.values.min() < 0.1 and np.sum(np.isclose(curve.values, 1.0, atol=1e-12)) == 2
    for i in (0, len(curve) // 3, len(curve) - 1):
        x0, v0, om = _solve(lambda u: _fold_equations(u[:2], u[2], curve.values[i]),
                            _state0(curve.solution(i)) + [curve.omega[i]])
        assert abs(om - curve.omega[i]) < 5e-12, (curve.values[i], om - curve.omega[i])  # measured ≤ 9.6e-13


def test_the_cusp_is_the_minimum_forcing_of_the_shooting_fold_curve(fold_curve):
    """Where the two folds merge (the end of the hysteresis): the shooting fold curve,
    parametrised by x(0), has its minimum of F there; Ω at that minimum is the cusp's Ω."""
    _, curve = fold_curve
    (cusp,) = curve.cusps
    assert cusp.located and curve.values[cusp.index] > cusp.value < curve.values[cusp.index + 1]
    seed = hbcore.Solution(omega=cusp.omega, coefficients=cusp.coefficients, basis=BASIS, success=True,
                           status="CONVERGED", message="")
    x_c, v_c = _state0(seed)
    guess = [v_c, cusp.omega, cusp.value]
    xs = x_c + 0.002 * np.arange(-2, 3)
    us = np.array([_solve(lambda u, x=x: _fold_equations(np.array([x, u[0]]), u[1], u[2]), guess) for x in xs])
    fit_F = np.polyfit(xs - x_c, us[:, 2], 4)
    roots = np.roots(np.polyder(fit_F))
    r = roots[np.isreal(roots)].real[np.argmin(np.abs(roots[np.isreal(roots)]))]
    F_c = np.polyval(fit_F, r)
    omega_c = np.polyval(np.polyfit(xs - x_c, us[:, 1], 4), r)
    assert abs(omega_c - cusp.omega) < 5e-14 and abs(F_c - cusp.value) < 5e-14  # measured 4.9e-15, 6.4e-15


def test_a_fold_curve_equals_the_folds_of_dense_sweeps_at_the_same_values(fold_curve):
    _, curve = fold_curve
    for i in (3, 10, 25):
        sweep = hbcore.continue_response(duffing(curve.values[i]), (0.5, 3.0), BASIS)
        err = min(abs(f.omega - curve.omega[i]) for f in sweep.folds)
        assert err < 1e-10, (curve.values[i], err)  # measured ≤ 1.3e-11 (the sweep's location tolerance)


def test_the_curve_reads_like_every_curve_and_plots_in_the_parameter_plane(fold_curve, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    _, curve = fold_curve
    assert curve.parameter == "family" and np.array_equal(curve.mu, curve.omega)
    assert curve.converged.all() and curve.curve_status is hbcore.Status.CONVERGED
    sol = curve.solution(5)
    assert sol.success and sol.omega == curve.omega[5] and sol.rms == pytest.approx(curve.rms[5], rel=1e-14)
    # the orbit is a solution of the system at that λ, and a fold: ∂R/∂a singular there
    p = sol.problem
    a = sol.coefficients.ravel()
    assert np.max(np.abs(p.residual(a, sol.omega))) < 1e-10 * p.residual_scale
    s = np.linalg.svd(p.jacobian(a, sol.omega, dense=True), compute_uv=False)
    assert s[-1] < 1e-9 * s[0]
    rows = curve.table()
    assert set(rows[0]) >= {"family", "omega", "rms", "status"}
    ax = curve.plot()
    (line,) = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(curve)]
    np.testing.assert_array_equal(line.get_xdata(), curve.values)
    marks = [ln for ln in ax.get_lines() if ln.get_label() == "cusp"]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == curve.cusps[0].value
    with pytest.raises(IndexError):
        curve.solution(len(curve))


def test_a_pair_family_names_the_law_parameter_and_starts_at_its_value():
    def system(k3):
        return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: 0.3}},
                             nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": k3})])

    br = hbcore.continue_response(system(0.3), (0.5, 3.0), BASIS)
    curve = hbcore.bifurcation_curve((system(0.3), "k3"), br.folds[1], (0.1, 0.5))
    assert curve.parameter == "k3" and curve.success and curve.values.min() == pytest.approx(0.1, abs=1e-12)
    # the same curve as the callable family
    same = hbcore.bifurcation_curve(system, br.folds[1], (0.1, 0.5), lam0=0.3)
    np.testing.assert_allclose(same.omega, curve.omega, rtol=0, atol=1e-9)


def test_bad_input_names_the_argument(fold_curve):
    br, _ = fold_curve
    fold = br.folds[0]
    with pytest.raises(hbcore.ArgumentError, match=r"`start` is not a solution of family\(`lam0` = 0.7\)"):
        hbcore.bifurcation_curve(duffing, fold, (0.05, 1.0), lam0=0.7)
    with pytest.raises(hbcore.ArgumentError, match="`family` does not depend on λ"):
        hbcore.bifurcation_curve(lambda F: duffing(0.5), fold, (0.05, 1.0), lam0=0.5)
    with pytest.raises(hbcore.ArgumentError, match=r"`start` must be a special point of a kind \[.*'fold'.*got 'x'"):
        hbcore.bifurcation_curve(duffing, fold, (0.05, 1.0), lam0=0.5, kind="x")
    with pytest.raises(hbcore.ArgumentError, match="`start` must be a special point.*float"):
        hbcore.bifurcation_curve(duffing, 1.3, (0.05, 1.0), lam0=0.5)

    def positive(F):
        if F <= 0:
            raise ValueError(f"F must be > 0, got {F}")
        return duffing(F)

    with pytest.raises(hbcore.ArgumentError, match=r"`span` leaves the domain of `family`: family\(0.0\) raised"):
        hbcore.bifurcation_curve(positive, fold, (0.0, 1.0), lam0=0.5)
    with pytest.raises(hbcore.ArgumentError, match=r"`lam0` = 2.0 .* must lie in `span`"):
        hbcore.bifurcation_curve(duffing, fold, (0.05, 1.0), lam0=2.0)
    with pytest.raises(hbcore.ArgumentError, match="`span` must be"):
        hbcore.bifurcation_curve(duffing, fold, (0.5, 0.5), lam0=0.5)
    # a regular point of the branch called a fold: the fold condition is not met near it
    regular = hbcore.ResponseSpecialPoint(kind="fold", index=0, value=1.0, omega=1.0,
                                          coefficients=hbcore.solve(duffing(0.5), 1.0, BASIS).coefficients)
    with pytest.raises(hbcore.ArgumentError, match="`start` is not a fold point"):
        hbcore.bifurcation_curve(duffing, regular, (0.05, 1.0), lam0=0.5)


def test_a_curve_that_cannot_go_on_ends_with_a_status_and_keeps_its_points(fold_curve):
    br, _ = fold_curve

    def family(F):  # a model with a hole inside the span (its ends are fine)
        if 0.8 < F < 0.9:
            raise ValueError(f"no model for 0.8 < F < 0.9 (got {F:.6g})")
        return duffing(F)

    cut = hbcore.bifurcation_curve(family, br.folds[0], (0.3, 1.0), lam0=0.5)
    assert cut.status == "failed" and not cut.success and cut.curve_status is hbcore.Status.PARTIAL
    assert "ValueError: no model for 0.8 < F < 0.9" in cut.message and len(cut) > 5
    # the direction −1 reached the end of the span, the direction +1 stopped before the hole
    assert cut.values[0] == pytest.approx(0.3, abs=1e-12) and 0.5 < cut.values[-1] <= 0.8
