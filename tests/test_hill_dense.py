"""Hill's dense solver and the pieces of the selection rule written for speed (issue 22), against
the definitions they replace: numpy.linalg.eig, the centroids of the complex harmonics, unit
factors, and the warm starts' extrapolation along a branch."""

import numpy as np
import pytest

import hbcore
from hbcore.stability import Hill
from hbcore.stability.hill import complex_harmonics
from hbcore.stability import hill_dense, hill_nearest


def _duffing_point(nh=5):
    system = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.3}},
                           nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    sol = hbcore.solve(system, 1.1, hbcore.FourierBasis(nh))
    return sol.problem, sol.coefficients.ravel(), 1.1


def test_eig_is_numpys_eig_bit_for_bit():
    problem, a, omega = _duffing_point()
    J, J1, J2 = Hill().matrices(problem, a, omega)
    n = J.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-J, -J1]])
    rng = np.random.default_rng(3)
    for M in (A, rng.standard_normal((9, 9)), np.diag([1.0, 2.0, 3.0])):  # complex, random, all real
        s, V = hill_dense._eig(M)
        s0, V0 = np.linalg.eig(M)
        assert np.array_equal(s, s0.astype(complex)) and np.array_equal(V, V0.astype(complex))


def test_eig_without_numpys_private_ufunc_is_the_public_function(monkeypatch):
    """The private ufunc is taken only when its probe answers as numpy.linalg.eig; without it
    (a numpy that drops or changes it) _eig is the public function, real results included."""
    if hill_dense._private_eig() is None:  # pragma: no cover - this numpy's private eig differs
        pytest.skip("numpy's private eig ufunc differs here: the public path is the only one")
    monkeypatch.setattr(hill_dense, "_umath_linalg", None)
    M = np.diag([1.0, 2.0, 3.0])
    s, V = hill_dense._eig(M)
    assert s.dtype == float and np.array_equal(s, [1.0, 2.0, 3.0]) and np.array_equal(V, np.eye(3))


def test_eig_of_a_non_finite_matrix_raises_as_numpy():
    M = np.eye(3)
    M[1, 2] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        hill_dense._eig(M)


def test_centroids_are_those_of_the_complex_harmonics():
    rng = np.random.default_rng(7)
    H, n_dof, k = 6, 2, 5
    basis = hbcore.FourierBasis(H)
    P = rng.standard_normal((k, n_dof, 2 * H + 1)) + 1j * rng.standard_normal((k, n_dof, 2 * H + 1))
    P[0] = P[0].real  # a real factor: centroid 0 exactly
    C = complex_harmonics(P, basis)
    w = np.sum(np.abs(C) ** 2, axis=1)
    idx = np.arange(-H, H + 1)
    cent0 = (w @ idx) / w.sum(axis=1)
    spread0 = np.sqrt((w @ idx ** 2) / w.sum(axis=1))
    cent, spread = hill_nearest.centroids(P, H)
    # measured 2.8e-16 and 8.9e-16
    assert np.max(np.abs(cent - cent0)) < 2e-15 and np.max(np.abs(spread - spread0)) < 8e-15
    assert cent[0] == 0.0


def test_dense_analyse_returns_the_unit_factors_of_its_eigenpairs():
    problem, a, omega = _duffing_point()
    full = Hill(spectrum="full")
    fl = full.analyse(problem, a, omega)
    s, P = full.eigen(problem, a, omega)  # unit factors
    for x, p in zip(fl.raw_exponents, fl.modes.reshape(len(fl.raw_exponents), -1)):
        j = int(np.argmin(np.abs(s - x)))
        assert s[j] == x  # the same eigenvalue, bit for bit
        assert abs(np.linalg.norm(p) - 1.0) < 1e-15 and np.max(np.abs(p - P[j])) < 1e-15
    assert np.allclose(fl.multipliers, np.exp(fl.exponents * fl.period), rtol=0, atol=1e-14)


def test_warm_starts_extrapolate_a_quadratic_exactly():
    # three points on a line in (a, Ω), the copies quadratic in the distance along it: the
    # extrapolation to a fourth point is exact up to rounding (measured 1.0e-15 on s, 6.1e-14 on p)
    class Key:  # a weakly referenceable stand-in for a problem
        pass

    key = Key()
    rng = np.random.default_rng(11)
    z0, e = rng.standard_normal(6), rng.standard_normal(6) * 0.01
    s_of = lambda t: (-0.05 + 1.0j) + (0.02 + 0.1j) * t - (0.03 - 0.01j) * t * t  # noqa: E731
    p0, p1, p2 = (rng.standard_normal(4) + 1j * rng.standard_normal(4) for _ in range(3))
    p_of = lambda t: p0 + p1 * t + p2 * t * t  # noqa: E731
    ts = (0.0, 0.8, 1.7)  # unequal steps
    hill_nearest._WARM[key] = [(z0 + t * e, np.array([s_of(t)]), p_of(t)[None, :]) for t in ts]
    t = 2.9
    (s, p), = hill_nearest.warm_starts(key, z0 + t * e, 4)
    assert abs(s - s_of(t)) < 1e-14 and np.max(np.abs(p - p_of(t))) < 5e-13
