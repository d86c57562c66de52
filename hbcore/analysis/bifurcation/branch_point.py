"""Layer: analysis.  The branch point of a forced periodic response followed in λ.

A branch point (pitchfork, transcritical: a multiplier +1 where the branch does not turn) is
where ``G(y) = R(a, Ω; λ)`` has a Jacobian ``G_y = [∂R/∂a, ∂R/∂Ω]`` of rank ``n − 1``: ``∂R/∂a``
singular **and** ``∂R/∂Ω`` in its range.  Generically that is codimension 2 in (Ω, λ); under a
symmetry (a symmetric 2-DOF Duffing, a rotor) it persists along a curve.  The extended system
of MATCONT and BifurcationKit, with the unfolding unknown ``b`` (zero at a branch point; it lets
Newton converge where the symmetry is only approximate) and the left null vector ``ψ``::

    G(y) + b ψ = 0            (n)
    G_yᵀ ψ = 0                (n + 1)
    ψᵀψ − 1 = 0               (1)

over ``z = (y, b, ψ)`` (``2n + 2`` unknowns) in λ.  Its Jacobian needs ``∂(G_yᵀψ)/∂y``, the
Hessian of ``ψᵀG``: the layer has no second derivatives, so it is a central difference of
``G_yᵀψ`` per coordinate of ``y`` (two Jacobians each; ``∂/∂λ`` two more).  ``curve.extra['b']``
is the unfolding per point (≈ 0 on a true branch-point curve).
"""

import numpy as np
import scipy.linalg

from ...orbit.constraints import difference

from .condition import DefiningCondition, register

__all__ = ["BranchPoint"]


class _Head:
    """``G`` over the leading ``y`` of ``z``."""

    def __init__(self, orbit, n):
        self.orbit, self.n = orbit, n

    def residual(self, z, lam):
        return self.orbit.residual(z[:self.n + 1], lam)

    def dlam(self, z, lam):
        return self.orbit.dlam(z[:self.n + 1], lam)


class _Extended:
    """The branch-point system of the module docstring over ``z = (y, b, ψ)``."""

    def __init__(self, orbit, n):
        self.orbit = orbit
        self.n = n  # equations of G; y has n + 1 entries
        self.problem = _Head(orbit, n)  # the orbit's own equations, for the driver's start checks

    def _split(self, z):
        n = self.n
        return z[:n + 1], float(z[n + 1]), z[n + 2:]

    def residual(self, z, lam):
        y, b, psi = self._split(z)
        G = self.orbit.residual(y, lam)
        Gy = self.orbit.jacobian(y, lam)
        return np.concatenate([G + b * psi, Gy.T @ psi, [psi @ psi - 1.0]])

    def jacobian(self, z, lam):
        y, b, psi = self._split(z)
        n = self.n
        Gy = self.orbit.jacobian(y, lam)
        H = np.empty((n + 1, n + 1))
        for k in range(n + 1):
            h = 1e-6 * max(1.0, abs(y[k]))
            e = np.zeros(n + 1)
            e[k] = h
            H[:, k] = (self.orbit.jacobian(y + e, lam) - self.orbit.jacobian(y - e, lam)).T @ psi / (2 * h)
        J = np.zeros((2 * n + 2, 2 * n + 2))
        J[:n, :n + 1] = Gy
        J[:n, n + 1] = psi
        J[:n, n + 2:] = b * np.eye(n)
        J[n:2 * n + 1, :n + 1] = 0.5 * (H + H.T)  # the Hessian of ψᵀG is symmetric
        J[n:2 * n + 1, n + 2:] = Gy.T
        J[2 * n + 1, n + 2:] = 2.0 * psi
        return J

    def dlam(self, z, lam):
        y, _, psi = self._split(z)
        dGy = difference(lambda t: self.orbit.jacobian(y, lam + t), 1e-6 * max(1.0, abs(lam)))
        return np.concatenate([self.orbit.dlam(y, lam), dGy.T @ psi, [0.0]])


@register
class BranchPoint(DefiningCondition):
    """Branch point (pitchfork, transcritical) of a forced periodic response."""

    kinds = ("branch_point",)
    multiplier = 1.0

    def build(self, setup):
        self.orbit = setup.forced()
        self.n = n = self.orbit.n_unknowns - 1
        start = setup.start
        y0 = np.append(np.asarray(start.coefficients, dtype=float).ravel(), float(start.omega))
        U, _, _ = scipy.linalg.svd(self.orbit.jacobian(y0, setup.lam0))
        return _Extended(self.orbit, n), np.concatenate([y0, [0.0], U[:, -1]])

    def read(self, z, lam):
        n = self.n
        return float(z[n]), float(z[n]), z[:n].reshape(self.orbit.n_dof, self.orbit.n_coef)

    def extra(self, z, lam):
        return {"b": float(z[self.n + 1])}
