"""Newton's line-search depth (``Newton(max_backtracks='auto')``, issue 11 at high harmonic counts).

From ``DEEP_LINE_SEARCH_UNKNOWNS`` unknowns the Armijo search may halve ``DEEP_BACKTRACKS`` times
instead of 8: steps of 2⁻¹⁰ … 2⁻²⁰ that a semi-smooth law needs there are found instead of an
uphill full step.  Below the threshold the iterates are those of ``max_backtracks=8``.
"""

import numpy as np
import pytest

import hbcore
from hbcore.newton import DEEP_LINE_SEARCH_UNKNOWNS
from hbcore.errors import ArgumentError, ArgumentTypeError


def _arctan(n, x0=1000.0):
    """``atan(x) = 0`` componentwise from ``x0``: the full Newton step overshoots by ~x0², and only a
    step below ``2x0 / ((1 + x0²) atan x0)`` (1.3e-3 at x0 = 1000, i.e. 10 halvings) decreases |R|."""

    def fun(x):
        return np.arctan(x)

    def jac(x):
        with np.errstate(over="ignore"):  # the diverging comparison run reaches |x| ~ 1e160
            return np.diag(1.0 / (1.0 + x**2))

    return fun, jac, np.full(n, x0)


def test_auto_depth_converges_where_eight_halvings_diverge():
    n = DEEP_LINE_SEARCH_UNKNOWNS
    fun, jac, x0 = _arctan(n)
    opts = hbcore.Newton(linear_solver="lu")
    deep = hbcore.newton(fun, x0, jac=jac, options=opts)
    assert deep.success and np.abs(deep.x).max() < 1e-10
    # the first accepted step is the first halving below the bound: 2^-10 (x = 1000 - 1533.0)
    t = 2.0**-10
    assert np.allclose(deep.step_norms[0], t * (1 + 1000.0**2) * np.arctan(1000.0), rtol=1e-12)
    shallow = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lu", max_backtracks=8))
    assert not shallow.success  # the uphill full step throws the iterate to -1.6e6 and beyond
    # an explicit depth is honoured whatever the size, and below the threshold 'auto' is 8
    explicit = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lu", max_backtracks=30))
    np.testing.assert_array_equal(explicit.x, deep.x)
    assert opts.backtracks(n) == 30 and opts.backtracks(n - 1) == 8 and hbcore.Newton(max_backtracks=3).backtracks(n) == 3
    fun_s, jac_s, x0_s = _arctan(n - 1)
    below = hbcore.newton(fun_s, x0_s, jac=jac_s, options=opts)
    ref8 = hbcore.newton(fun_s, x0_s, jac=jac_s, options=hbcore.Newton(linear_solver="lu", max_backtracks=8))
    assert not below.success and below.n_iter == ref8.n_iter and below.n_fev == ref8.n_fev


def test_below_the_threshold_auto_gives_the_iterates_of_eight_halvings():
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model

    system = model.torsional_oscillator(0.1, zeta=0.07, friction="exact")
    basis = hbcore.FourierBasis(100)
    om = 0.35 + 0.01 * np.arange(4)
    auto = hbcore.frequency_response(system, om, basis)
    eight = hbcore.frequency_response(system, om, basis, newton=hbcore.Newton(max_backtracks=8))
    assert auto.success and eight.success
    np.testing.assert_array_equal(auto.iterations, eight.iterations)
    np.testing.assert_array_equal(auto.coefficients, eight.coefficients)


@pytest.mark.parametrize("bad, kind", [(-1, ArgumentError), (2.5, ArgumentError), ("deep", ArgumentError),
                                       (True, ArgumentTypeError), (None, ArgumentTypeError)])
def test_bad_max_backtracks_is_refused_naming_what_is_allowed(bad, kind):
    with pytest.raises(kind, match=r"`max_backtracks` must be an integer >= 0 or 'auto', got"):
        hbcore.Newton(max_backtracks=bad)


@pytest.mark.slow
def test_warm_nh1000_friction_point_fewer_steps_same_state_as_eight_halvings_and_the_oracle():
    """The Nh = 1000 point of docs/benchmarks.md section 5 (N = 0.1, Ω = 0.35 -> 0.36, warm)."""
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model, reference

    system = model.torsional_oscillator(0.1, zeta=0.07, friction="exact")
    basis = hbcore.FourierBasis(1000)
    first = hbcore.solve(system, 0.35, basis)
    assert first.success
    deep = hbcore.solve(system, 0.36, basis, x0=first, newton=hbcore.Newton(max_iter=300))
    eight = hbcore.solve(system, 0.36, basis, x0=first, newton=hbcore.Newton(max_iter=300, max_backtracks=8))
    assert deep.success and eight.success
    assert deep.n_iter < eight.n_iter  # measured 34 and 49
    # the exact law is piecewise linear: both reach the same root
    assert np.abs(deep.coefficients - eight.coefficients).max() < 1e-10
    ref = reference.solve_periodic(0.36, 0.1, zeta=0.07).theta_rms
    assert abs(deep.rms - ref) < 3e-3 * ref
