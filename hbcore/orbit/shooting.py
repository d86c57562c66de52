"""Layer: orbit.  Shooting on the event-driven flow, :class:`ShootingProblem`.

The unknowns are the state ``y0 = (q(0), q'(0))`` (and the internal states of elements with
memory), the residual that of the period map:

    R(y0) = φ_T(y0) − y0,        ∂R/∂y0 = Φ(T) − I,

``φ_T`` one period of :class:`hbcore.orbit.flow.PeriodFlow`, the event-driven (Filippov) integration of
the vector field :class:`hbcore.orbit.hybrid.HybridSystem`, ``Φ(T)`` its monodromy matrix with the
saltation matrices of every switch.
"""

import numpy as np

from .flow import PeriodFlow
from .problem import OrbitProblem

__all__ = ["PeriodFlow", "ShootingProblem", "orbit_multipliers", "shooting_problem"]


class ShootingProblem(OrbitProblem):
    """``R(y0) = φ_T(y0) − y0`` of one :class:`PeriodFlow`: an :class:`~hbcore.OrbitProblem`.

    The frequency is that of the flow's :class:`~hbcore.orbit.hybrid.HybridSystem` (fixed: ``λ``,
    the ``lam`` argument, is accepted and ignored; :meth:`dlam` is not defined).  One integration
    serves the residual, the Jacobian and :meth:`states` at the same ``y0``.  Internal states that
    stick the whole period (free within an interval) are held: their Jacobian rows are unit rows.

    Parameters
    ----------
    flow : PeriodFlow
    """

    def __init__(self, flow):
        self.flow = flow
        self.system = flow.h.system
        self.n_dof = flow.h.n
        self._key = None
        self._rec = None

    def run(self, y0):
        """The recorded period from ``y0`` (dense segments, events), cached for the last ``y0``."""
        y0 = np.asarray(y0, dtype=float)
        key = y0.tobytes()
        if key != self._key:
            self._key, self._rec = None, self.flow.run(y0, record=True)
            self._key = key
        return self._rec

    def residual(self, x, lam=None):
        """``φ_T(y0) − y0``, shape (dim,); NaN where the integration fails."""
        x = np.asarray(x, dtype=float)
        try:
            return self.run(x)["y"] - x
        except (RuntimeError, FloatingPointError, np.linalg.LinAlgError):
            return np.full(x.shape, np.nan)

    def jacobian(self, x, lam=None):
        """``Φ(T) − I``, shape (dim, dim), with unit rows for the held internal states."""
        rec = self.run(x)
        J = rec["Phi"] - np.eye(np.size(x))
        # A slider that sticks the whole period keeps its position (s(T) = s(0) for every s in an
        # interval: a continuum, multiplier 1, a zero row of Φ − I).  Pin it: the unit row makes
        # the Newton step leave it where it is (its residual is zero), the other unknowns solve.
        held = rec.get("stuck_states")
        if held is not None and held.size:
            J[held] = 0.0
            J[held, held] = 1.0
        return J

    def dlam(self, x, lam=None):
        raise NotImplementedError("the shooting problem is posed at the flow's fixed frequency: no ∂R/∂Ω")

    def frequencies(self, x, lam=None):
        """``(Ω/ν,)`` of the flow's system."""
        h = self.flow.h
        return (h.omega / h.subharmonic,)

    def period(self, x, lam=None):
        """The period ``2πν/Ω`` integrated."""
        return self.flow.h.period

    def states(self, x, lam, tau):
        """``(q, q')``, each (n_dof, m), at ``tau`` (m,) along the period integrated from ``x``."""
        n = self.n_dof
        y = self.flow.sample(self.run(x)["segments"], np.asarray(tau, dtype=float))
        return y[:n], y[n:2 * n]


def orbit_multipliers(monodromy):
    """Eigenvalues of a monodromy matrix, sorted by decreasing modulus (ties by argument)."""
    mu = np.linalg.eigvals(np.asarray(monodromy, dtype=float)).astype(complex)
    order = np.lexsort((np.angle(mu), -np.round(np.abs(mu), 12)))
    return mu[order]


def shooting_problem(flow):
    """``(fun, jac)`` of :class:`ShootingProblem` for :func:`hbcore.newton`; ``fun.run(y0)`` is the
    recorded period (the converged orbit)."""
    problem = ShootingProblem(flow)
    fun, jac = problem.newton_pair(None)
    fun.run = problem.run
    return fun, jac
