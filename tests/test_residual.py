"""Residual and analytic Jacobian (Eqs. (6b)-(9)) against finite differences and closed forms."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import hbcore

U_LAWS = ["1", "x", "1 + 0.3*x**2", "x**3", "sin(x)", "exp(0.2*x)"]
V_LAWS = ["1", "v", "tanh(v/eps)", "v**3", "v/sqrt(v**2 + eps**2)", "atan(v/eps)"]


@settings(max_examples=40, deadline=None)
@given(
    u=st.sampled_from(U_LAWS),
    v=st.sampled_from(V_LAWS),
    kappa=st.sampled_from([1, 2]),
    mult=st.integers(1, 2),
    nh=st.integers(1, 5),
    n_q=st.integers(0, 3),
    seed=st.integers(0, 2**31 - 1),
    omega=st.floats(0.2, 3.0),
)
def test_jacobian_matches_central_differences(u, v, kappa, mult, nh, n_q, seed, omega):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=2 * n_q + 1) * 0.5
    q[0] += 1.0
    nl = hbcore.Nonlinearity.product(u=u, v=v, q=q, kappa=kappa, params={"eps": 0.4})
    extra = hbcore.Nonlinearity("0.05*x*v*cos(phi) + 0.01*omega*x**2", kappa=kappa)
    nu = kappa * mult
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[nl, extra])
    p = hbcore.HBProblem(system, hbcore.FourierBasis(nh, nu))
    a = rng.normal(size=p.n_unknowns) * 0.6
    r0 = p.residual(a, omega)
    J = p.jacobian(a, omega)
    dO = p.domega(a, omega)
    h = 1e-6
    Jfd = np.empty_like(J)
    for j in range(p.n_unknowns):
        e = np.zeros(p.n_unknowns)
        e[j] = h
        Jfd[:, j] = (p.residual(a + e, omega) - p.residual(a - e, omega)) / (2 * h)
    dfd = (p.residual(a, omega + h) - p.residual(a, omega - h)) / (2 * h)
    scale = 1 + np.abs(J).max()
    assert np.abs(J - Jfd).max() <= 1e-6 * scale
    assert np.abs(dO - dfd).max() <= 1e-6 * (1 + np.abs(dO).max())
    # the cache must not leak state between points
    np.testing.assert_array_equal(p.residual(a, omega), r0)


def test_residual_vanishes_on_linear_closed_form():
    c, k, m = 0.3, 2.0, 1.5
    s = hbcore.System(m, c, k, forcing={"sin": {1: 1.0}, "cos": {2: 0.4}, "const": 0.7})
    b = hbcore.FourierBasis(3)
    p = hbcore.HBProblem(s, b)
    a = p.linear_solution(0.9)
    assert np.abs(p.residual(a, 0.9)).max() < 1e-14
    assert a[0] == pytest.approx(0.7 / k, rel=1e-14)


def test_aliasing_warning_fires_below_bound_only():
    cubic = hbcore.Nonlinearity("0.1*x**3 + 0.2*x*cos(phi)")
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.2}}, nonlinearities=[cubic])
    b = hbcore.FourierBasis(5)
    bound = b.required_samples(3, 1)
    with pytest.warns(hbcore.AliasingWarning, match=str(bound)):
        hbcore.HBProblem(s, hbcore.FourierBasis(5, n_samples=bound - 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hbcore.HBProblem(s, hbcore.FourierBasis(5, n_samples=bound))
    # automatic sample counts are enlarged silently instead
    quintic = hbcore.Nonlinearity("x**9")
    p = hbcore.HBProblem(s.replace(nonlinearities=[quintic]), hbcore.FourierBasis(5))
    assert p.basis.n_samples >= b.required_samples(9)


def test_aft_of_polynomial_law_exact_in_residual():
    """The HB residual of a cubic law equals the exactly convolved one above the bound."""
    cubic = hbcore.Nonlinearity("x**3")
    s = hbcore.System(1.0, 0.0, 0.0, nonlinearities=[cubic])
    b = hbcore.FourierBasis(4, n_samples=hbcore.FourierBasis(4).required_samples(3))
    p = hbcore.HBProblem(s, b)
    a = np.random.default_rng(2).normal(size=b.n_coef)
    r = p.residual(a, 1.0) - p.linear_force(p.unpack(a), 1.0).ravel()
    fine = hbcore.FourierBasis(4, n_samples=4096)
    np.testing.assert_allclose(r, fine.to_frequency(fine.to_time(a) ** 3), rtol=0, atol=1e-13)  # measured 1.1e-14


def test_one_dof_hot_paths_equal_the_matrix_forms():
    """The residual's velocity row (one gather of the swapped pairs) and the one-DOF ∂R_lin/∂Ω
    (two scalars instead of 1×1 matrix products) against the forms they replace."""
    law = hbcore.Nonlinearity.product(u="1 + 0.3*x**2", v="tanh(v/eps)", q="0.6", params={"eps": 0.05})
    s = hbcore.System(1.3, 0.17, 2.0, forcing={"sin": {1: 1.0}, "cos": {3: 0.2}}, nonlinearities=[law])
    b = hbcore.FourierBasis(7)
    p = hbcore.HBProblem(s, b)
    a = np.random.default_rng(3).normal(size=p.n_unknowns) * 0.7
    omega = 1.37
    A = a.reshape(1, -1)
    dA = b.differentiate(A)
    np.testing.assert_array_equal(p._linear_residual_domega(A, omega),
                                  s.damping @ dA + 2.0 * omega * (s.mass @ b.differentiate(dA)))
    # the residual by the AFT written out: linear part, forcing, law at x(τ), x'(τ) = Ω·(Da)(τ)
    x, v = b.to_time(a), omega * b.to_time(b.differentiate(a))
    f = (1 + 0.3 * x**2) * 0.6 * np.tanh(v / 0.05)
    r = p.linear_jacobian(omega) @ a - p.forcing.ravel() + b.to_frequency(f)
    assert np.abs(p.residual(a, omega) - r).max() <= 3e-16 * np.abs(r).max()  # measured 2.6e-17 relative
