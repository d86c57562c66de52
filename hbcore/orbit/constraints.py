"""Layer: orbit.  Extra equations composed onto a problem: phase, amplitude, arclength.

A *problem* here is the protocol of :mod:`hbcore.continuation`, with one relaxation: it may be
rectangular (fewer equations than unknowns, which is what an unknown frequency or a freed
parameter produces)::

    residual(x, lam) -> ndarray, shape (m,)          R(x, λ)
    jacobian(x, lam) -> ndarray or sparse, (m, n)    ∂R/∂x
    dlam(x, lam)     -> ndarray, shape (m,)          ∂R/∂λ

A *constraint* is the same protocol for a few more equations ``g(x, λ) = 0`` over the same
unknowns.  :func:`extend` stacks them::

    E(x, λ) = [ R(x, λ) ]        ∂E/∂x = [ ∂R/∂x ]        ∂E/∂λ = [ ∂R/∂λ ]
              [ g(x, λ) ]                [ ∂g/∂x ]                [ ∂g/∂λ ]

and the result is again a problem: :func:`hbcore.newton` solves it at fixed λ
(:meth:`Extended.at`), :func:`hbcore.continuation` follows it in λ.  :func:`free_parameter`
turns λ into the last unknown (``z = (x, λ)``), so that an equation *on* λ — a fixed amplitude,
the arclength hyperplane (a :class:`LinearConstraint` with the row ``W t``) — is composed the
same way.  :class:`UnknownFrequency` puts the frequency of an :class:`~hbcore.OrbitProblem`
among the unknowns (``x = (a, ω)``), λ then being a parameter of the system.  Neither Newton nor
the continuation is modified; this module knows nothing about harmonic balance (it imports no
HB module).

Example: a limit cycle is ``extend(UnknownFrequency(R(a, ω)), phase)`` with ``x = (a, ω)``; its
start from a Hopf point is ``extend(free_parameter(...), phase, amplitude)`` with
``z = (a, ω, λ)``; an amplitude constraint with an unknown damping is
:mod:`hbcore.orbit.amplitude`.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse

from .. import _validate
from .problem import OrbitProblem

__all__ = ["Arclength", "Extended", "LinearConstraint", "UnknownFrequency", "difference", "extend", "free_parameter"]

#: What a family raises for a value outside its domain (an ArgumentError is a ValueError).
REFUSALS = (ValueError, ArithmeticError)


def difference(f, h):
    """``f'(0)`` by the central difference ``(f(h) − f(−h))/2h``; one-sided, ``(f(h) − f(0))/h``
    or ``(f(0) − f(−h))/h``, where ``f`` refuses one side (raises a ValueError or an
    ArithmeticError: a family's parameter ``λ ± h`` outside its domain), so that a point at the
    edge of a domain keeps a derivative (to ``O(h)``).  ``f`` returns an array or a scalar."""
    try:
        up = f(h)
    except REFUSALS:
        return (f(0.0) - f(-h)) / h
    try:
        down = f(-h)
    except REFUSALS:
        return (up - f(0.0)) / h
    return (up - down) / (2.0 * h)


def _rows(J):
    return J if scipy.sparse.issparse(J) else np.atleast_2d(np.asarray(J, dtype=float))


@dataclass(frozen=True, eq=False)
class LinearConstraint:
    """``rowᵀ x − value = 0`` (optionally ``+ lam_coefficient·λ``).

    Parameters
    ----------
    row : array_like, shape (n,)
    value : float
    lam_coefficient : float
        Coefficient of ``λ`` in the equation (0: the constraint does not involve λ).
    name : str
    """

    row: np.ndarray
    value: float = 0.0
    lam_coefficient: float = 0.0
    name: str = "linear"

    def __post_init__(self):
        row = _validate.finite_array("row", self.row, ndim=1)
        object.__setattr__(self, "row", row)
        object.__setattr__(self, "value", _validate.finite_float("value", self.value))
        object.__setattr__(self, "lam_coefficient", _validate.finite_float("lam_coefficient", self.lam_coefficient))

    n_equations = 1

    def residual(self, x, lam):
        extra = self.lam_coefficient * lam if self.lam_coefficient else 0.0
        return np.array([self.row @ x - self.value + extra])

    def jacobian(self, x, lam):
        return self.row[None, :]

    def dlam(self, x, lam):
        return np.array([self.lam_coefficient])


def Arclength(point, tangent, ds, weights=None):
    """The pseudo-arclength hyperplane ``⟨t, z − z₀⟩_W − ds = 0`` as a :class:`LinearConstraint`.

    Old spelling kept for this release: the row is ``W t``, the value ``⟨W t, z₀⟩ + ds``.

    Parameters
    ----------
    point, tangent : array_like, shape (n + 1,)
        ``z₀`` and its unit tangent ``t``.
    ds : float
    weights : array_like, shape (n + 1,), optional
        Diagonal of ``W`` (default ones).
    """
    z0 = _validate.finite_array("point", point, ndim=1)
    t = _validate.finite_array("tangent", tangent, shape=z0.shape)
    w = np.ones_like(z0) if weights is None else _validate.finite_array("weights", weights, shape=z0.shape)
    row = w * t
    return LinearConstraint(row, value=float(row @ z0) + _validate.finite_float("ds", ds), name="arclength")


class UnknownFrequency(OrbitProblem):
    """``R(a, ω; λ)`` over ``x = (a, ω)``: an orbit problem in ω with ω among the unknowns.

    ``n`` equations, ``n + 1`` unknowns (the constraints protocol: compose a phase condition).
    ``λ`` is a parameter of the system: ``family(λ)`` is the orbit problem at ``λ``.

    Parameters
    ----------
    problem : OrbitProblem
        The problem at the start value of λ; its own parameter is the frequency ω
        (``residual(a, ω)``, ``dlam(a, ω) = ∂R/∂ω``) and it has ``residual_scale``.
    family : callable or None
        ``λ -> OrbitProblem`` on the same unknowns; ``None``: λ changes nothing.  ``∂R/∂λ`` is
        a central difference (step ``1e-6·max(1, |λ|)``).
    """

    def __init__(self, problem, family=None):
        self.base = problem
        self.family = family
        self.system = problem.system
        self.basis = problem.basis
        self.n_dof = problem.n_dof
        self.n_coef = problem.n_coef
        self.n_unknowns = problem.n_unknowns + 1
        self.scale = problem.residual_scale
        self._cache = {}

    def at(self, lam):
        """The orbit problem at λ (the base problem when there is no family or ``lam`` is None)."""
        if self.family is None or lam is None:
            return self.base
        key = float(lam)
        if key not in self._cache:
            if len(self._cache) > 8:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = self.family(key)
        return self._cache[key]

    def residual(self, x, lam):
        """``R(a, ω; λ)/scale``, shape (n,)."""
        return self.at(lam).residual(x[:-1], x[-1]) / self.scale

    def jacobian(self, x, lam):
        """``[∂R/∂a, ∂R/∂ω]/scale``, dense, shape (n, n + 1)."""
        p = self.at(lam)
        a, om = x[:-1], x[-1]
        p.residual(a, om)  # the protocol: jacobian and dlam reuse this evaluation
        J = p.jacobian(a, om, dense=True)
        return np.hstack([J, p.dlam(a, om)[:, None]]) / self.scale

    def dlam(self, x, lam):
        """``∂R/∂λ/scale`` (central difference, one-sided at the edge of the family's domain:
        :func:`difference`; zeros without a family)."""
        if self.family is None:
            return np.zeros(self.n_unknowns - 1)
        h = 1e-6 * max(1.0, abs(lam))
        return difference(lambda t: self.residual(x, lam + t), h)

    def frequencies(self, x, lam):
        return self.at(lam).frequencies(x[:-1], x[-1])

    def states(self, x, lam, tau):
        return self.at(lam).states(x[:-1], x[-1], tau)

    def __repr__(self):
        return f"<UnknownFrequency {self.system!r}, {self.n_unknowns} unknowns (a, ω)>"


class Extended:
    """A problem with constraints stacked under its equations (see :func:`extend`).

    Attributes
    ----------
    problem : object
        The base problem.
    constraints : tuple
    """

    def __init__(self, problem, constraints):
        for name in ("residual", "jacobian", "dlam"):
            if not callable(getattr(problem, name, None)):
                raise TypeError(f"`problem` must have a callable `{name}(x, lam)`, got {problem!r}.")
        for i, c in enumerate(constraints):
            for name in ("residual", "jacobian", "dlam"):
                if not callable(getattr(c, name, None)):
                    raise TypeError(f"`constraints[{i}]` must have a callable `{name}(x, lam)`, got {c!r}.")
        self.problem = problem
        self.constraints = tuple(constraints)

    def residual(self, x, lam):
        """``E(x, λ)``, shape (m + Σ m_c,)."""
        parts = [np.asarray(self.problem.residual(x, lam), dtype=float)]
        parts += [np.asarray(c.residual(x, lam), dtype=float) for c in self.constraints]
        return np.concatenate(parts)

    def jacobian(self, x, lam):
        """``∂E/∂x`` (dense, or CSR when the base Jacobian is sparse)."""
        blocks = [_rows(self.problem.jacobian(x, lam))] + [_rows(c.jacobian(x, lam)) for c in self.constraints]
        if any(scipy.sparse.issparse(b) for b in blocks):
            return scipy.sparse.vstack(blocks, format="csr")
        return np.vstack(blocks)

    def dlam(self, x, lam):
        """``∂E/∂λ``."""
        parts = [np.asarray(self.problem.dlam(x, lam), dtype=float)]
        parts += [np.asarray(c.dlam(x, lam), dtype=float) for c in self.constraints]
        return np.concatenate(parts)

    def at(self, lam):
        """``(fun, jac)`` at fixed λ, the arguments of :func:`hbcore.newton`."""
        return (lambda x: self.residual(x, lam)), (lambda x: self.jacobian(x, lam))

    def __repr__(self):
        names = ", ".join(getattr(c, "name", type(c).__name__) for c in self.constraints)
        return f"<Extended {self.problem!r} + [{names}]>"


def extend(problem, *constraints):
    """Compose ``constraints`` onto ``problem``: the stacked system of the module docstring.

    Parameters
    ----------
    problem : object
        ``residual``, ``jacobian``, ``dlam`` (shapes (m,), (m, n), (m,)).
    *constraints : objects of the same protocol, shapes (m_c,), (m_c, n), (m_c,)

    Returns
    -------
    Extended
    """
    return Extended(problem, constraints)


class _Freed:
    """``problem`` with λ appended to the unknowns: ``z = (x, λ)``; its own λ is unused."""

    def __init__(self, problem):
        self.problem = problem

    def residual(self, z, lam=None):
        return np.asarray(self.problem.residual(z[:-1], z[-1]), dtype=float)

    def jacobian(self, z, lam=None):
        J = _rows(self.problem.jacobian(z[:-1], z[-1]))
        col = np.asarray(self.problem.dlam(z[:-1], z[-1]), dtype=float)[:, None]
        if scipy.sparse.issparse(J):
            return scipy.sparse.hstack([J, scipy.sparse.csr_matrix(col)], format="csr")
        return np.hstack([J, col])

    def dlam(self, z, lam=None):
        return np.zeros(np.asarray(self.residual(z)).shape)

    def __repr__(self):
        return f"<free_parameter {self.problem!r}>"


def free_parameter(problem):
    """``problem`` with λ as its last unknown: ``residual(z) = R(z[:-1], z[-1])``,
    ``jacobian(z) = [∂R/∂x, ∂R/∂λ]`` (shape (m, n + 1)); the ``lam`` argument is ignored."""
    return _Freed(problem)
