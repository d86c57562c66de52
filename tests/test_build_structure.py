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
