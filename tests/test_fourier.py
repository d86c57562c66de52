"""Fourier basis: layout, AFT round trips, the product (Jacobian) matrix, aliasing bound."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import hbcore
from hbcore.fourier import default_n_samples


def _exact_power(basis, a, p):
    """Coefficients of x(ψ)**p computed exactly in the frequency domain (complex convolution)."""
    H = basis.n_freq
    X = np.zeros(2 * H + 1, dtype=complex)  # index m + H for m = -H..H
    X[H] = a[0]
    X[H + 1:] = 0.5 * (a[2::2] - 1j * a[1::2])
    X[:H] = np.conj(X[H + 1:][::-1])
    Y = X.copy()
    for _ in range(p - 1):
        Y = np.convolve(Y, X)
    c = (Y.size - 1) // 2
    out = np.empty(basis.n_coef)
    out[0] = Y[c].real
    out[1::2] = -2 * Y[c + 1:c + H + 1].imag
    out[2::2] = 2 * Y[c + 1:c + H + 1].real
    return out


@pytest.mark.parametrize("nh,nu", [(1, 1), (5, 1), (4, 2), (3, 3)])
def test_layout_matches_eq4(nh, nu):
    b = hbcore.FourierBasis(nh, nu)
    rng = np.random.default_rng(nh * 10 + nu)
    a = rng.normal(size=b.n_coef)
    omega = 0.7
    tau = b.time_samples(omega)
    direct = a[0] + sum(
        a[2 * n - 1] * np.sin(n / nu * omega * tau) + a[2 * n] * np.cos(n / nu * omega * tau)
        for n in range(1, nh * nu + 1)
    )
    assert b.n_coef == 2 * nh * nu + 1
    np.testing.assert_allclose(b.to_time(a), direct, atol=1e-12)
    np.testing.assert_allclose(b.to_frequency(b.to_time(a)), a, atol=1e-12)


def test_derivative_matrix_is_d_d_omega_tau():
    b = hbcore.FourierBasis(3, 2)
    a = np.random.default_rng(0).normal(size=b.n_coef)
    omega = 1.3
    tau = b.time_samples(omega)
    h = 1e-6
    phase = omega * tau / b.subharmonic
    fd = (b.evaluate(a, phase + h / b.subharmonic) - b.evaluate(a, phase - h / b.subharmonic)) / (2 * h)
    np.testing.assert_allclose(b.to_time(b.derivative_matrix() @ a), fd[0] if fd.ndim > 1 else fd, atol=1e-8)
    # D is the paper's block diag([0, -n/ν; n/ν, 0]) on (sin, cos) pairs
    D = b.derivative_matrix()
    assert D[1, 2] == -1 / 2 and D[2, 1] == 1 / 2
    np.testing.assert_allclose(D @ a, b.differentiate(a))


@settings(max_examples=30, deadline=None)
@given(nh=st.integers(1, 8), nu=st.integers(1, 3), seed=st.integers(0, 2**31 - 1))
def test_product_matrix_is_exact_derivative_of_aft(nh, nu, seed):
    b = hbcore.FourierBasis(nh, nu)
    rng = np.random.default_rng(seed)
    a = rng.normal(size=b.n_coef)
    g = rng.normal(size=b.n_samples)
    P = b.product_matrix(g)
    np.testing.assert_allclose(P @ a, b.to_frequency(g * b.to_time(a)), atol=1e-12 * (1 + np.abs(g).sum()))


@pytest.mark.parametrize("degree", [2, 3, 5])
def test_aft_of_polynomial_exact_above_bound(degree):
    b0 = hbcore.FourierBasis(6)
    K = b0.required_samples(degree)
    b = hbcore.FourierBasis(6, n_samples=K)
    a = np.random.default_rng(degree).normal(size=b.n_coef) * 0.5
    exact = _exact_power(b, a, degree)
    np.testing.assert_allclose(b.to_frequency(b.to_time(a) ** degree), exact, atol=1e-12)
    # one sample below the bound the top harmonic aliases: the error is no longer round-off
    bad = hbcore.FourierBasis(6, n_samples=K - 1)
    err = np.abs(bad.to_frequency(bad.to_time(a) ** degree) - exact).max()
    assert err > 1e-8


def test_default_samples_are_safe_for_cubic():
    for H in (1, 10, 50, 100):
        b = hbcore.FourierBasis(H)
        assert b.n_samples == default_n_samples(H) >= b.required_samples(3)


def test_parseval_rms():
    b = hbcore.FourierBasis(7)
    a = np.random.default_rng(3).normal(size=b.n_coef)
    x = b.to_time(a)
    assert b.rms(a) == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-13)
    assert b.rms(a, include_mean=False) == pytest.approx(np.std(x), rel=1e-13)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"n_harmonics": 0}, "n_harmonics"),
        ({"n_harmonics": -3}, "n_harmonics"),
        ({"n_harmonics": 2.5}, "n_harmonics"),
        ({"n_harmonics": 5, "subharmonic": 0}, "subharmonic"),
        ({"n_harmonics": 5, "subharmonic": 1.5}, "subharmonic"),
        ({"n_harmonics": 5, "n_samples": 10}, "n_samples"),
        ({"n_harmonics": float("nan")}, "n_harmonics"),
    ],
)
def test_bad_basis_names_argument(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=f"`{name}`"):
        hbcore.FourierBasis(**kwargs)
