"""Limit cycles: van der Pol periods against tight time integration, convergence, bad input."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore.constraints import LinearConstraint, extend, free_parameter


def vdp(mu):
    """x'' − μ(1 − x²)x' + x = 0."""
    return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0,
                         nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": mu})])


def _reference_period(mu):
    """Period by DOP853 at rtol = atol = 1e-13: spacing of upward zero crossings after 100 time units
    of transient (measured: it changes by < 2e-12 between rtol 1e-12 and 1e-13)."""
    def f(t, y):
        return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]

    def ev(t, y):
        return y[0]

    ev.direction = 1
    s = solve_ivp(f, (0, 100), [2.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13, events=ev)
    d = np.diff(s.t_events[0])
    assert np.ptp(d[-3:]) < 1e-12  # the transient has died out (measured 1.1e-13)
    return float(d[-1])


@pytest.fixture(scope="module")
def periods():
    return {mu: _reference_period(mu) for mu in (1.0, 2.0)}


@pytest.mark.parametrize("mu,nh", [(1.0, 25), (2.0, 40)])
def test_van_der_pol_period_matches_time_integration(periods, mu, nh):
    sol = hbcore.limit_cycle(vdp(mu), 1.0, hbcore.FourierBasis(nh), amplitude=2.0)
    assert sol.success and sol.status == "CONVERGED", sol.message
    assert abs(sol.period - periods[mu]) < 2e-12  # measured 1.9e-13
    # the phase condition holds: sin coefficient of the first harmonic is zero
    assert abs(sol.coefficients[0, 1]) < 1e-15  # measured 4e-22
    # and the orbit itself: x(0) = a0 + Σ cos coefficients reaches the time-domain maximum ≈ 2.0
    assert 2.0 < sol.displacement(np.linspace(0, sol.period, 400)).max() < 2.03


def test_van_der_pol_converges_geometrically(periods):
    """Smooth law: the period error falls by a constant factor per added harmonic (measured:
    μ = 2 errors 7.7e-5, 7.4e-7, 3.2e-8, 3.2e-10, 1.7e-11 at Nh = 10, 15, 20, 25, 30)."""
    nhs = np.array([10, 15, 20, 25, 30])
    err = np.array([abs(hbcore.limit_cycle(vdp(2.0), 1.0, hbcore.FourierBasis(n), amplitude=2.0).period
                        - periods[2.0]) for n in nhs])
    slope, _ = np.polyfit(nhs, np.log10(err), 1)
    assert slope < -0.3  # at least a factor 2 per harmonic: geometric, not algebraic
    assert np.all(np.diff(np.log10(err)) < 0)


def test_trivial_multiplier_and_liouville():
    """Multipliers: one is 1 (along the orbit); their product is exp(∮ tr A dτ) = exp(∮ μ(1 − x²) dτ),
    so the non-trivial one is exp(μ T (1 − rms²)) -- a closed form from the cycle itself."""
    mu = 1.0
    sol = hbcore.limit_cycle(vdp(mu), 1.0, hbcore.FourierBasis(30), amplitude=2.0)
    expected = np.exp(mu * sol.period * (1.0 - sol.rms ** 2))
    for method in ("hill", "monodromy"):
        st = hbcore.cycle_stability(sol, method=method)
        assert isinstance(st, hbcore.CycleStability) and st.success
        assert st.trivial_error < 1e-8 and abs(st.trivial - 1.0) == st.trivial_error
        assert st.multipliers.shape == (2,)  # the trivial one and the non-trivial one, both kept
        assert st.nontrivial.shape == (1,)
        assert abs(st.nontrivial[0] - expected) < 1e-8 * max(1.0, expected) + 1e-10
        assert st.stable and st.n_unstable == 0
    # the unstable cycle of the time-reversed oscillator: same orbit, multiplier 1/expected
    sol_u = hbcore.limit_cycle(vdp(-mu), 1.0, hbcore.FourierBasis(30), amplitude=2.0)
    st_u = hbcore.cycle_stability(sol_u)
    assert abs(sol_u.period - sol.period) < 1e-13  # measured 0
    assert not st_u.stable and abs(st_u.nontrivial[0] - 1.0 / expected) < 1e-6 / expected


def test_forced_system_is_refused():
    forced = vdp(1.0).replace(forcing={"cos": {1: 0.1}})
    with pytest.raises(hbcore.DeclarationError, match="hbcore.solve"):
        hbcore.limit_cycle(forced, 1.0)
    tv = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                       nonlinearities=[hbcore.Nonlinearity("x**2*v*(1 + eps*sin(phi))", params={"eps": 0.0})])
    with pytest.raises(hbcore.DeclarationError, match="time-varying"):
        hbcore.limit_cycle(tv, 1.0)
    with pytest.raises(ValueError, match="subharmonic"):
        hbcore.limit_cycle(vdp(1.0), 1.0, hbcore.FourierBasis(5, subharmonic=2))
    with pytest.raises(ValueError, match="omega"):
        hbcore.limit_cycle(vdp(1.0), -1.0)


def test_time_varying_coefficient_makes_it_forced_again():
    """The same law written with a load factor (1 + ε sin φ) is a forced system: at ε = 0 and
    Ω = ω* the forced residual vanishes at the cycle (both paths describe one orbit)."""
    lc = hbcore.limit_cycle(vdp(1.0), 1.0, hbcore.FourierBasis(30), amplitude=2.0)
    tv = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                       nonlinearities=[hbcore.Nonlinearity("x**2*v*(1 + eps*sin(phi))", params={"eps": 0.0})])
    forced = hbcore.solve(tv, lc.omega, hbcore.FourierBasis(30), x0=lc.coefficients)
    assert forced.success and forced.n_iter == 0
    assert forced.residual_norms[0] < 3e-12  # measured 3.2e-13
    # and the time shift of the cycle is a solution too: the forced problem at ε = 0 is degenerate,
    # which is why limit_cycle adds the phase condition
    shifted = hbcore.limitcycle._shift_phase(lc.coefficients, 0.7)
    assert np.max(np.abs(forced.problem.residual(shifted.ravel(), lc.omega))) < 3e-12  # measured 2.5e-13


def test_no_cycle_is_reported_not_returned():
    damped = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**3")])
    for amp in (0.1, 1.0, 5.0):
        sol = hbcore.limit_cycle(damped, 1.0, hbcore.FourierBasis(10), amplitude=amp)
        assert not sol.success
        assert sol.status == "EQUILIBRIUM" and "equilibrium" in sol.message
    # a cycle exists but the start is too small: Newton falls onto the equilibrium -> reported
    tiny = hbcore.limit_cycle(vdp(1.0), 1.0, hbcore.FourierBasis(10), amplitude=1e-3)
    assert not tiny.success and tiny.status == "EQUILIBRIUM"
    # a start far away (ω guess 10x, amplitude 25x) still finds the one cycle
    far = hbcore.limit_cycle(vdp(1.0), 10.0, hbcore.FourierBasis(10), amplitude=50.0)
    assert far.success and abs(far.omega - 2 * np.pi / 6.663286859) < 1e-6


def test_constraints_compose_an_arclength_corrector():
    """extend(free_parameter(...), the arclength hyperplane) is the continuation corrector: on the
    circle x² + λ² = 1 a step of ds from (1, 0) along (0, 1) lands on the circle at ⟨t, z − z0⟩ = ds
    (the hyperplane is the LinearConstraint of row t and value ⟨t, z0⟩ + ds)."""
    circle = hbcore.ContinuationProblem(
        residual=lambda x, lam: np.array([x[0] ** 2 + lam ** 2 - 1.0]),
        jacobian=lambda x, lam: np.array([[2.0 * x[0]]]),
        dlam=lambda x, lam: np.array([2.0 * lam]),
    )
    z0, t, ds = np.array([1.0, 0.0]), np.array([0.0, 1.0]), 0.3
    ext = extend(free_parameter(circle), LinearConstraint(t, value=float(t @ z0) + ds, name="arclength"))
    fun, jac = ext.at(None)
    res = hbcore.newton(fun, [1.0, 0.3], jac=jac)
    assert res.success
    assert abs(res.x[1] - 0.3) < 1e-14 and abs(res.x[0] - np.sqrt(1 - 0.09)) < 1e-12
    # an equation on λ too: x + λ = 1.2 meets the circle at x = (1.2 + √0.56)/2
    ext2 = extend(free_parameter(circle), LinearConstraint([1.0, 1.0], value=1.2))
    fun, jac = ext2.at(None)
    res = hbcore.newton(fun, [1.0, 0.2], jac=jac, options=hbcore.Newton(ftol=1e-14))
    x, lam = res.x
    assert res.success and abs(x - (1.2 + np.sqrt(0.56)) / 2) < 1e-14 and abs(x + lam - 1.2) < 1e-14


def test_integral_phase_condition_fixes_the_same_cycle():
    """The integral phase condition (D a_ref)ᵀa = 0 against a time-shifted reference selects the shift
    of the cycle nearest to it: same period, same orbit, a different time origin."""
    from hbcore.limitcycle import CycleProblem, _shift_phase, integral_phase

    basis = hbcore.FourierBasis(25)
    sol = hbcore.limit_cycle(vdp(1.0), 1.0, basis, amplitude=2.0)
    ref = _shift_phase(sol.coefficients, 0.4)  # the cycle, shifted by 0.4 rad of its first harmonic
    cp = CycleProblem(vdp(1.0), basis)
    ext = extend(cp, integral_phase(cp, ref))
    fun, jac = ext.at(None)
    start = _shift_phase(ref, 0.15) * 1.05  # a perturbed guess near the reference
    res = hbcore.newton(fun, np.append(start.ravel(), 0.95 * sol.omega), jac=jac, options=hbcore.Newton(ftol=1e-12))
    assert res.success
    assert abs(res.x[-1] - sol.omega) < 2e-13  # measured 1.8e-14
    # it is the reference shift itself: the reference is a cycle, and (D a_ref)ᵀ a_ref = 0
    assert np.max(np.abs(res.x[:-1] - ref.ravel())) < 2e-12  # measured 1.7e-13


def test_two_dof_system_with_two_coexisting_cycles():
    """2 DOF, negative damping on the first mass: two stable cycles (near each mode).  Each is found
    from its own frequency guess; DOP853 (rtol 1e-12) started on the HB state (only to pick the
    basin) runs 5 periods: the spacing of its velocity zero crossings is the HB period, and the
    state returns to the start after one HB period."""
    M, C, K = np.eye(2), np.diag([-0.5, 0.05]), np.array([[2.0, -1.0], [-1.0, 1.5]])
    sys = hbcore.System(mass=M, damping=C, stiffness=K,
                        nonlinearities=[hbcore.Nonlinearity("0.5*x**2*v", direction=[1.0, 0.0])])

    def f(t, y):
        q, v = y[:2], y[2:]
        return np.concatenate([v, -C @ v - K @ q - np.array([0.5 * q[0] ** 2 * v[0], 0.0])])

    def ev(t, y):
        return y[2]

    ev.direction = -1
    periods = []
    for om in (1.0, 1.6):
        s = hbcore.limit_cycle(sys, om, hbcore.FourierBasis(30), amplitude=1.5)
        assert s.success and abs(s.coefficients[0, 1]) < 1e-12
        y0 = np.concatenate([s.displacement(np.zeros(1))[:, 0], s.velocity(np.zeros(1))[:, 0]])
        r = solve_ivp(f, (0, 5 * s.period), y0, method="DOP853", rtol=1e-12, atol=1e-12, events=ev,
                      dense_output=True)
        assert abs(np.diff(r.t_events[0])[-1] - s.period) < 2e-11  # measured 1.7e-12
        assert np.max(np.abs(r.sol(s.period) - y0)) < 3e-11  # measured 3.0e-12
        assert hbcore.cycle_stability(s).stable
        periods.append(s.period)
    assert abs(periods[0] - periods[1]) > 3.0  # two different cycles (7.459 and 3.780)
    # the default start on the second DOF alone (phase_dof=1) falls onto the equilibrium: reported as such
    bad = hbcore.limit_cycle(sys, 1.0, hbcore.FourierBasis(30), amplitude=1.5, phase_dof=1)
    assert not bad.success and bad.status == "EQUILIBRIUM"
