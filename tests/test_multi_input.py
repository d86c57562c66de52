"""Elements with several inputs (MultiInputElement): assembly, ∂R/∂Ω, stability, bad input.

The element is a radial law in the plane, f(p, v) = k·|p|²·p + c·|p|²·v: a cubic radial spring
and a radius-dependent damper, which no pair of one-input elements can express (it couples both
coordinates).
"""

import numpy as np
import pytest

import hbcore


class Radial(hbcore.MultiInputElement):
    def __init__(self, directions, k=0.5, c=0.05):
        self.directions = self.check_directions(directions, 2)
        self.k, self.c = k, c

    def evaluate_inputs(self, X, V, grid):
        r2 = X[0] ** 2 + X[1] ** 2
        f = self.k * r2 * X + self.c * r2 * V
        eye = np.eye(2)[:, :, None]
        d_x = self.k * (r2 * eye + 2 * np.einsum("ik,jk->ijk", X, X)) + 2 * self.c * np.einsum("ik,jk->ijk", V, X)
        d_v = self.c * r2 * eye
        return hbcore.MultiInputForces(force=f, d_x=d_x, d_v=np.broadcast_to(d_v, (2, 2, X.shape[1])).copy())


def _system(W=None, n=3):
    W = np.array([[1.0, 0.0], [-1.0, 0.5], [0.0, 1.0]]) if W is None else W
    M = np.diag([1.0, 1.5, 0.8])
    K = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    return hbcore.System(mass=M, damping=0.05 * K, stiffness=K, forcing={"cos": {1: np.array([0.3, 0.0, 0.0])},
                                                                        "sin": {1: np.array([0.0, 0.0, 0.2])}},
                         nonlinearities=[Radial(W)])


@pytest.mark.parametrize("sparse", [False, True])
def test_jacobian_and_domega_match_finite_differences(sparse):
    system = _system()
    basis = hbcore.FourierBasis(4, n_samples=64)
    p = hbcore.HBProblem(system, basis, sparse=sparse)
    sol = hbcore.solve(system, 1.2, basis)
    assert sol.success
    a = sol.coefficients.ravel() + 1e-2 * np.random.default_rng(3).standard_normal(sol.coefficients.size)
    J = p.jacobian(a, 1.2, dense=True)
    fd = np.empty_like(J)
    for j in range(a.size):
        e = np.zeros(a.size)
        e[j] = 1e-7
        fd[:, j] = (p.residual(a + e, 1.2) - p.residual(a - e, 1.2)) / 2e-7
    assert np.max(np.abs(J - fd)) < 1e-10 * np.max(np.abs(J))  # measured 7.8e-12 relative
    dO = (p.residual(a, 1.2 + 1e-6) - p.residual(a, 1.2 - 1e-6)) / 2e-6
    assert np.max(np.abs(p.domega(a, 1.2) - dO)) < 2e-9 * np.max(np.abs(dO))  # measured 1.5e-10 relative


def test_same_as_two_equivalent_one_input_laws_when_decoupled():
    """With c = 0 and k·|p|²p restricted to one input it is a cubic spring: compare with Nonlinearity."""
    class OneAxis(Radial):
        def evaluate_inputs(self, X, V, grid):
            f = np.zeros_like(X)
            f[0] = self.k * X[0] ** 3
            d_x = np.zeros((2, 2, X.shape[1]))
            d_x[0, 0] = 3 * self.k * X[0] ** 2
            return hbcore.MultiInputForces(force=f, d_x=d_x)

    W = np.array([[1.0, 0.0], [-1.0, 0.5], [0.0, 1.0]])
    multi = _system().replace(nonlinearities=[OneAxis(W)])
    single = _system().replace(nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=W[:, 0])])
    basis = hbcore.FourierBasis(5, n_samples=64)
    a = hbcore.solve(multi, 1.1, basis)
    b = hbcore.solve(single, 1.1, basis)
    assert a.success and b.success
    assert np.max(np.abs(a.coefficients - b.coefficients)) < 1e-12
    assert a.dissipated_energy() == pytest.approx(b.dissipated_energy(), abs=1e-12)


def test_hill_and_monodromy_agree():
    system = _system()
    basis = hbcore.FourierBasis(8, n_samples=128)
    sol = hbcore.solve(system, 1.2, basis)
    mu_h = np.sort(np.abs(hbcore.floquet(sol.problem, sol.coefficients.ravel(), 1.2, method="hill").multipliers))
    mu_m = np.sort(np.abs(hbcore.floquet(sol.problem, sol.coefficients.ravel(), 1.2, method="monodromy").multipliers))
    assert np.max(np.abs(mu_h - mu_m)) < 1.5e-11  # measured 1.5e-12


def test_direction_matrix_of_the_wrong_shape_is_named():
    with pytest.raises(hbcore.DeclarationError, match=r"directions.*\(3, m\)"):
        _system(W=np.ones((2, 2)))
    with pytest.raises(hbcore.DeclarationError, match=r"shape \(n_dof, 2\)"):
        Radial(np.ones((3, 3)))
    with pytest.raises(hbcore.DeclarationError, match="evaluate_inputs"):
        Radial(np.ones((3, 2))).evaluate(np.zeros(4), np.zeros(4), None)
