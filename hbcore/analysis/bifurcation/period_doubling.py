"""Layer: analysis.  The period doubling of a forced periodic response followed in λ.

Unknowns ``z = (a, Ω)`` on the branch's basis (``ν``), parameter λ::

    R(a, Ω; λ) = 0            (n)   harmonic balance of family(λ)
    σ₂(a, Ω; λ) = 0           (1)   the odd-harmonic block of ∂R₂/∂a₂ singular

**Design: the doubled basis.**  ``R₂`` is harmonic balance of the same system on the basis of
index ``2ν`` with ``2·Nh`` harmonics, on which the orbit is ``a₂ = E a`` (the harmonics of Ω/ν
are the even ones of Ω/(2ν); nothing is lost).  The linearisation of a ``T``-periodic orbit
couples even harmonics only with even ones and odd with odd (a product of a ``T``-periodic
tangent with an odd harmonic is odd), so ``∂R₂/∂a₂`` is block diagonal, and its odd block is the
Hill matrix at the exponent ``s = iΩ/(2ν)`` in real form: it is singular exactly where a Floquet
multiplier of the discretised orbit is ``e^{sT} = −1``.  This keeps the condition real (one
equation, no complex exponent among the unknowns), uses the Jacobian harmonic balance already
assembles (the derivative ``−wᵀ(∂M/∂z)v`` is one directional difference of it,
:class:`~hbcore.orbit.singular.JacobianBlock` with the embedding ``E``), and is the same
discretisation :func:`hbcore.switch_branch` starts the doubled branch on: a period doubling of
the ``ν`` problem is a branch point of the ``2ν`` problem.

Codimension-2 point reported: ``'fold_flip'``, a multiplier +1 on the curve as well (``∂R/∂a``
singular: a sign change of its determinant, :func:`det_root`).
"""

import numpy as np

from ...fourier import FourierBasis
from ...orbit.singular import JacobianBlock, Singular
from ..response import resample_coefficients
from .condition import ForcedCondition, register

__all__ = ["PeriodDoubling", "det_root", "doubling"]


def det_root(M):
    """``sign(det M)·|det M|^(1/k)`` of a (k, k) matrix: continuous, zero where ``M`` is singular,
    free of the under- and overflow of the determinant itself (a test function for Brent)."""
    sign, logdet = np.linalg.slogdet(np.asarray(M))
    return float(sign * np.exp(logdet / max(np.shape(M)[0], 1))) if sign != 0 else 0.0


def doubling(basis, n_dof):
    """``(basis₂, E, odd)``: the doubled basis, the embedding ``u = E y`` of ``y = (a, Ω)`` and
    the indices of the odd harmonics of Ω/(2ν) in ``a₂``."""
    b2 = FourierBasis(2 * basis.n_harmonics, 2 * basis.subharmonic)
    n, n2 = n_dof * basis.n_coef, n_dof * b2.n_coef
    E = np.zeros((n2 + 1, n + 1))
    eye = np.eye(n)
    for j in range(n):
        E[:n2, j] = resample_coefficients(eye[j].reshape(n_dof, basis.n_coef), basis, b2).ravel()
    E[n2, n] = 1.0
    odd = [d * b2.n_coef + 2 * k - 1 + s for d in range(n_dof) for k in range(1, b2.n_freq + 1, 2) for s in (0, 1)]
    return b2, E, np.array(odd, dtype=int)


@register
class PeriodDoubling(ForcedCondition):
    """Period doubling (flip) of a forced periodic response: a multiplier −1."""

    kinds = ("period_doubling",)
    multiplier = -1.0

    def condition(self, setup, z0):
        b2, E, odd = doubling(setup.basis, self.orbit.n_dof)
        self.doubled = setup.forced(b2)
        return Singular(JacobianBlock(self.doubled, odd, odd, embed=E), z0, setup.lam0,
                        name="period doubling: odd block of ∂R₂/∂a₂ singular")

    def test_functions(self):
        def fold_flip(z, lam, tangent, J):
            return det_root(J[:-1, :-1])

        return {"fold_flip": fold_flip}
