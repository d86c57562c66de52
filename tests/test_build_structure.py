"""HBProblem's build-time structure of the linear Jacobian (issue 11: no dense Kronecker products).

The structured construction must give exactly the matrix of Eq. (7),
``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)``, formed here independently with ``numpy.kron``
and the basis' own dense differentiator.
"""

import numpy as np
import pytest

import hbcore
from hbcore.residual import HBProblem, _kron_nonzeros


def _kron_reference(system, basis, omega):
    D = basis.derivative_matrix()
    nc = basis.n_coef
    return (np.kron(system.stiffness, np.eye(nc)) + omega * np.kron(system.damping, D)
            + omega**2 * np.kron(system.mass, D @ D))


@pytest.mark.parametrize("n_dof, nh, nu", [(1, 6, 1), (3, 9, 2), (4, 25, 1)])
def test_linear_jacobian_equals_kronecker_form(n_dof, nh, nu):
    rng = np.random.default_rng(n_dof + nh)
    M = np.eye(n_dof) + 0.1 * rng.normal(size=(n_dof, n_dof))
    C = 0.2 * rng.normal(size=(n_dof, n_dof))
    K = rng.normal(size=(n_dof, n_dof))
    if n_dof > 1:  # structural zeros in different places of the three factors
        K[0, -1] = 0.0
        C[-1, 0] = 0.0
        M[1, 0] = 0.0
    system = hbcore.System(M, C, K, forcing={"sin": {1: np.eye(n_dof)[0]}})
    basis = hbcore.FourierBasis(nh, subharmonic=nu)
    for sparse in (False, True):
        prob = HBProblem(system, basis, sparse=sparse)
        for omega in (0.3, 1.7):
            J = prob.linear_jacobian(omega, dense=True)
            ref = _kron_reference(system, basis, omega)
            np.testing.assert_allclose(J, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_kron_nonzeros_matches_flatnonzero_bit_for_bit():
    rng = np.random.default_rng(3)
    basis = hbcore.FourierBasis(7)
    nc = basis.n_coef
    D = basis.derivative_matrix()
    D2 = np.diag(D @ D).copy()  # zero at the constant
    A = [rng.normal(size=(3, 3)) for _ in range(3)]
    A[0][0, 2] = A[1][2, 0] = A[2][1, 1] = 0.0
    full = [np.kron(A[0], np.eye(nc)), np.kron(A[1], D), np.kron(A[2], np.diag(D2))]
    nz_ref = np.flatnonzero((full[0] != 0) | (full[1] != 0) | (full[2] != 0))
    nz, vals = _kron_nonzeros(A, (np.ones(nc), D, D2), 3 * nc)
    np.testing.assert_array_equal(nz, nz_ref)
    for v, f in zip(vals, full):
        np.testing.assert_array_equal(v, f.ravel()[nz_ref])
    # at most 3 entries a row per DOF pair (I, D, D² patterns): the structure is really sparse
    assert nz.size <= 3 * 9 * nc


def test_problems_of_equal_bases_share_their_structure_and_equal_a_fresh_build():
    """The derivative matrix and the Kronecker structure are built once per (basis, patterns) and
    shared read-only (issue 22): a second problem on an equal basis and other matrix values of the
    same patterns is the problem built with empty caches, bit for bit."""
    from hbcore.orbit import harmonic, harmonic_linear

    rng = np.random.default_rng(7)
    n_dof = 3

    def system(seed):
        r = np.random.default_rng(seed)
        K = 2.0 * np.eye(n_dof) + 0.3 * r.normal(size=(n_dof, n_dof))
        K[0, -1] = 0.0  # a structural zero: the pattern is part of the structure's key
        return hbcore.System(mass=np.eye(n_dof), damping=0.05 * np.eye(n_dof), stiffness=K,
                             forcing={"cos": {1: np.ones(n_dof)}},
                             nonlinearities=[hbcore.Nonlinearity("0.3*x**3", direction=[1.0, 0.0, 0.0])])

    first = HBProblem(system(1), hbcore.FourierBasis(6))
    second = HBProblem(system(2), hbcore.FourierBasis(6))
    assert second._D is first._D and second._kron_structure is first._kron_structure
    harmonic.basis_operators.cache_clear()
    harmonic_linear._STRUCTURES.clear()
    fresh = HBProblem(system(2), hbcore.FourierBasis(6))
    assert fresh._D is not first._D and fresh._kron_structure is not first._kron_structure
    a = 0.1 * rng.normal(size=second.n_unknowns)
    for omega in (0.7, 1.3):
        assert np.array_equal(second.residual(a, omega), fresh.residual(a, omega))
        assert np.array_equal(second.jacobian(a, omega), fresh.jacobian(a, omega))
        assert np.array_equal(second.domega(a, omega), fresh.domega(a, omega))
    assert np.array_equal(second._lin_nz, fresh._lin_nz)
    # ... and the shared structure is the Kronecker form (the reference above)
    assert np.allclose(second.jacobian(np.zeros(second.n_unknowns), 1.3),
                       _kron_reference(second.system, second.basis, 1.3), rtol=0, atol=1e-13)


def test_problems_built_in_threads_share_the_structures_and_equal_serial_builds():
    """Problems built concurrently in threads, on more patterns than the structure cache keeps (its
    eviction runs while other threads read it), have the linear Jacobians of serial builds, bit for
    bit."""
    from concurrent.futures import ThreadPoolExecutor

    from hbcore.orbit import harmonic_linear

    n_dof = 3
    cases = [(seed, zero) for seed in range(3) for zero in range(n_dof * n_dof)]  # 27 > 8 kept

    def build(case):
        seed, zero = case
        K = 2.0 * np.eye(n_dof) + 0.3 * np.random.default_rng(seed).normal(size=(n_dof, n_dof))
        K.flat[zero] = 0.0 if zero % (n_dof + 1) else K.flat[zero]  # off-diagonal zeros: other patterns
        system = hbcore.System(mass=np.eye(n_dof), damping=0.05 * np.eye(n_dof), stiffness=K,
                               forcing={"cos": {1: np.ones(n_dof)}})
        return HBProblem(system, hbcore.FourierBasis(4)).jacobian(np.zeros(n_dof * 9), 1.1)

    serial = [build(c) for c in cases]
    harmonic_linear._STRUCTURES.clear()
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(build, cases * 4))
    assert len(harmonic_linear._STRUCTURES) <= harmonic_linear._STRUCTURES_KEPT
    for i, J in enumerate(threaded):
        assert np.array_equal(J, serial[i % len(cases)])
