"""Unilateral gap (one-sided contact spring), exact and regularised::

        x          g
     ──▶ ●·········|▓▓▓▓ wall, stiffness k        f = k·(x − g)₊ = k·max(x − g, 0)

``UnilateralGap`` is the exact law (a kink at ``x = g``, force continuous: ``∂f/∂x = k·[x > g]``);
:func:`regularized_gap` replaces ``max(z, 0)`` by ``(z + sqrt(z² + ε²))/2`` through the
symbolic path (error at most ``k·ε/2``, at ``z = 0``; ``ε`` is the homotopy parameter of the
sweeps' retries).
"""

import numpy as np

import hbcore

from .jenkins import _direction, _positive

__all__ = ["UnilateralGap", "regularized_gap"]


class UnilateralGap(hbcore.Element):
    """Exact unilateral spring ``f = k·max(x − g, 0)``.

    Parameters
    ----------
    stiffness : float
        ``k > 0``.
    gap : float
        ``g`` (finite; negative: an interference).
    direction : array_like, optional
    """

    def __init__(self, stiffness, gap, *, direction=None, name=None):
        self.stiffness = _positive("stiffness", stiffness)
        try:
            self.gap = float(gap)
        except (TypeError, ValueError):
            raise hbcore.DeclarationError(f"`gap` must be a finite number, got {gap!r}.") from None
        if not np.isfinite(self.gap):
            raise hbcore.DeclarationError(f"`gap` must be a finite number, got {gap!r}.")
        self.direction = _direction(direction)
        self.name = name or "gap"

    def evaluate(self, x, v, grid, balance=None):
        x = np.asarray(x, dtype=float)
        contact = x > self.gap
        return hbcore.ElementForces(force=self.stiffness * np.where(contact, x - self.gap, 0.0),
                                    d_x=self.stiffness * contact)

    def __repr__(self):
        return f"<UnilateralGap k={self.stiffness} g={self.gap}>"


def regularized_gap(stiffness, gap, *, eps=1e-3, direction=None):
    """Smooth unilateral spring ``k·((x − g) + sqrt((x − g)² + ε²))/2`` (a ``hbcore.Nonlinearity``)."""
    k = _positive("stiffness", stiffness)
    e = _positive("eps", eps)
    return hbcore.Nonlinearity("k*((x - g) + sqrt((x - g)**2 + eps**2))/2",
                               params={"k": k, "g": float(gap), "eps": e}, direction=direction,
                               name="regularized_gap")
