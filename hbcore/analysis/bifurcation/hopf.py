"""Layer: analysis.  The Hopf point of an equilibrium followed in λ (:class:`Hopf`).

A Hopf point of :func:`hbcore.find_hopf` was located in the equilibrium's own parameter μ (the
``parameter=`` of ``bifurcation_curve``, as given to ``find_hopf``); the curve frees μ and
follows the point in λ.  Unknowns ``z = (q*, μ, ω)``, parameter λ::

    K q* + Σ w f(wᵀq*, 0) − p₀ = 0          (n_dof)   the equilibrium of the system at (λ, μ)
    Re σ = Im σ = 0                          (2)       A(q*; μ, λ) − iω I singular

with ``A = [[0, I], [−M⁻¹K_t, −M⁻¹C_t]]`` the linearisation (:func:`~hbcore.analysis.equilibria.
linearisation`) and σ the complex bordered test of :class:`~hbcore.orbit.singular.Singular` (its
derivatives by central differences: the matrix is of size 2·n_dof).  Codimension-2 points
reported: ``'bogdanov_takens'`` where ω passes zero (the pair ±iω merges into a double zero;
the curve turns there in λ), ``'fold_hopf'`` where ``det A`` changes sign away from it (a real
eigenvalue through zero beside the imaginary pair).
"""

import numpy as np

from ...fourier import FourierBasis
from ...orbit.constraints import difference
from ...orbit.singular import MatrixFunction, Singular
from ...results import Solution
from ..equilibria import linearisation, static_forces
from .condition import TwoParameterCondition, register
from .period_doubling import det_root

__all__ = ["Hopf"]


class _Equilibria:
    """The static equations over ``y = (q, μ, ω)`` at λ (ω unused): ``n_dof`` rows, ``n_dof + 2`` columns."""

    def __init__(self, systems, n_dof):
        self.systems = systems
        self.n_dof = n_dof

    def residual(self, y, lam):
        return static_forces(self.systems(float(lam), float(y[self.n_dof])), y[:self.n_dof])[0]

    def jacobian(self, y, lam):
        n = self.n_dof
        _, Kt, _ = static_forces(self.systems(float(lam), float(y[n])), y[:n])
        e = np.zeros(y.size)
        e[n] = 1.0
        dmu = difference(lambda t: self.residual(y + t * e, lam), 1e-6 * max(1.0, abs(y[n])))
        return np.column_stack([Kt, dmu, np.zeros(n)])

    def dlam(self, y, lam):
        return difference(lambda t: self.residual(y, lam + t), 1e-6 * max(1.0, abs(lam)))


class _Shifted(MatrixFunction):
    """``A(q; μ, λ) − iω I`` over ``y = (q, μ, ω)``."""

    complex = True

    def __init__(self, systems, n_dof):
        self.systems = systems
        self.n_dof = n_dof

    def matrix(self, y, lam):
        n = self.n_dof
        A = linearisation(self.systems(float(lam), float(y[n])), y[:n])
        return A - 1j * y[n + 1] * np.eye(2 * n)


@register
class Hopf(TwoParameterCondition):
    """Hopf point of an equilibrium: a pair of eigenvalues ``±iω`` of its linearisation."""

    kinds = ("hopf",)

    def branch_unknowns(self, start, basis):
        """``z = (q*, μ, ω)`` from the Hopf point (``basis`` unused: an equilibrium has none)."""
        self.n_dof = np.size(start.equilibrium)
        z0 = np.concatenate([np.asarray(start.equilibrium, dtype=float), [start.lam, start.omega]])
        return _Equilibria(self.systems, self.n_dof), z0

    def condition(self, setup, z0):
        return Singular(_Shifted(self.systems, self.n_dof), z0, setup.lam0, name="hopf: A − iωI singular")

    def read(self, z, lam):
        n = self.n_dof
        coefficients = np.zeros((n, 3))
        coefficients[:, 0] = z[:n]
        return float(z[n + 1]), float(z[n]), coefficients

    def test_functions(self):
        n = self.n_dof

        def bogdanov_takens(z, lam, tangent, J):
            return float(z[n + 1])

        def fold_hopf(z, lam, tangent, J):
            return det_root(linearisation(self.systems(float(lam), float(z[n])), z[:n]))

        return {"bogdanov_takens": bogdanov_takens, "fold_hopf": fold_hopf}

    def solution(self, z, lam):
        """The equilibrium as an orbit of frequency ω (the cycle of zero amplitude born there)."""
        omega, mu, coefficients = self.read(z, lam)
        basis = FourierBasis(1)
        return Solution(omega=abs(omega) or 1.0, coefficients=coefficients, basis=basis, success=True,
                        status="CONVERGED", message=f"the equilibrium at the Hopf point λ = {lam:.12g}, μ = {mu:.12g}",
                        problem=self.point_problem(lam, mu, basis))
