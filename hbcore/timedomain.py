"""Layer: analysis.  The same declared system integrated with ``scipy.integrate.solve_ivp``.

``simulate`` integrates ``M q'' + C q' + K q + Σ w f(wᵀq, wᵀq', τ) = p(τ)`` until the state
repeats after one response period ``T = 2πν/Ω``, and reports the same measures as a harmonic
balance :class:`~hbcore.Solution` (rms with and without the mean, harmonics on a basis), so that
any HBM result can be checked against Runge-Kutta as in the paper.

Two ways to the steady state:

* ``steady_state='shooting'`` (default): a few transient periods, then :func:`hbcore.newton` on
  the period map ``y0 -> y(T)`` of the periodic-orbit layer (:mod:`hbcore.orbit`,
  :mod:`hbcore.hybrid`) with the exact monodromy matrix from the variational equations
  ``Φ' = A(τ)Φ``; quadratic convergence, a handful of periods even for light damping.
* ``steady_state='integrate'``: plain period-by-period integration until
  ``max|y(T) − y(0)| <= tol`` (slow when damping is light; the classical approach).

Either way the Floquet multipliers of the orbit found are returned, and an orbit with a
multiplier outside the unit circle is reported as ``'UNSTABLE'`` — a periodic solution, never
"the steady state" (shooting converges to unstable orbits as readily as to stable ones).
Elements without a local time-domain law that declare their switching (``Element.events()``,
e.g. exact Coulomb friction) are integrated event by event; so are elements with internal state
that declare a hybrid law (:class:`hbcore.StatefulLaw`, a Jenkins slider): the state of the
integration is then ``(q, q', s)``, the sliders' positions ``s`` starting from rest.  Memoryless
elements with several inputs (:class:`hbcore.MultiInputElement`, radial rub) act as
``W f(Wᵀq, Wᵀq', τ)``.
"""

import logging
import time

import numpy as np

from . import _validate
from .errors import ArgumentError, ArgumentTypeError, DeclarationError
from .fourier import FourierBasis
from .orbit.hybrid import HybridSystem
from .orbit.shooting import PeriodFlow
from .newton import Newton, newton as _newton
from .orbit.shooting import orbit_multipliers, shooting_problem
from .time_results import TimeSolution
from .system import System

__all__ = ["simulate", "TimeDomainModel"]

logger = logging.getLogger(__name__)


class TimeDomainModel:
    """First-order form ``y' = F(τ, y)`` of a smooth system at one frequency, with its Jacobian.

    A thin view of :class:`hbcore.orbit.hybrid.HybridSystem` (``laws='declared'``), the vector
    field :func:`simulate` integrates, for systems whose elements all have a pointwise
    time-domain law (no switching, no internal state).  Kept for this release; new code uses
    the hybrid system (or :func:`simulate`) directly.

    Parameters
    ----------
    system : System
    omega : float
    subharmonic : int
    """

    def __init__(self, system, omega, subharmonic=1):
        self.hybrid = HybridSystem(system, omega, subharmonic, laws="declared")
        if self.hybrid.switching or self.hybrid.stateful:
            raise DeclarationError(
                "TimeDomainModel needs pointwise element laws f(x, x', τ); this system has switching or "
                "stateful elements: use hbcore.simulate (event-driven) instead."
            )
        self.system, self.omega, self.subharmonic = self.hybrid.system, float(omega), int(subharmonic)
        self.n = system.n_dof

    @property
    def period(self):
        """Response period ``2πν/Ω``."""
        return self.hybrid.period

    def forcing(self, tau):
        """Forcing vector ``p(τ)``, shape (n_dof,)."""
        return self.hybrid.forcing(tau)

    def rhs(self, tau, y):
        """``y' = F(τ, y)`` with ``y = (q, q')``, shape (2·n_dof,)."""
        return self.hybrid.field(tau, np.asarray(y, dtype=float), ())

    def jac(self, tau, y):
        """``∂F/∂y``, shape (2n, 2n)."""
        return self.hybrid.evaluate(tau, np.asarray(y, dtype=float), (), jac=True)[2]

    def rhs_variational(self, tau, z):
        """State and variational equations ``Φ' = (∂F/∂y) Φ`` stacked: z = (y, vec Φ)."""
        m = 2 * self.n
        y = z[:m]
        Phi = z[m:].reshape(m, m)
        return np.concatenate([self.rhs(tau, y), (self.jac(tau, y) @ Phi).ravel()])


#: Most periods of the fastest linear mode one response period may span (the integrator takes
#: tens of steps per oscillation, so Ω → 0 would otherwise run for hours or for ever).
MAX_OSCILLATIONS_PER_PERIOD = 1e5


def _check_time_scales(model, omega):
    K = np.asarray(model.K.toarray() if hasattr(model.K, "toarray") else model.K, dtype=float)
    C = np.asarray(model.C.toarray() if hasattr(model.C, "toarray") else model.C, dtype=float)
    # Row-sum (Gershgorin) bounds of the fastest rates: cheap, and never below the true ones.
    rate = max(np.sqrt(np.max(np.sum(np.abs(model.Minv @ K), axis=1))),
               np.max(np.sum(np.abs(model.Minv @ C), axis=1)))
    cycles = model.period * rate / (2.0 * np.pi)
    if cycles > MAX_OSCILLATIONS_PER_PERIOD:
        raise ArgumentError(
            f"`omega` = {omega!r} is too slow to integrate: one response period 2πν/Ω = {model.period:.3g} "
            f"spans about {cycles:.2g} oscillations of the fastest linear mode (allowed: "
            f"{MAX_OSCILLATIONS_PER_PERIOD:g}). Use harmonic balance (hbcore.solve) at this Ω."
        )


class _OutOfTime(Exception):
    """``simulate``'s wall-time budget ran out during shooting (caught there)."""


def _verdict(status, final_change, mu, *, tol, stability_tol, max_time, max_periods, n_periods):
    """``(status, message, periodic, unstable)`` of a simulation that ended with ``status``."""
    periodic = status == "PERIODIC" and final_change <= 10 * tol
    largest = float(np.max(np.abs(mu)))
    unstable = periodic and largest > 1.0 + stability_tol
    if unstable:
        status = "UNSTABLE"
        message = (f"unstable periodic orbit (largest |μ| = {largest:.6g} > 1): a periodic solution, not the steady "
                   "state: integration from nearby states leaves it (start elsewhere, or steady_state='integrate').")
    elif periodic:
        message = f"stable periodic steady state found (period-to-period change below `tol`, largest |μ| = {largest:.4g})"
    elif status == "MAX_TIME":
        message = (f"no periodic steady state within `max_time`={max_time:g} s ({n_periods} periods "
                   f"integrated, last change {final_change:.2e} > tol={tol:g}); raise the budget or start nearer.")
    else:
        message = (f"no periodic steady state within `max_periods`={max_periods} (last change {final_change:.2e} > "
                   f"tol={tol:g}); the response may be quasi-periodic, chaotic or of another period (try `subharmonic`).")
    return status, message, periodic, unstable


def simulate(system, omega, *, subharmonic=1, method="LSODA", rtol=1e-10, atol=1e-12, tol=1e-9,
             steady_state="shooting", max_periods=2000, transient_periods=3, x0=None,
             n_harmonics=50, n_points=None, monodromy=False, stability_tol=1e-6, max_time=None):
    """Periodic steady state by time integration (``scipy.integrate.solve_ivp``).

    Parameters
    ----------
    system : System
    omega : float
    subharmonic : int
        The response period is ``2π·subharmonic/Ω``.
    method : {'LSODA', 'RK45', 'DOP853', 'Radau', 'BDF'}
        ``solve_ivp`` integrator.  The default LSODA switches between Adams and BDF by itself:
        regularised friction (``tanh(v/ε)`` with small ε) is stiff near ``v = 0``, where the
        explicit DOP853 needs ~10x more right-hand-side calls; for smooth laws all agree.
    rtol, atol : float
        Integrator tolerances.
    tol : float
        Periodicity tolerance on ``max|y(T) − y(0)|``.
    steady_state : {'shooting', 'integrate'}
        See the module docstring.
    max_periods : int
        Cap on integrated periods.
    transient_periods : int
        Plain periods before shooting starts.
    x0 : array_like, shape (2·n_dof,) or (2·n_dof + n_states,), optional
        Initial ``(q, q')`` (default zero), optionally followed by the internal states of the
        stateful elements (default: each law's ``rest_state()``).
    n_harmonics : int
        Harmonics of the returned ``coefficients``.
    n_points : int, optional
        Samples of the last period (default ``max(2048, 8·n_harmonics·subharmonic)``).
    monodromy : bool
        Also return the monodromy matrix of the final orbit (its multipliers are always returned).
    stability_tol : float
        The orbit is the steady state only when every Floquet ``|μ| <= 1 + stability_tol``.
    max_time : float or None
        Wall-time budget in seconds for the search (checked after every integrated piece; the
        final recorded period is integrated after it); status ``'MAX_TIME'`` when it runs out.
        ``None`` (default): only ``max_periods`` bounds the work.

    Returns
    -------
    TimeSolution
        ``status`` ``'PERIODIC'`` (a stable periodic orbit: the steady state), ``'UNSTABLE'`` (a
        periodic orbit with a multiplier outside the unit circle — not a steady state, ``success``
        False), ``'MAX_PERIODS'``, ``'MAX_TIME'`` or ``'SINGULAR'``; ``multipliers`` of the final orbit.
    """
    if not isinstance(system, System):
        raise ArgumentTypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
    omega = _validate.frequency("omega", omega)
    subharmonic = _validate.positive_int("subharmonic", subharmonic)
    _validate.one_of("method", method, {"RK45", "DOP853", "Radau", "BDF", "LSODA"})
    _validate.one_of("steady_state", steady_state, {"shooting", "integrate"})
    max_periods = _validate.positive_int("max_periods", max_periods)
    transient_periods = _validate.positive_int("transient_periods", transient_periods, minimum=0)
    rtol = _validate.finite_float("rtol", rtol, minimum=0.0, strict_minimum=True)
    atol = _validate.finite_float("atol", atol, minimum=0.0, strict_minimum=True)
    tol = _validate.finite_float("tol", tol, minimum=0.0, strict_minimum=True)
    n_harmonics = _validate.positive_int("n_harmonics", n_harmonics)
    if n_points is None:
        n_points = max(2048, 8 * n_harmonics * subharmonic)
    basis = FourierBasis(n_harmonics, subharmonic, _validate.positive_int("n_points", n_points))
    stability_tol = _validate.finite_float("stability_tol", stability_tol, minimum=0.0)
    monodromy = _validate.flag("monodromy", monodromy)
    max_time = None if max_time is None else _validate.finite_float("max_time", max_time, minimum=0.0,
                                                                     strict_minimum=True)
    t_start = time.perf_counter()
    # the orbit layer: the declared laws, integrated event by event where an element switches
    flow = PeriodFlow(HybridSystem(system, omega, subharmonic, laws="declared"), rtol=rtol, atol=atol,
                      method=method)
    _check_time_scales(flow.h, omega)
    m = 2 * flow.h.n
    rest = np.concatenate([np.zeros(m)] + [np.asarray(t.law.rest_state(), dtype=float) for t in flow.h.stateful])
    if x0 is None:
        y = rest
    else:
        shape = (flow.h.dim,) if np.shape(x0) == (flow.h.dim,) and flow.h.dim != m else (m,)
        y = _validate.finite_array("x0", x0, shape=shape).copy()
        if y.size == m:
            y = np.concatenate([y, rest[m:]])
    counter = {"periods": 0}

    def period(y0, **kw):
        counter["periods"] += 1
        return flow.run(y0, **kw)

    status = "MAX_PERIODS"
    deadline = None if max_time is None else time.monotonic() + max_time

    def out_of_time():
        return deadline is not None and time.monotonic() > deadline

    if steady_state == "shooting":
        for _ in range(min(transient_periods, max_periods)):
            y = period(y, variational=False)["y"]
        fun, jac = shooting_problem(flow)

        def counted(z):
            if out_of_time():  # ends the Newton iteration below: its last start is kept
                raise _OutOfTime
            counter["periods"] += 1
            return fun(z)

        left = max_periods - counter["periods"]
        if left > 0:
            # stateful elements: a slider stuck the whole period is held where it is (its Jacobian
            # row is pinned by shooting_problem), as plain integration would leave it
            try:
                res = _newton(counted, y, jac=jac, options=Newton(ftol=tol, xtol=1e-15, max_iter=min(30, left)))
            except _OutOfTime:
                res, status = None, "MAX_TIME"
            if res is not None and res.success:
                status, y = "PERIODIC", res.x
            elif res is not None:
                status = "SINGULAR" if res.status.name == "SINGULAR" else status
                logger.info("simulate: shooting did not converge (%s); falling back to integration", res.status.name)
    if status not in ("PERIODIC", "MAX_TIME"):
        while counter["periods"] < max_periods:
            if out_of_time():
                status = "MAX_TIME"
                break
            yT = period(y, variational=False)["y"]
            change = float(np.max(np.abs(yT - y)))
            y = yT
            if change <= tol:
                status = "PERIODIC"
                break
    final = period(y, variational=True, record=True)  # the orbit's monodromy: always (multipliers)
    final_change = float(np.max(np.abs(final["y"] - y)))
    tau = basis.time_samples(omega)
    ys = flow.sample(final["segments"], tau)
    n = flow.h.n
    x, v = ys[:n], ys[n:2 * n]
    mu = orbit_multipliers(final["Phi"])
    status, message, periodic, unstable = _verdict(status, final_change, mu, tol=tol, stability_tol=stability_tol,
                                                   max_time=max_time, max_periods=max_periods,
                                                   n_periods=counter["periods"])
    success = periodic and not unstable
    return TimeSolution(
        omega=omega, coefficients=basis.to_frequency(x), basis=basis, tau=tau, x=x, v=v, state0=y.copy(),
        success=success, status=status if not periodic or unstable else "PERIODIC", message=message,
        period_change=final_change, n_periods=counter["periods"], nfev=flow.n_fev, time=time.perf_counter() - t_start,
        method=method, monodromy=final["Phi"] if monodromy else None, multipliers=mu,
    )
