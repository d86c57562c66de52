"""Layer: orbit.  :class:`OrbitProblem`, the one contract every discretisation of an orbit meets.

A discretisation turns "a (quasi-)periodic orbit of ``M q'' + C q' + K q + Σ w f = p(τ)``" into
finitely many unknowns ``x`` and as many equations ``R(x, λ) = 0`` in one scalar parameter
``λ``.  Harmonic balance (:class:`hbcore.orbit.harmonic.HBProblem`, unknowns the Fourier
coefficients), the torus (:class:`hbcore.orbit.torus.QuasiPeriodicProblem`) and shooting on the
event-driven flow (:class:`hbcore.orbit.shooting.ShootingProblem`, unknowns the state
``y0 = (q(0), q'(0))``) implement it; a problem family in another parameter
(:class:`hbcore.orbit.family.ResponseFamily`) does too.

The first three methods are the problem protocol of :mod:`hbcore.newton` and
:mod:`hbcore.continuation` (which stay generic: they see only these three), so an
``OrbitProblem`` is solved, continued and composed with constraints
(:func:`hbcore.orbit.constraints.extend`) as it is.
"""

import abc

import numpy as np

__all__ = ["OrbitProblem"]


class OrbitProblem(abc.ABC):
    """Base class and contract of a discretised periodic (or quasi-periodic) orbit.

    Contract for implementers (``n`` unknowns, ``λ`` the parameter named :attr:`parameter`):

    1. :meth:`residual` ``(x, lam) -> (n,)``, :meth:`jacobian` ``(x, lam) -> (n, n)`` (ndarray
       or ``scipy.sparse``) and :meth:`dlam` ``(x, lam) -> (n,)``, ``∂R/∂λ``: the protocol of
       :func:`hbcore.continuation`.  A cache keyed on ``(x, lam)`` may let ``jacobian`` and
       ``dlam`` reuse the evaluation of ``residual`` at the same point (Newton calls them in
       that order).
    2. :meth:`frequencies` ``(x, lam) -> tuple of float``: the base angular frequencies of the
       orbit (one for a periodic orbit, two on a torus).
    3. :meth:`period` ``(x, lam) -> float``: the period of the orbit (``inf`` on a torus).
    4. :meth:`states` ``(x, lam, tau) -> (q, dq)``, each of shape (n_dof, m): the displacements
       and velocities at the times ``tau`` (shape (m,)) — what time-domain stability methods
       (monodromy, saltation) and plots need of any discretisation.
    5. :meth:`at` ``(lam) -> OrbitProblem``: the problem whose system is the one at parameter
       value ``lam`` (itself when ``λ`` is an argument of the residual only, as the frequency
       of harmonic balance is).

    Attributes every implementation sets: ``system`` (:class:`hbcore.System`), ``n_dof`` and
    ``parameter`` (the name of ``λ``; ``'omega'`` unless said otherwise).
    """

    #: Name of the parameter ``λ`` of :meth:`residual` (``'omega'``: the excitation frequency).
    parameter = "omega"

    @abc.abstractmethod
    def residual(self, x, lam):
        """``R(x, λ)``, shape (n,)."""

    @abc.abstractmethod
    def jacobian(self, x, lam):
        """``∂R/∂x``, shape (n, n): ndarray or ``scipy.sparse``."""

    @abc.abstractmethod
    def dlam(self, x, lam):
        """``∂R/∂λ``, shape (n,)."""

    @abc.abstractmethod
    def frequencies(self, x, lam):
        """Base angular frequencies of the orbit, a tuple of floats."""

    def period(self, x, lam):
        """Period ``2π/ω`` of a periodic orbit (this default: one base frequency; ``inf`` for more)."""
        w = self.frequencies(x, lam)
        return 2.0 * np.pi / w[0] if len(w) == 1 else np.inf

    @abc.abstractmethod
    def states(self, x, lam, tau):
        """``(q, dq)``, each (n_dof, m), at the times ``tau`` (m,)."""

    def at(self, lam):
        """The problem of the system at parameter value ``lam`` (this default: ``self``)."""
        return self

    def newton_pair(self, lam):
        """``(fun, jac)`` of the equations at fixed ``λ``: the arguments of :func:`hbcore.newton`."""
        return (lambda x: self.residual(x, lam)), (lambda x: self.jacobian(x, lam))
