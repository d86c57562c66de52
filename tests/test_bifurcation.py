"""Bifurcation curves (issue 21): a special point followed in a second parameter.

References are independent of harmonic balance: time-domain shooting with the variational
equations (solve_ivp, DOP853 at rtol 1e-12; a fold is a Floquet multiplier +1 of the monodromy
matrix), and dense sweeps (continue_response) locating the folds at the same λ values.
"""

import csv
import dataclasses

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
    u, info, ier, msg = fsolve(equations, guess, xtol=1e-13, full_output=True)
    # ier 5 ("not making good progress") is also what fsolve reports at the round-off floor from
    # some starts: the symmetric pair's end point moved by 1e-15 (a more accurate branch point)
    # gave ier 5 with max |f| = 1.3e-15 and Ω within 2e-15 of the ier-1 solve
    assert ier == 1 or np.max(np.abs(info["fvec"])) < 1e-12, msg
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
    # the same curve as the callable family (∂R/∂λ by differences there, analytic ∂f/∂k3 here)
    same = hbcore.bifurcation_curve(system, br.folds[1], (0.1, 0.5), lam0=0.3)
    np.testing.assert_allclose(same.omega, curve.omega, rtol=0, atol=1e-9)


def test_a_steady_states_special_point_starts_the_same_curve(fold_curve):
    """An item (branch index, point) of SteadyStates.special_points starts the curve its point does."""
    br, _ = fold_curve
    ss = hbcore.steady_states(duffing(0.5), np.linspace(0.5, 3.0, 11), BASIS)
    item = [x for x in ss.special_points if x[1].kind == "fold"][0]
    assert isinstance(item, tuple) and item[1].value == pytest.approx(br.folds[0].value, abs=1e-9)
    from_states = hbcore.bifurcation_curve((duffing(0.5), "forcing_scale"), item, (0.5, 1.5))
    from_branch = hbcore.bifurcation_curve((duffing(0.5), "forcing_scale"), br.folds[0], (0.5, 1.5))
    assert from_states.success and len(from_states) == len(from_branch)
    np.testing.assert_allclose(from_states.omega, from_branch.omega, rtol=0, atol=2e-12)  # measured 2.1e-13


def test_forcing_scale_pair_is_the_forcing_amplitude_family(fold_curve):
    """(system, 'forcing_scale'): every forcing amplitude times λ, with one HB problem for every λ;
    the Duffing cusp at F = 0.5·λ is the callable family's."""
    br, curve = fold_curve
    scaled = hbcore.bifurcation_curve((duffing(0.5), "forcing_scale"), br.folds[0], (0.1, 2.0))
    assert scaled.parameter == "forcing_scale" and scaled.success
    (a,), (b,) = scaled.cusps, curve.cusps
    assert abs(0.5 * a.value - b.value) < 1e-12 and abs(a.omega - b.omega) < 1e-12  # measured 4e-17, 0
    np.testing.assert_allclose(scaled.solution(3).problem.residual(scaled.coefficients[3].ravel(), scaled.omega[3]),
                               0.0, atol=1e-10)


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
    # a fold is not a bifurcation of the other kinds: each condition refuses it, naming `start`
    for kind, why in (("period_doubling", "`start` is not a period_doubling point .* could not be met near it"),
                      ("branch_point", "`start` is not a branch_point point .* could not be met near it"),
                      ("neimark_sacker", "`start` is not a neimark_sacker point: no complex multiplier pair"),
                      ("peak", "`start` of a peak curve must be the PeakPoint")):
        with pytest.raises(hbcore.ArgumentError, match=why):
            hbcore.bifurcation_curve((duffing(0.5), "forcing_scale"), fold, (0.5, 1.5), kind=kind)


def test_a_curve_that_cannot_go_on_ends_with_a_status_and_keeps_its_points(fold_curve):
    """A family with a hole inside the span: each step whose corrector asks for F in the hole is
    halved and retried (the continuation's step control), so the curve ends at the hole's edge,
    as close as the step control's minimum allows (∂R/∂λ one-sided there)."""
    br, _ = fold_curve

    def family(F):  # a model with a hole inside the span (its ends are fine)
        if 0.8 < F < 0.9:
            raise ValueError(f"no model for 0.8 < F < 0.9 (got {F:.6g})")
        return duffing(F)

    cut = hbcore.bifurcation_curve(family, br.folds[0], (0.3, 1.0), lam0=0.5)
    assert cut.status == "failed" and not cut.success and cut.curve_status is hbcore.Status.PARTIAL
    assert "the curve reached the edge of the family's domain at λ = 0.7999999" in cut.message
    assert "ValueError: no model for 0.8 < F < 0.9" in cut.message and "halved down to ds" in cut.message
    # the direction −1 reached the end of the span, the direction +1 the hole's edge
    assert cut.values[0] == pytest.approx(0.3, abs=1e-12)
    assert 0.0 < 0.8 - cut.values[-1] < 2e-8  # measured 1.7e-9 (ds_min 1e-8; before: the curve ended at F = 0.7646)
    assert cut.converged.all()
    last = cut.solution(len(cut) - 1)  # a fold of the system at the last F, as every kept point
    s = np.linalg.svd(last.problem.jacobian(last.coefficients.ravel(), last.omega, dense=True), compute_uv=False)
    assert s[-1] < 1e-9 * s[0]


def test_a_curve_stopped_as_asked_says_so_per_direction(fold_curve):
    """max_points and callback end each direction early: FINISHED (nothing went wrong), the
    message naming why, and the points up to there (4 per direction, the start shared)."""
    br, _ = fold_curve
    fam = (duffing(0.5), "forcing_scale")
    short = hbcore.bifurcation_curve(fam, br.folds[0], (0.2, 2.0), max_points=4)
    assert short.success and len(short) == 7 and 0.2 < short.values.min() < short.values.max() < 2.0
    assert short.message.count("Reached `max_points` = 4.") == 2
    stopped = hbcore.bifurcation_curve(fam, br.folds[0], (0.2, 2.0), callback=lambda i, z, lam: i >= 3)
    assert stopped.message.count("Stopped by `callback`.") == 2
    np.testing.assert_array_equal(stopped.omega, short.omega)


def test_the_differences_are_one_sided_where_the_family_refuses_one_side():
    """hbcore.orbit.constraints.difference: central (O(h²)) inside the domain, one-sided (O(h),
    error ≈ h·f''/2) at its edge, an error where both sides are refused."""
    from hbcore.orbit.constraints import difference

    def f(t, edge=np.inf):
        if t > edge:
            raise ValueError(f"t must be <= {edge}, got {t}")
        return np.exp(t)

    h = 1e-6
    assert abs(difference(f, h) - 1.0) < 3e-10  # measured 2.7e-11 (rounding: ε/h)
    err = difference(lambda t: f(t, 0.0), h) - 1.0
    assert 4e-7 < -err < 6e-7  # measured 5.0e-7 = h/2: the backward difference
    with pytest.raises(ValueError, match="t must be <="):
        difference(lambda t: f(t, -2 * h), h)  # f(0) refused too


def _nonnegative(p):
    if p < 0:
        raise hbcore.ArgumentError(f"`p` must be >= 0, got {p!r}")
    return loaded(p)


def test_a_curve_whose_steps_leave_the_family_domain_halves_them_and_reaches_its_edge():
    """The Hopf curve of the loaded van der Pol oscillator followed down to p = 0, the family
    refusing p < 0: steps that overshoot below 0 are halved and retried; the curve reaches the end
    of the span (the edge of the domain) to within the step control's minimum (ds_min 1e-8; the
    differences in λ one-sided there), status FINISHED, its points on the closed form μ = q*²,
    ω² = 1 + 1.5 q*²."""
    (hopf,) = hbcore.find_hopf(loaded(0.5), (-0.5, 1.0), "mu")
    curve = hbcore.bifurcation_curve(_nonnegative, hopf, (0.0, 2.0), lam0=0.5, parameter="mu")
    assert curve.success and curve.values.max() == 2.0
    assert 0.0 < curve.values.min() < 1e-8  # measured 6.1e-10 (before: FAILED at p = 0.0483)
    assert "Reached the end of `span` λ = 0 to within" in curve.message
    assert "`family` refused λ = -" in curve.message and "`p` must be >= 0" in curve.message
    q = curve.coefficients[:, 0, 0]
    np.testing.assert_allclose(curve.mu, q**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(curve.omega), np.sqrt(1 + 3 * G * q**2), rtol=0, atol=1e-9)


def test_a_second_parameter_that_must_stay_positive_ends_the_curve_at_its_edge():
    """μ (the Hopf point's own parameter) refused below 0.01 by the parameter callable: along the
    curve μ = q*² falls as p falls, and the curve ends where μ reaches 0.01, q* = 0.1,
    p = q* + 0.5 q*³ = 0.1005, status FAILED, the points kept."""
    def damping(system, mu):
        if mu < 0.01:
            raise ValueError(f"mu must be >= 0.01, got {mu}")
        return hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, forcing=system.forcing,
                             nonlinearities=[_LAWS[0], hbcore.Nonlinearity(f"-{mu!r}*v"), _LAWS[2]])

    (hopf,) = hbcore.find_hopf(loaded(0.5), (-0.5, 1.0), "mu")
    curve = hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=0.5, parameter=damping)
    assert curve.status == "failed" and curve.curve_status is hbcore.Status.PARTIAL and curve.values.max() == 2.0
    assert "edge of the family's domain" in curve.message and "`family` refused μ = 0.00999" in curve.message
    assert 0.0 < curve.mu[0] - 0.01 < 1e-8  # measured 5.6e-10 (ds_min 1e-8; the μ differences one-sided there)
    q = np.sqrt(curve.mu[0])
    assert abs(curve.values[0] - (q + 0.5 * q**3)) < 1e-9 and abs(curve.values[0] - 0.1005) < 3e-8  # 2.4e-10, 3.1e-9


# ---------------------------------------------------------------- period doubling
def mathieu(q):
    """x'' + (1 − 2q cos Ωt) x = 0: the trivial orbit loses stability in the tongue at Ω ≈ 2."""
    return hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, forcing=None,
                         nonlinearities=[hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": q})])


def test_period_doubling_curves_of_mathieu_are_the_closed_form_tongue_boundaries():
    """In Mathieu's form y'' + (a − 2q' cos 2s) y = 0 (s = Ωt/2): a = 4/Ω², q' = 4q/Ω²; the first
    tongue is bounded by a = mathieu_a(1, q') (below Ω = 2) and a = mathieu_b(1, q') (above)."""
    from scipy.optimize import brentq
    from scipy.special import mathieu_a, mathieu_b

    basis = hbcore.FourierBasis(10)
    br = hbcore.continue_response(mathieu(0.2), (1.5, 2.5), basis, stability="hill")
    low, high = br.points("period_doubling")
    for start, closed, bracket in ((low, mathieu_a, (1.0, 2.0)), (high, mathieu_b, (2.0, 3.0))):
        curve = hbcore.bifurcation_curve((mathieu(0.2), "q"), start, (0.05, 0.4), basis=basis)
        assert curve.kind == "period_doubling" and curve.success and len(curve) >= 4
        err = max(abs(om - brentq(lambda w: 4 / w**2 - closed(1, 4 * q / w**2), *bracket, xtol=1e-15))
                  for q, om in zip(curve.values, curve.omega))
        # measured 3.0e-11 (ce_1 side: one point at the corrector's tolerance, the others ≤ 6e-14), 4.0e-15 (se_1)
        assert err < 1e-10, err


def test_period_doubling_curve_of_a_forced_duffing_mathieu_orbit_matches_shooting():
    """x'' + 0.1 x' + (1 − 2q cos Ωt) x + x³ = 0.1 cos Ωt: a forced orbit (not the trivial one)
    with a multiplier −1 of the monodromy, det(Φ + I) = 0, followed in q."""
    def system(q):
        return hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.1}},
                             nonlinearities=[hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": q}),
                                             hbcore.Nonlinearity("x**3")])

    def equations(u, q):
        y0, om = u[:2], u[2]

        def rhs(t, s):
            x, v = s[0], s[1]
            k = 1.0 - 2.0 * q * np.cos(om * t)
            A = np.array([[0.0, 1.0], [-k - 3.0 * x * x, -0.1]])
            return np.concatenate([[v, -0.1 * v - k * x - x**3 + 0.1 * np.cos(om * t)],
                                   (A @ s[2:].reshape(2, 2)).ravel()])

        s = solve_ivp(rhs, (0.0, 2 * np.pi / om), np.concatenate([y0, np.eye(2).ravel()]), method="DOP853",
                      rtol=1e-12, atol=1e-13)
        return np.concatenate([s.y[:2, -1] - y0, [np.linalg.det(s.y[2:, -1].reshape(2, 2) + np.eye(2))]])

    basis = hbcore.FourierBasis(12)
    br = hbcore.continue_response(system(0.3), (1.5, 2.6), basis, stability="hill")
    curve = hbcore.bifurcation_curve((system(0.3), "q"), br.points("period_doubling")[0], (0.15, 0.5))
    assert curve.success and not curve.points("fold_flip")
    assert np.all(curve.rms > 0.02)  # a forced orbit all along
    for i in (0, len(curve) // 2, len(curve) - 1):
        om = _solve(lambda u: equations(u, curve.values[i]), _state0(curve.solution(i)) + [curve.omega[i]])[2]
        assert abs(om - curve.omega[i]) < 2e-11, (curve.values[i], om - curve.omega[i])  # measured ≤ 2.2e-12


# ---------------------------------------------------------------- Hopf points of equilibria
G = 0.5
_LAWS = (hbcore.Nonlinearity("x**2*v"), hbcore.Nonlinearity("-mu*v", params={"mu": 0.1}),
         hbcore.Nonlinearity(f"{G}*x**3"))


def loaded(p):
    """x'' + (x² − μ) x' + x + 0.5 x³ = p: a van der Pol oscillator under the static load p (= λ)."""
    return hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, forcing={"const": p}, nonlinearities=_LAWS)


def test_hopf_curve_of_a_loaded_van_der_pol_oscillator_against_the_linearisation():
    """Each point: the equilibrium q* + 0.5 q*³ = p, and the eigenvalues of the linearisation
    [[0, 1], [−(1 + 1.5 q*²), −(q*² − μ)]] (written here, numpy's eig) a pair ±iω on the imaginary axis."""
    (hopf,) = hbcore.find_hopf(loaded(0.5), (-0.5, 1.0), "mu")
    curve = hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=0.5, parameter="mu")
    assert curve.kind == "hopf" and curve.success and curve.values.min() == 0.0 and curve.values.max() == 2.0
    assert curve.parameter == "family" and not curve.special_points
    worst = 0.0
    for p, q, mu, om in zip(curve.values, curve.coefficients[:, 0, 0], curve.mu, curve.omega):
        assert abs(q + G * q**3 - p) < 1e-9 * (1 + p)
        eig = np.linalg.eigvals(np.array([[0.0, 1.0], [-(1 + 3 * G * q * q), -(q * q - mu)]]))
        worst = max(worst, np.max(np.abs(eig.real)), abs(np.max(eig.imag) - abs(om)))
    assert worst < 5e-10, worst  # measured 5.8e-11 (the corrector's tolerance; the equilibria 9.5e-11)
    orbit = curve.solution(len(curve) - 1)
    assert orbit.omega == pytest.approx(abs(curve.omega[-1])) and orbit.coefficients[0, 0] == curve.coefficients[-1, 0, 0]


def test_the_hopf_curve_ends_in_a_bogdanov_takens_point_where_the_frequency_vanishes():
    """x'' + (x² − μ) x' + k x + x³ = 0: the Hopf curve μ = 0, ω = √k meets the double zero at k = 0."""
    def stiffness(k):
        return hbcore.System(mass=1.0, damping=0.0, stiffness=k, nonlinearities=_LAWS[:2] + (hbcore.Nonlinearity("x**3"),))

    (hopf,) = hbcore.find_hopf(stiffness(1.0), (-0.5, 0.5), "mu")
    curve = hbcore.bifurcation_curve(stiffness, hopf, (-1.0, 2.0), lam0=1.0, parameter="mu")
    (bt,) = curve.points("bogdanov_takens")
    (turn,) = curve.points("turning_point")  # the curve turns back in k there (onto ω < 0, the conjugate pair)
    assert abs(bt.value) < 1e-10 and abs(bt.omega) < 1e-10 and abs(turn.value - bt.value) < 1e-10  # measured 1.0e-12
    np.testing.assert_allclose(np.abs(curve.omega), np.sqrt(np.maximum(curve.values, 0.0)), atol=1e-9)
    assert np.max(np.abs(curve.mu)) < 1e-10


def test_a_hopf_start_needs_its_parameter(fold_curve):
    (hopf,) = hbcore.find_hopf(loaded(0.5), (-0.5, 1.0), "mu")
    with pytest.raises(hbcore.ArgumentError, match="`parameter` is required with this start"):
        hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=0.5)
    with pytest.raises(hbcore.ArgumentError, match="`parameter` must be a parameter of the nonlinearities"):
        hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=0.5, parameter="nu")
    with pytest.raises(hbcore.ArgumentError, match=r"`start` is not a solution of family\(`lam0` = 1.0\)"):
        hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=1.0, parameter="mu")
    # μ enters the damping only: the equilibrium solves the statics at any μ, the Hopf condition
    # does not (it is met 0.3 away, at the Hopf point's own μ)
    with pytest.raises(hbcore.ArgumentError, match=r"`start` is not a hopf point .* is met only away from it "
                                                   r"\(μ 0.505569 -> 0.205569\)"):
        hbcore.bifurcation_curve(loaded, dataclasses.replace(hopf, lam=hopf.lam + 0.3), (0.0, 2.0), lam0=0.5,
                                 parameter="mu")
    with pytest.raises(hbcore.ArgumentError, match=r"`start` of a 'fold' curve must be a special point of a "
                                                   r"periodic branch .* got a HopfPoint"):
        hbcore.bifurcation_curve(loaded, hopf, (0.0, 2.0), lam0=0.5, parameter="mu", kind="fold")
    fold = fold_curve[0].folds[0]
    with pytest.raises(hbcore.ArgumentError, match="`start` of a 'hopf' curve must be a HopfPoint of find_hopf"):
        hbcore.bifurcation_curve(duffing, fold, (0.05, 1.0), lam0=0.5, kind="hopf", parameter="mu")


# ---------------------------------------------------------------- Neimark–Sacker
EPS = 0.2


def vdp(F):
    """x'' − 0.2(1 − x²)x' + x = F cos Ωt: its entrainment boundary is a Neimark–Sacker curve."""
    return hbcore.System(mass=1.0, damping=-EPS, stiffness=1.0, forcing={"cos": {1: F}},
                         nonlinearities=[hbcore.Nonlinearity(f"{EPS}*x**2*v")])


def _vdp_flow(y0, om, F):
    """State and monodromy of the forced van der Pol oscillator after one period."""
    def rhs(t, s):
        x, v = s[0], s[1]
        A = np.array([[0.0, 1.0], [-1.0 - 2 * EPS * x * v, EPS * (1 - x * x)]])
        return np.concatenate([[v, EPS * (1 - x * x) * v - x + F * np.cos(om * t)], (A @ s[2:].reshape(2, 2)).ravel()])

    s = solve_ivp(rhs, (0.0, 2 * np.pi / om), np.concatenate([y0, np.eye(2).ravel()]), method="DOP853",
                  rtol=1e-12, atol=1e-13)
    return s.y[:2, -1], s.y[2:, -1].reshape(2, 2)


def test_neimark_sacker_curve_of_a_forced_van_der_pol_oscillator_matches_shooting():
    """The entrainment boundary, where the forced orbit's multipliers leave the unit circle as a
    complex pair.  Shooting: periodicity and det Φ = 1 with |tr Φ| < 2 (for two multipliers: a
    pair e^{±iθ}); θ from the monodromy's eigenvalues."""
    flow = _vdp_flow
    basis = hbcore.FourierBasis(7)
    br = hbcore.continue_response(vdp(0.3), (0.8, 1.0), basis, stability="hill")
    curve = hbcore.bifurcation_curve((vdp(0.3), "forcing_scale"), br.points("neimark_sacker")[0], (0.7, 1.6),
                                     basis=basis)
    assert curve.kind == "neimark_sacker" and curve.success and curve.parameter == "forcing_scale"
    for i in (0, len(curve) - 1):
        F = 0.3 * curve.values[i]

        def equations(u):
            yT, phi = flow(u[:2], u[2], F)
            return np.concatenate([yT - u[:2], [np.linalg.det(phi) - 1.0]])

        u = _solve(equations, _state0(curve.solution(i)) + [curve.omega[i]])
        phi = flow(u[:2], u[2], F)[1]
        assert abs(np.trace(phi)) < 2.0  # a complex pair, not a real reciprocal one
        theta = abs(np.angle(np.linalg.eigvals(phi)[0]))
        assert abs(u[2] - curve.omega[i]) < 5e-12 and abs(theta - abs(curve.extra["theta"][i])) < 5e-11
        # measured 1.9e-13 / 9.0e-14 in Ω, 5.1e-12 / 7.3e-14 in θ


def test_strong_resonances_on_every_copy_of_the_exponent_match_the_shooting_multipliers():
    """Followed up in F the forced van der Pol's Neimark–Sacker angle θ grows past π (the pair
    passes −1 on the unit circle and goes on: κ on the next copy of the exponent): the 1:4, 1:3
    resonances are passed twice (θ = π/2, 2π/3, then 4π/3, 3π/2) and 1:2 once; at each the
    periodic orbit found by shooting at the point's (F, Ω) has its multipliers on the unit circle
    at the angle ±2π/q."""
    basis = hbcore.FourierBasis(7)
    br = hbcore.continue_response(vdp(0.3), (0.8, 1.0), basis, stability="hill")
    curve = hbcore.bifurcation_curve((vdp(0.3), "forcing_scale"), br.points("neimark_sacker")[0], (0.7, 3.25),
                                     basis=basis)
    assert curve.success and curve.extra["theta"].max() > 3 * np.pi / 2
    found = {q: curve.points(f"resonance_1_{q}") for q in (2, 3, 4)}
    assert [len(found[q]) for q in (2, 3, 4)] == [1, 2, 2] and not curve.points("resonance_1_1")
    worst = 0.0
    for q, points in found.items():
        for p in points:
            assert p.located
            sol = hbcore.Solution(omega=p.omega, coefficients=p.coefficients, basis=basis, success=True,
                                  status="CONVERGED", message="")
            F = 0.3 * p.value
            y = _solve(lambda u: _vdp_flow(u, p.omega, F)[0] - u, _state0(sol))
            mult = np.linalg.eigvals(_vdp_flow(y, p.omega, F)[1])
            worst = max(worst, np.max(np.abs(np.abs(mult) - 1.0)), np.max(np.abs(np.abs(np.angle(mult)) - 2 * np.pi / q)))
    assert worst < 5e-10, worst  # measured 5.3e-11 (modulus and angle, over the five points)


@pytest.mark.slow
def test_a_neimark_sacker_curve_ends_at_the_one_to_one_resonance():
    """Followed down in F the same boundary reaches θ = 0 (the pair meets at +1, on the fold
    curve): a turning point in F, reported as 'resonance_1_1', where the curve ends."""
    system = vdp(0.3)
    basis = hbcore.FourierBasis(3)
    br = hbcore.continue_response(system, (0.8, 1.0), basis, stability="hill")
    curve = hbcore.bifurcation_curve((system, "forcing_scale"), br.points("neimark_sacker")[0], (0.3, 1.0),
                                     basis=basis)
    (one,) = curve.points("resonance_1_1")
    assert "1:1 resonance" in curve.message and curve.success
    (turn,) = curve.points("turning_point")
    assert abs(turn.value - one.value) < 1e-6  # measured 1.0e-9
    flips = np.nonzero(np.diff(np.sign(curve.extra["theta"])))[0]
    assert flips.tolist() == [one.index] and one.index in (0, len(curve) - 2)  # the last step, at one end


# ---------------------------------------------------------------- branch points
def test_branch_point_curve_of_a_symmetric_duffing_pair_matches_shooting():
    """Two identical Duffing oscillators coupled by a spring, forced alike: on the symmetric
    orbit x₁ = x₂ = x (x'' + 0.1x' + x + x³ = F cos Ωt) the antisymmetric perturbation obeys
    δ'' + 0.1δ' + (1.2 + 3x²)δ = 0, and the symmetry breaks (a pitchfork) where it has the
    multiplier +1.  Shooting: the periodic x and det(Φ_δ − I) = 0, followed in F."""
    def pair(F):
        return hbcore.System(mass=np.eye(2), damping=0.1 * np.eye(2), stiffness=np.array([[1.1, -0.1], [-0.1, 1.1]]),
                             forcing={"cos": {1: [F, F]}},
                             nonlinearities=[hbcore.Nonlinearity("x**3", direction=[1.0, 0.0]),
                                             hbcore.Nonlinearity("x**3", direction=[0.0, 1.0])])

    def equations(u, F):
        y0, om = u[:2], u[2]

        def rhs(t, s):
            x, v = s[0], s[1]
            A = np.array([[0.0, 1.0], [-(1.2 + 3 * x * x), -0.1]])
            return np.concatenate([[v, -0.1 * v - x - x**3 + F * np.cos(om * t)], (A @ s[2:].reshape(2, 2)).ravel()])

        s = solve_ivp(rhs, (0.0, 2 * np.pi / om), np.concatenate([y0, np.eye(2).ravel()]), method="DOP853",
                      rtol=1e-12, atol=1e-13)
        return np.concatenate([s.y[:2, -1] - y0, [np.linalg.det(s.y[2:, -1].reshape(2, 2) - np.eye(2))]])

    basis = hbcore.FourierBasis(7)
    br = hbcore.continue_response(pair(0.5), (0.5, 3.0), basis, stability="hill")
    start = br.points("branch_point")[0]  # Ω = 1.9006, past the upper fold
    curve = hbcore.bifurcation_curve((pair(0.5), "forcing_scale"), start, (0.9, 1.1), basis=basis)
    assert curve.kind == "branch_point" and curve.success and np.max(np.abs(curve.extra["b"])) < 1e-12
    np.testing.assert_allclose(curve.coefficients[:, 0], curve.coefficients[:, 1], atol=1e-10)  # symmetric orbits
    for i in (0, len(curve) - 1):
        s = curve.solution(i)
        om = _solve(lambda u: equations(u, 0.5 * curve.values[i]), [float(s.displacement(np.array([0.0]))[0, 0]),
                                                                    float(s.velocity(np.array([0.0]))[0, 0]),
                                                                    curve.omega[i]])[2]
        # measured 3.3e-12, 1.3e-10 (Nh = 7; Nh = 5: 3.2e-8, Nh = 9: 8.9e-13: HB's truncation)
        assert abs(om - curve.omega[i]) < 1e-9, (curve.values[i], om - curve.omega[i])


# ---------------------------------------------------------------- non-smooth laws: a contact
def _rotor(u):
    """The Jeffcott rotor with a radial clearance of tests/test_corners.py (kn = 10, gap 1, c = 0.05),
    unbalance u: its whirls are exact on any basis, F(r, Ω) = r²((a(r) − Ω²)² + c²Ω²) − u² = 0 with
    a(r) = 1 + kn(1 − 1/r)₊; contact starts at r = 1, a corner of the branch."""
    contact = pytest.importorskip("hbcore_contact")
    rub = contact.RadialRub(np.eye(2), kn=10.0, gap=1.0)
    return hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.eye(2),
                         forcing={"cos": {1: np.array([u, 0.0])}, "sin": {1: np.array([0.0, u])}}, nonlinearities=[rub])


def _contact_fold(u):
    """Ω of the contact branch's fold: w = Ω² with F = 0 and ∂F/∂r = 0, r > 1 (closed form)."""
    from scipy.optimize import fsolve

    def equations(q):
        r, w = q
        a, da = 1.0 + 10.0 * (1.0 - 1.0 / r), 10.0 / r**2
        return [r * r * ((a - w) ** 2 + 0.0025 * w) - u * u, 2 * r * ((a - w) ** 2 + 0.0025 * w) + 2 * r * r * (a - w) * da]

    r, w = fsolve(equations, [1.2, 2.7], xtol=1e-12)
    assert r > 1.0
    return np.sqrt(w)


def test_a_fold_curve_of_a_contact_law_is_the_closed_form_and_a_corner_start_is_refused():
    basis = hbcore.FourierBasis(3)
    br = hbcore.continue_response(_rotor(0.1), (0.5, 2.5), basis)
    (fold,) = br.folds  # the contact branch's smooth fold at Ω = 1.6534
    curve = hbcore.bifurcation_curve(_rotor, fold, (0.08, 0.12), lam0=0.1, basis=basis)
    assert curve.success and len(curve) > 5
    err = max(abs(om - _contact_fold(u)) for u, om in zip(curve.values, curve.omega))
    assert err < 1e-12, err  # measured 1.2e-13
    # the turn of the branch at the contact onset (Ω = 1.0418) is a corner: no fold to follow
    corner = [p for p in br.special_points if p.kind == "corner" and p.value > 1.0][0]
    refused = hbcore.bifurcation_curve(_rotor, corner, (0.08, 0.12), lam0=0.1, basis=basis)
    assert refused.status == "failed" and len(refused) == 0 and "corner" in refused.message
    assert refused.curve_status is hbcore.Status.FAILED


def test_a_fold_located_only_by_the_branch_extremum_is_a_corner():
    """confirm_folds reports a turn of a non-smooth branch with no located zero of t_λ as a 'fold'
    'located by branch extremum' (a kink): no fold condition holds there, and the curve says so."""
    import types

    from hbcore.continuation import SpecialPoint

    sol = hbcore.solve(duffing(0.5), 1.0, BASIS)
    raw = SpecialPoint("fold", 3, 1.0, sol.coefficients.ravel(), types.MappingProxyType(
        {"located": True, "located_by": "branch extremum"}))
    kink = hbcore.ResponseSpecialPoint(kind="fold", index=3, value=1.0, omega=1.0, coefficients=sol.coefficients,
                                       raw=raw)
    curve = hbcore.bifurcation_curve(duffing, kink, (0.05, 1.0), lam0=0.5)
    assert curve.status == "failed" and len(curve) == 0 and "kink of the non-smooth law" in curve.message


@pytest.mark.slow
def test_the_fold_curve_of_a_contact_law_ends_where_the_fold_becomes_the_corner():
    """Followed down in u the contact branch's fold reaches r = 1 (the onset itself): with t = Ω² − 1,
    ∂F/∂r = 0 at r = 1 gives t² − (kn − c²)t + c² = 0, u_c = √(t² + c²(1 + t)) = 0.0500068766.
    The curve ends there with a FAILED status whose message names the corner."""
    basis = hbcore.FourierBasis(3)
    br = hbcore.continue_response(_rotor(0.1), (0.5, 2.5), basis)
    curve = hbcore.bifurcation_curve(_rotor, br.folds[0], (0.04, 0.1), lam0=0.1, basis=basis)
    b = 10.0 - 0.0025
    t = (b - np.sqrt(b * b - 0.01)) / 2
    u_c = np.sqrt(t * t + 0.0025 * (1 + t))
    assert curve.status == "failed" and curve.curve_status is hbcore.Status.PARTIAL and "corner" in curve.message
    assert abs(curve.values[-1] - u_c) < 2.5e-8 and abs(curve.omega[-1] - np.sqrt(1 + t)) < 4e-7  # measured 2.5e-9, 4.2e-8


def test_refine_gives_the_exact_orbit_of_each_point_and_its_distance_to_the_fold(fold_curve, tmp_path):
    """refine=True: each point's exact orbit (hbcore.refine, event-driven shooting) at the curve's
    (F, Ω); at an HB fold of the resolved Duffing its multiplier nearest +1 is within the
    shooting's own resolution of a fold orbit (its Newton is singular there: ~√tol)."""
    br, _ = fold_curve
    curve = hbcore.bifurcation_curve((duffing(0.5), "forcing_scale"), br.folds[0], (0.95, 1.05), refine=True)
    assert len(curve.refined) == len(curve) >= 3 and all(o.success for o in curve.refined)
    dist = curve.extra["exact_multiplier"]
    assert np.all(dist < 1e-4), dist  # measured 1.5e-5 .. 3.2e-5
    for o, om in zip(curve.refined, curve.omega):
        assert o.omega == om and o.orbit is not None
    rows = list(csv.DictReader(open(curve.to_csv(tmp_path / "fold.csv"), newline="")))
    np.testing.assert_allclose([float(r["exact_multiplier"]) for r in rows], dist, rtol=1e-15)
    with pytest.raises(hbcore.errors.ArgumentTypeError, match="`refine` must be True or False"):
        hbcore.bifurcation_curve(duffing, br.folds[0], (0.05, 1.0), lam0=0.5, refine="yes")


# ---------------------------------------------------------------- folds of limit cycles
@pytest.mark.slow
def test_fold_of_limit_cycles_followed_in_a_second_parameter_matches_shooting():
    """x'' − (μ + c x² − x⁴) x' + x = 0: the subcritical Hopf's cycles fold near μ = −c²/8
    (averaging); the fold of the CycleBranch in μ followed in c.  Shooting (x(0) at the maximum,
    x'(0) = 0): periodicity and the non-trivial multiplier exp(∮(μ + c x² − x⁴) dt) = 1."""
    def system(c, mu=0.0):
        return hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, nonlinearities=[
            hbcore.Nonlinearity("-mu*v", params={"mu": mu}), hbcore.Nonlinearity("-c*x**2*v", params={"c": c}),
            hbcore.Nonlinearity("x**4*v")])

    def equations(u, c):
        x0, T, mu = u

        def rhs(t, s):
            x, v = s[0], s[1]
            return [v, (mu + c * x * x - x**4) * v - x, mu + c * x * x - x**4]

        s = solve_ivp(rhs, (0.0, T), [x0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13)
        return [s.y[0, -1] - x0, s.y[1, -1], s.y[2, -1]]

    basis = hbcore.FourierBasis(9)
    (hopf,) = hbcore.find_hopf(system(1.0), (-0.5, 0.5), "mu")
    lam, sol = hbcore.hopf_cycle(system(1.0), hopf, "mu", amplitude=0.2, basis=basis)
    cycles = hbcore.continue_limit_cycle(system(1.0, lam), sol, (-0.5, 0.3), "mu", lam0=lam, direction=-1,
                                         arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.1))
    (fold,) = cycles.folds
    curve = hbcore.bifurcation_curve((system(1.0), "c"), fold, (0.9, 1.2), parameter="mu")
    assert curve.kind == "cycle_fold" and curve.success and curve.parameter == "c"
    np.testing.assert_allclose(curve.mu, -curve.values**2 / 8, rtol=2e-3)  # averaging, to O(amplitude⁶)
    for i in (0, len(curve) - 1):
        s = curve.solution(i)
        tau = np.linspace(0.0, 2 * np.pi / curve.omega[i], 2001)
        x = np.ravel(s.displacement(tau))
        x0, T, mu = _solve(lambda u: equations(u, curve.values[i]), [x.max(), tau[-1], curve.mu[i]])
        assert abs(mu - curve.mu[i]) < 2e-11 and abs(2 * np.pi / T - curve.omega[i]) < 5e-11  # measured 2.3e-12, 6.2e-12
