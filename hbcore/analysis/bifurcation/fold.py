"""Layer: analysis.  The fold of a forced periodic response followed in λ (:class:`Fold`).

Unknowns ``z = (a, Ω)``, parameter λ::

    R(a, Ω; λ) = 0            (n)   the harmonic-balance equations of family(λ)
    σ(a, Ω; λ) = 0            (1)   ∂R/∂a singular (the bordered test of hbcore.orbit.singular)

A fold of the branch in Ω is a Floquet multiplier +1 of the (discretised) orbit with the curve
turning back in Ω; ``σ`` vanishes exactly where ``∂R/∂a`` is singular, its gradient is
``−wᵀ(∂J/∂z)v`` from one directional difference of the Jacobian.  Where the fold curve turns in
λ both folds of the hysteresis meet: ``wᵀR_Ω Ω̇ + wᵀR_λ λ̇ = 0`` along the curve, so ``λ̇ = 0``
forces ``Ω̇ = 0`` and the turning point is a **cusp** of the curve in the (λ, Ω) plane, the end
of the hysteresis.  A branch point (``R_Ω`` in the range of ``∂R/∂a``) makes ``σ = 0`` too, with
the bordered system of the continuation singular: the curve then stops with its points.
"""

import numpy as np

from ...orbit.singular import JacobianBlock, Singular
from .condition import ForcedCondition, register

__all__ = ["Fold"]


@register
class Fold(ForcedCondition):
    """Fold (limit point) of a forced periodic response: ``∂R/∂a`` singular."""

    kinds = ("fold",)
    multiplier = 1.0

    def condition(self, setup, z0):
        n = self.orbit.n_unknowns - 1
        return Singular(JacobianBlock(self.orbit, np.arange(n), np.arange(n)), z0, setup.lam0,
                        name="fold: ∂R/∂a singular")

    def turning(self):
        return "cusp"
