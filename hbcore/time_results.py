"""Layer: results.  The result of time integration: :class:`TimeSolution` (:func:`hbcore.simulate`).

A periodic steady state found by integrating the equations of motion (or by shooting on them)
rather than by harmonic balance: samples of the last period and their Fourier coefficients,
with the measures of :class:`~hbcore.Solution` (the conventions of :mod:`hbcore.results`, which
re-exports it).
"""

from dataclasses import dataclass, field

import numpy as np

from .curves import alias, as_measure as _as_measure
from .status import NOT_AN_ANSWER, Status, hold_iterate, store_status

__all__ = ["TimeSolution"]


@dataclass(frozen=True)
class TimeSolution:
    """A periodic steady state found by time integration (:func:`hbcore.simulate`).

    The measures have the same meaning and shapes as in :class:`Solution`; ``coefficients``
    are the Fourier coefficients of the integrated orbit on ``basis``.  A periodic orbit is an
    answer (status ``'PERIODIC'``, or ``'UNSTABLE'``: periodic, but not the steady state an
    integration settles on); otherwise (``'MAX_PERIODS'``, ``'SINGULAR'``) ``x``, ``v`` and
    ``coefficients`` are NaN, so every measure is, and the last period integrated is kept as
    ``last_period`` = ``(x, v)`` and ``last_iterate`` (its coefficients).

    Attributes
    ----------
    omega : float
    tau, x, v : ndarray
        Samples over the last period: ``tau`` (m,), ``x`` and ``v`` (n_dof, m).
    state0 : ndarray, shape (2·n_dof,)
        ``(q, q')`` at the start of the last period.
    period_change : float
        ``max|state(T) − state(0)|`` of the last period, the periodicity error.
    n_periods : int
        Periods integrated in total.
    nfev : int
        Right-hand-side evaluations of the integration (``n_fev``, the spelling of every result).
    monodromy : ndarray, shape (2·n_dof, 2·n_dof) or None
        The monodromy matrix when it was requested or used for shooting.
    multipliers : ndarray of complex, shape (2·n_dof,) or None
        Floquet multipliers of the final orbit (decreasing modulus); ``status`` is
        ``'UNSTABLE'`` when one lies outside the unit circle.
    """

    omega: float
    coefficients: np.ndarray
    basis: object
    tau: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    state0: np.ndarray = field(repr=False)
    success: bool = False
    status: Status = ""  # a PointStatus ("" until set)
    message: str = ""
    period_change: float = float("nan")
    n_periods: int = 0
    nfev: int = 0
    time: float = 0.0
    method: str = ""
    monodromy: np.ndarray = field(default=None, repr=False)
    multipliers: np.ndarray = field(default=None, repr=False, compare=False)
    last_iterate: np.ndarray = field(default=None, repr=False, compare=False)
    last_period: tuple = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.status:  # '' = not set by the caller
            store_status(self)
        if not self.periodic:
            if self.last_period is None:
                object.__setattr__(self, "last_period", (np.asarray(self.x, dtype=float), np.asarray(self.v, dtype=float)))
            object.__setattr__(self, "x", np.full(np.shape(self.x), np.nan))
            object.__setattr__(self, "v", np.full(np.shape(self.v), np.nan))
        hold_iterate(self, self.periodic)

    @property
    def periodic(self):
        """Is the result a periodic orbit (an answer: ``success``, or ``status`` ``'PERIODIC'``/``'UNSTABLE'``)?"""
        return bool(self.success) or self.status in ("PERIODIC", "UNSTABLE")

    n_fev = alias("nfev", "Right-hand-side evaluations (``nfev``; ``n_fev`` is the spelling on every result).")
    converged = alias("success", "Alias of ``success``.")

    @property
    def rms(self):
        """RMS over the last period, mean included (from the samples)."""
        return _as_measure(np.sqrt(np.mean(self.x**2, axis=-1)))

    @property
    def rms_ac(self):
        """RMS over the last period with the mean removed."""
        xm = self.x - self.x.mean(axis=-1, keepdims=True)
        return _as_measure(np.sqrt(np.mean(xm**2, axis=-1)))

    @property
    def mean(self):
        """Mean displacement over the last period."""
        return _as_measure(self.x.mean(axis=-1))

    @property
    def amplitudes(self):
        """Harmonic amplitudes of the integrated orbit on ``basis``."""
        amp = self.basis.amplitudes(self.coefficients)
        return amp[0] if amp.shape[0] == 1 else amp

    @property
    def max_displacement(self):
        """``max |x(τ)|`` over the last period."""
        return _as_measure(np.max(np.abs(self.x), axis=-1))

    def __repr__(self):
        if not self.periodic:
            return (f"<TimeSolution Ω={self.omega:.6g} ({self.method}): NOT periodic ({self.status}), "
                    f"change/period={self.period_change:.2e} after {self.n_periods} periods: {NOT_AN_ANSWER} "
                    "(and `last_period`)>")
        state = "periodic" if self.success else f"periodic but {self.status}"
        return (
            f"<TimeSolution Ω={self.omega:.6g} ({self.method}): {state}, change/period={self.period_change:.2e}, "
            f"rms={np.array2string(np.atleast_1d(self.rms), precision=6)}, {self.n_periods} periods>"
        )
