"""Layer: analysis.  The fold of a branch of limit cycles followed in λ (:class:`CycleFold`).

A fold of a :class:`~hbcore.CycleBranch` (``continue_limit_cycle`` in its parameter μ, the
``parameter=`` of ``bifurcation_curve``) frees μ.  Unknowns ``z = (a, ω, μ)``, parameter λ::

    R(a, ω; λ, μ) = 0          (n)   harmonic balance of the autonomous system at (λ, μ)
    a_{0,1}^{sin} = 0          (1)   the sine phase of continue_limit_cycle
    σ = 0                      (1)   ∂[R; phase]/∂(a, ω) singular

the cycle problem's own Jacobian, regular along the branch but at its folds (where the
non-trivial multiplier passing +1 meets the trivial one), its derivative one directional
difference of the Jacobian of ``G = [R; phase]`` over ``(a, ω, μ)``
(:class:`~hbcore.orbit.singular.JacobianBlock`); ``∂R/∂μ`` and ``∂R/∂λ`` are central differences.
"""

import numpy as np

from ...orbit.constraints import difference
from ...orbit.family import SystemProblems
from ...orbit.harmonic import HBProblem
from ...orbit.singular import JacobianBlock, Singular
from ...results import Solution
from .condition import TwoParameterCondition, register

__all__ = ["CycleFold"]


class _Cycles:
    """``G(u; λ) = [R(a, ω; λ, μ)/scale; a_{0,1}^{sin}]`` over ``u = (a, ω, μ)``."""

    #: ∂σ/∂λ by a directional difference of dlam (the problems at λ ± h it builds anyway) rather
    #: than Jacobians at λ ± h (whose ∂R/∂μ column would build four more); the curve has no
    #: special point located by its tangent's λ component but its turning points
    directional_dlam = True

    def __init__(self, systems, basis, n):
        self.systems, self.basis, self.n = systems, basis, n
        # a step asks for the same (λ, μ) and (λ ± h, μ), (λ, μ ± h) again; each new problem is
        # built on the last one's structure
        self._problem = SystemProblems(self.systems, self.basis, size=64)

    def _r(self, u, lam, mu=None):
        p = self._problem(float(lam), float(u[-1] if mu is None else mu))
        return p.residual(u[:self.n], u[self.n]) / p.residual_scale

    def residual(self, u, lam):
        return np.append(self._r(u, lam), u[1])

    def jacobian(self, u, lam):
        n, mu = self.n, float(u[-1])
        p = self._problem(float(lam), mu)
        a, om = u[:n], float(u[n])
        p.residual(a, om)
        dmu = difference(lambda t: self._r(u, lam, mu + t), 1e-6 * max(1.0, abs(mu)))
        top = np.column_stack([p.jacobian(a, om, dense=True) / p.residual_scale, p.domega(a, om) / p.residual_scale, dmu])
        phase = np.zeros(n + 2)
        phase[1] = 1.0
        return np.vstack([top, phase])

    def dlam(self, u, lam):
        return np.append(difference(lambda t: self._r(u, lam + t), 1e-6 * max(1.0, abs(lam))), 0.0)


@register
class CycleFold(TwoParameterCondition):
    """Fold of limit cycles: ``∂[R; phase]/∂(a, ω)`` singular."""

    kinds = ("cycle_fold",)

    def branch_unknowns(self, start, basis):
        self.n_dof, nc = np.shape(start.coefficients)
        self.n = self.n_dof * nc
        self.cycles = _Cycles(self.systems, basis, self.n)
        return self.cycles, np.concatenate([np.asarray(start.coefficients, dtype=float).ravel(), [start.omega, start.value]])

    def condition(self, setup, z0):
        block = np.arange(self.n + 1)
        return Singular(JacobianBlock(self.cycles, block, block), z0, setup.lam0,
                        name="cycle fold: ∂[R; phase]/∂(a, ω) singular")

    def read(self, z, lam):
        return float(z[self.n]), float(z[self.n + 1]), z[:self.n].reshape(self.n_dof, -1)

    def solution(self, z, lam):
        omega, mu, coefficients = self.read(z, lam)
        basis = self.setup.basis
        return Solution(omega=omega, coefficients=np.array(coefficients), basis=basis, success=True,
                        status="CONVERGED", message=f"the fold of cycles at λ = {lam:.12g}, μ = {mu:.12g}",
                        problem=self.point_problem(lam, mu, basis))
