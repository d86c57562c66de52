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
    np.testing.assert_allclose(b.to_time(a), direct, rtol=0, atol=2e-13)  # measured 2.2e-14
    np.testing.assert_allclose(b.to_frequency(b.to_time(a)), a, rtol=0, atol=3e-15)  # measured 3.3e-16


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
    np.testing.assert_allclose(P @ a, b.to_frequency(g * b.to_time(a)), rtol=0, atol=1e-15 * (1 + np.abs(g).sum()))  # 7e-16


@pytest.mark.parametrize("degree", [2, 3, 5])
def test_aft_of_polynomial_exact_above_bound(degree):
    b0 = hbcore.FourierBasis(6)
    K = b0.required_samples(degree)
    b = hbcore.FourierBasis(6, n_samples=K)
    a = np.random.default_rng(degree).normal(size=b.n_coef) * 0.5
    exact = _exact_power(b, a, degree)
    np.testing.assert_allclose(b.to_frequency(b.to_time(a) ** degree), exact, rtol=0, atol=1e-13)  # measured 1.4e-14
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


# ------------------------------------------------------- transform paths chosen once per basis
@pytest.mark.parametrize("nh,nu,k", [(10, 1, None), (3, 2, 13), (31, 1, None), (7, 1, 128), (7, 1, 129),
                                     (50, 1, None)])
def test_dense_dft_path_agrees_with_the_fft_to_1e13(nh, nu, k):
    """Small K: samples by a dense real DFT matrix (hbcore.fourier.DENSE_DFT_MAX_SAMPLES), on the
    documented side of the crossover; against scipy's inverse FFT and the series summed directly."""
    import scipy.fft

    from hbcore.fourier import DENSE_DFT_MAX_SAMPLES

    b = hbcore.FourierBasis(nh, nu, k)
    assert b._dense == (b.n_samples <= DENSE_DFT_MAX_SAMPLES)
    rng = np.random.default_rng(nh + 100 * nu)
    a = rng.normal(size=(3, b.n_coef))
    x = b.to_time(a)
    scale = np.abs(a).sum()
    np.testing.assert_allclose(x, b.evaluate(a, b.phases()), rtol=0, atol=1e-13 * scale)
    spec = np.zeros((3, b.n_samples // 2 + 1), dtype=complex)
    spec[:, 0] = a[:, 0]
    spec[:, 1:b.n_freq + 1] = 0.5 * (a[:, 2::2] - 1j * a[:, 1::2])
    fft = scipy.fft.irfft(spec * b.n_samples, n=b.n_samples, axis=-1)
    np.testing.assert_allclose(x, fft, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(b.to_frequency(x), a, rtol=0, atol=1e-13)


def test_analysis_keeps_constant_samples_exact():
    """The analysis half is an FFT at every K: constant samples have exactly zero harmonics, so
    a fully stuck friction orbit keeps its exactly singular Jacobian (Newton: SINGULAR, and
    hbcore.solve returns the defined member of the continuum)."""
    for nh in (3, 10, 20, 31, 50):
        b = hbcore.FourierBasis(nh)
        c = b.to_frequency(np.full(b.n_samples, 0.7))
        assert c[0] == 0.7 and not np.any(c[1:])
        assert np.array_equal(b.product_matrix(np.ones(b.n_samples)), np.eye(b.n_coef))


def test_dense_and_fft_paths_solve_to_the_same_answer():
    """A Duffing oscillator, alias-free at both K: the dense-DFT basis (K = 128) and the FFT basis
    (K = 256) give the same harmonic-balance solution to rounding."""
    duff = hbcore.Nonlinearity("0.5*x**3")
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[duff])
    small, large = hbcore.FourierBasis(20, n_samples=128), hbcore.FourierBasis(20, n_samples=256)
    assert small._dense and not large._dense
    a, b = (hbcore.solve(system, 0.8, basis) for basis in (small, large))
    assert a.success and b.success
    np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=0, atol=1e-12)


@pytest.mark.parametrize("nh,nu,k", [(10, 1, None), (6, 2, 25), (20, 1, None), (21, 1, None), (50, 1, None)])
def test_product_matrix_sum_against_the_definition(nh, nu, k):
    """Σ P_t(g_t)·Π^s_t·diag(c_t), by the full gather tables (n_coef <= PM_TABLE_MAX_COEF) or the
    O(H) strided form above, against columns to_frequency(g·to_time(e_j)) and the explicit sum."""
    from hbcore.fourier import PM_TABLE_MAX_COEF

    b = hbcore.FourierBasis(nh, nu, k)
    assert (b._pm_full is not None) == (b.n_coef <= PM_TABLE_MAX_COEF)
    rng = np.random.default_rng(nh)
    g = rng.normal(size=(3, b.n_samples))
    E = np.eye(b.n_coef)
    P = np.stack([b.to_frequency(gi * b.to_time(E)).T for gi in g])  # the definition
    np.testing.assert_allclose(b.product_matrix(g), P, rtol=0, atol=1e-14 * np.abs(g).max())
    perm = np.arange(b.n_coef)
    perm[1::2] += 1
    perm[2::2] -= 1
    c = rng.normal(size=(2, b.n_coef))
    got = b.product_matrix_sum(b.half_spectrum(g), (False, True, False), (c[0], c[1], None))
    want = P[0] * c[0] + P[1][:, perm] * c[1] + P[2]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    one = b.product_matrix_sum(b.half_spectrum(g[1:2]), (True,), (c[1],))
    np.testing.assert_allclose(one, P[1][:, perm] * c[1], rtol=0, atol=1e-13 * np.abs(want).max())


@pytest.mark.parametrize("nh,nu,k", [(10, 1, None), (3, 2, 13), (50, 1, None), (40, 1, 250)])
def test_transforms_equal_scipy_fft_bit_for_bit(nh, nu, k):
    """The residual's transforms call scipy's pocketfft kernels without ``scipy.fft``'s dispatch
    (hbcore.fourier._bare_pocketfft): the same kernels, so the same bits as scipy.fft.rfft/irfft,
    on contiguous, strided and reversed float arrays; other inputs (lists) take the public function."""
    import scipy.fft

    b = hbcore.FourierBasis(nh, nu, k)
    rng = np.random.default_rng(nh)
    x = rng.normal(size=(4, b.n_samples))
    for arr in (x, x[::2], x[:, ::-1], x[0], np.asfortranarray(x), x[None]):
        assert np.array_equal(b.half_spectrum(arr), scipy.fft.rfft(arr, axis=-1).view(float))
    assert np.array_equal(b.half_spectrum(x[0].tolist()), scipy.fft.rfft(x[0]).view(float))
    raw = np.zeros(8 * b.n_samples + 1, dtype=np.uint8)
    misaligned = np.frombuffer(raw.data, dtype=float, count=b.n_samples, offset=1)
    misaligned[...] = x[1]
    for arr in (misaligned, x[1].astype(">f8")):  # the public function converts these
        assert np.array_equal(b.half_spectrum(arr), scipy.fft.rfft(x[1]).view(float))
    a = rng.normal(size=(3, b.n_coef))
    if not b._dense:  # the synthesis is an inverse real FFT of the scaled half-spectrum
        spec = np.zeros((3, b.n_samples // 2 + 1), dtype=complex)
        spec[:, 0] = a[:, 0] * b.n_samples
        spec[:, 1:b.n_freq + 1] = 0.5 * b.n_samples * (a[:, 2::2] - 1j * a[:, 1::2])
        assert np.array_equal(b.to_time(a), scipy.fft.irfft(spec, n=b.n_samples, axis=-1))


def test_transforms_fall_back_to_scipy_fft(monkeypatch):
    """Without the private kernels (another scipy layout) the public functions are used."""
    import builtins

    from hbcore import fourier as F

    real_import = builtins.__import__

    def no_kernels(name, *args, **kwargs):
        if name.startswith("scipy.fft._pocketfft"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_kernels)
    rfft, irfft = F._bare_pocketfft()
    assert rfft.__name__ == "public_rfft" and irfft.__name__ == "public_irfft"
    x = np.random.default_rng(0).normal(size=(2, 64))
    np.testing.assert_array_equal(rfft(x), np.fft.rfft(x))
    np.testing.assert_allclose(irfft(rfft(x), 64), x, rtol=0, atol=1e-15)
