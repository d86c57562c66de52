"""Exact event-driven stick-slip reference for n-DOF systems with one Coulomb contact.

System::

    M q'' + C q' + K q + w T(τ) = p(τ)
    T = F(τ) sgn(wᵀq')                 (slip, wᵀq' != 0)
    |T| <= F(τ)                        (stick, wᵀq' == 0)

``M, C, K`` and the harmonic forcing ``p`` come from an :class:`hbcore.System` (its elements are
ignored), ``w`` is the contact direction (``[1, -1]`` for a clutch between two inertias) and
``F(τ) = μ N(τ) >= 0`` the friction limit, a vectorised callable.

Method
------
The period is cut at the user's ``breaks`` (times where ``F`` is not smooth).  Then

* **slip** (sign ``s`` fixed) integrates the full ODE ``M q'' = p − C q' − K q − w F s`` with
  ``solve_ivp`` (DOP853) and a terminal event at ``wᵀq' = 0``.  At the event the contact force
  needed to keep sticking,

      λ = wᵀM⁻¹(p − C q' − K q) / (wᵀM⁻¹w),

  decides: ``|λ| <= F`` enters stick, otherwise the slip reverses (``s := sgn λ``);
* **stick** integrates the constrained dynamics ``M q'' = p − C q' − K q − w λ`` with the
  Lagrange multiplier ``λ`` above, which keeps ``wᵀq'' = 0`` (the velocity is first projected
  M-orthogonally onto ``wᵀq' = 0``), with terminal events at ``λ = ±F``: the contact slips when
  the required force exceeds the limit, in the direction ``sgn λ``.  Unlike the 1-DOF case the
  other coordinates keep moving while the contact sticks;
* the periodic steady state is the fixed point of the period map ``y(0) -> y(T)``,
  ``y = (q, q')``, ``T = 2πν/Ω``: plain iterations (the transient), then Newton with a
  forward-difference Jacobian of the ``2n``-dimensional map.

Harmonics come from ``n_samples`` uniform samples of the dense output over one period (trapezoid
rule = FFT): the response is C¹ (``q''`` jumps at transitions), so the aliasing error of the
coefficients falls as ``n_samples⁻²`` (about 1e-9 at the default 2¹⁴).

Limitation: one friction contact.  Several contacts need a linear complementarity problem at
each event (which subset sticks), not implemented.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

import hbcore

__all__ = ["NDofReferenceResult", "StickSlipNDof", "solve_periodic_ndof"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NDofReferenceResult:
    """Periodic stick-slip steady state of an n-DOF system with one contact.

    Attributes
    ----------
    omega : float
    period : float
        ``2πν/Ω``.
    state0 : ndarray, shape (2 n_dof,)
        ``(q, q')`` at ``τ = 0``.
    coefficients : ndarray, shape (n_dof, n_coef)
        Fourier coefficients on ``basis`` (layout of :mod:`hbcore.fourier`).
    basis : hbcore.FourierBasis
    rms : ndarray, shape (n_dof,)
        RMS of each DOF over one period, mean included (from the samples).
    contact_rms : float
        RMS of the contact coordinate ``wᵀq``.
    stick_fraction : float
        Fraction of the period in stick.
    n_stick_intervals : int
        Stick intervals per period.
    tau, q : ndarray, shapes (K,), (n_dof, K)
        The uniform samples of the final period.
    status : int
        0 converged, -1 not converged, -2 integration failure.
    message : str
    residual : float
        ``max |y(T) − y(0)|`` at the returned state.
    n_periods : int
        Period-map evaluations.
    n_events : int
        Events in the final period.
    time : float
    """

    omega: float
    period: float
    state0: np.ndarray
    coefficients: np.ndarray
    basis: object
    rms: np.ndarray
    contact_rms: float
    stick_fraction: float
    n_stick_intervals: int
    tau: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    status: int = 0
    message: str = ""
    residual: float = float("nan")
    n_periods: int = 0
    n_events: int = 0
    time: float = 0.0

    @property
    def success(self):
        return self.status >= 0


class StickSlipNDof:
    """One period of the event-driven integration (see the module docstring).

    Parameters
    ----------
    system : hbcore.System
        ``M, C, K`` (dense or sparse; densified) and forcing; elements are ignored.
    omega : float
    direction : array_like, shape (n_dof,)
        Contact direction ``w``.
    limit : callable ``F(tau) -> ndarray``
        Friction limit ``μN(τ) >= 0``, vectorised, periodic with the response period.
    subharmonic : int
    breaks : sequence of float, optional
        Times in ``[0, T)`` where ``F`` is not smooth (pulse edges).
    rtol, atol : float
        ``solve_ivp`` tolerances.
    """

    def __init__(self, system, omega, direction, limit, *, subharmonic=1, breaks=(), rtol=1e-12, atol=1e-12,
                 max_events=20000):
        system = system.dense()
        self.n = system.n_dof
        self.M, self.C, self.K = system.mass, system.damping, system.stiffness
        self.Minv = np.linalg.inv(self.M)
        self.w = np.asarray(direction, dtype=float)
        if self.w.shape != (self.n,) or not np.any(self.w):
            raise ValueError(f"`direction` must be a non-zero vector of shape ({self.n},), got {np.shape(direction)}.")
        self.Minv_w = self.Minv @ self.w
        self.wMw = float(self.w @ self.Minv_w)
        self.omega = float(omega)
        self.nu = int(subharmonic)
        self.period = 2.0 * math.pi * self.nu / self.omega
        self.limit = limit
        f = system.forcing
        self._sin = [(float(k) * self.omega, np.asarray(a, float)) for k, a in f["sin"].items()]
        self._cos = [(float(k) * self.omega, np.asarray(a, float)) for k, a in f["cos"].items()]
        self._const = np.asarray(f["const"], float)
        br = sorted({float(b) % self.period for b in breaks} | {0.0})
        self.breaks = np.array(br + [self.period])
        self.rtol, self.atol = rtol, atol
        self.max_events = int(max_events)

    # ------------------------------------------------------------------ pieces of the model
    def p(self, t):
        out = self._const.copy()
        for wk, a in self._sin:
            out = out + a * math.sin(wk * t)
        for wk, a in self._cos:
            out = out + a * math.cos(wk * t)
        return out

    def F(self, t):
        return float(np.asarray(self.limit(np.array([t])), dtype=float).ravel()[0])

    def free_force(self, t, q, qd):
        return self.p(t) - self.C @ qd - self.K @ q

    def multiplier(self, t, y):
        """Contact force that keeps ``wᵀq'' = 0``."""
        n = self.n
        return float(self.Minv_w @ self.free_force(t, y[:n], y[n:])) / self.wMw

    def _rhs(self, mode, s):
        n = self.n
        Minv, w = self.Minv, self.w

        if mode == "slip":
            def rhs(t, y):
                qdd = Minv @ (self.free_force(t, y[:n], y[n:]) - w * (self.F(t) * s))
                return np.concatenate([y[n:], qdd])
        else:
            def rhs(t, y):
                g = self.free_force(t, y[:n], y[n:])
                lam = float(self.Minv_w @ g) / self.wMw
                return np.concatenate([y[n:], Minv @ (g - w * lam)])
        return rhs

    def _project(self, y):
        n = self.n
        y = y.copy()
        y[n:] -= self.Minv_w * (float(self.w @ y[n:]) / self.wMw)
        return y

    def _mode_at(self, t, y, prev=None):
        """Mode (``'slip'``, s) or (``'stick'``, 0) for a state with ``wᵀq'`` ~ 0 or not."""
        n = self.n
        vw = float(self.w @ y[n:])
        scale = max(1.0, float(np.max(np.abs(y[n:]))))
        if abs(vw) > 1e-9 * scale:
            return "slip", (1.0 if vw > 0 else -1.0)
        lam = self.multiplier(t, y)
        Ft = self.F(t)
        if abs(lam) <= Ft:
            return "stick", 0.0
        return "slip", (1.0 if lam > 0 else -1.0)

    # ------------------------------------------------------------------ one period
    def run_period(self, y0, *, record=False):
        """Integrate ``[0, T]`` from ``y0``; returns ``(y(T), segments, stats)``."""
        n = self.n
        y = np.asarray(y0, dtype=float).copy()
        segments = []
        n_events = 0
        stick_time = 0.0
        stick_starts = 0
        mode, s = self._mode_at(0.0, y)
        if mode == "stick":
            y = self._project(y)
        first_mode = mode
        for b0, b1 in zip(self.breaks[:-1], self.breaks[1:]):
            t = b0
            while t < b1 - 1e-14 * self.period:
                if n_events > self.max_events:
                    raise RuntimeError(f"more than {self.max_events} events in one period (chattering)")
                if mode == "slip":
                    def ev(tt, yy, _s=s):
                        return float(self.w @ yy[n:])
                    ev.terminal = True
                    ev.direction = -s
                    events = [ev]
                else:
                    def ev_hi(tt, yy):
                        return self.multiplier(tt, yy) - self.F(tt)
                    def ev_lo(tt, yy):
                        return -self.multiplier(tt, yy) - self.F(tt)
                    ev_hi.terminal = ev_lo.terminal = True
                    ev_hi.direction = ev_lo.direction = 1.0
                    events = [ev_hi, ev_lo]
                sol = solve_ivp(self._rhs(mode, s), (t, b1), y, method="DOP853", rtol=self.rtol,
                                atol=self.atol, events=events, dense_output=record)
                if sol.status < 0:
                    raise RuntimeError(f"solve_ivp failed: {sol.message}")
                t_end = float(sol.t[-1])
                y = sol.y[:, -1].copy()
                if record:
                    segments.append((t, t_end, sol.sol, mode))
                if mode == "stick":
                    stick_time += t_end - t
                if sol.status == 1 and t_end < b1 - 1e-14 * self.period:  # an event fired
                    n_events += 1
                    if mode == "slip":
                        y[n:] -= self.Minv_w * (float(self.w @ y[n:]) / self.wMw)  # exact wᵀq' = 0
                        lam = self.multiplier(t_end, y)
                        if abs(lam) <= self.F(t_end):
                            mode, s = "stick", 0.0
                            stick_starts += 1
                        else:
                            s = 1.0 if lam > 0 else -1.0
                    else:
                        lam = self.multiplier(t_end, y)
                        mode, s = "slip", (1.0 if lam > 0 else -1.0)
                t = t_end
            # a break: re-decide the mode with the new limit (stick may end at a load edge)
            if b1 < self.period and mode == "stick":
                lam = self.multiplier(b1, y)
                if abs(lam) > self.F(b1 + 1e-15 * self.period):
                    mode, s = "slip", (1.0 if lam > 0 else -1.0)
                    n_events += 1
        # cyclic count: a stick interval running through τ = T and 0 counts once
        n_stick = stick_starts + (1 if first_mode == "stick" and mode != "stick" else 0)
        if first_mode == "stick" and mode == "stick" and stick_starts == 0:
            n_stick = 1
        return y, segments, {"n_events": n_events, "stick_time": stick_time, "n_stick": n_stick}


def solve_periodic_ndof(system, omega, direction, limit, *, subharmonic=1, breaks=(), state0=None,
                        n_harmonics=20, n_samples=2**14, n_plain=30, tol=1e-10, max_newton=30,
                        rtol=1e-12, atol=1e-12):
    """Periodic stick-slip steady state of an n-DOF system with one Coulomb contact.

    Parameters
    ----------
    system : hbcore.System
        Linear part and forcing (elements ignored).
    omega : float
    direction : array_like, shape (n_dof,)
        Contact direction ``w``: the friction force ``w T`` acts on ``wᵀq``.
    limit : callable ``F(tau)``
        Friction limit ``μN(τ) >= 0`` (vectorised).
    subharmonic : int
    breaks : sequence of float
        Non-smooth points of ``F`` in one period.
    state0 : array_like, shape (2 n_dof,), optional
        Start; default the frictionless linear response at ``τ = 0``.
    n_harmonics : int
        Harmonics of the returned coefficients.
    n_samples : int
        Samples of the final period (harmonics by FFT).
    n_plain : int
        Plain period iterations before Newton (transient decay).
    tol : float
        ``max |y(T) − y(0)|`` for convergence.
    max_newton : int
    rtol, atol : float
        Integrator tolerances.

    Returns
    -------
    NDofReferenceResult
    """
    t0 = time.perf_counter()
    ss = StickSlipNDof(system, omega, direction, limit, subharmonic=subharmonic, breaks=breaks,
                       rtol=rtol, atol=atol)
    n = ss.n
    basis = hbcore.FourierBasis(n_harmonics, subharmonic, n_samples)
    if state0 is None:
        lin = hbcore.HBProblem(system.replace(nonlinearities=()), hbcore.FourierBasis(
            max(1, int(max([*system.forcing_orders(), 1]) * subharmonic)), subharmonic))
        A = lin.unpack(lin.linear_solution(omega))
        b = lin.basis
        q0 = b.evaluate(A, [0.0])[:, 0]
        v0 = omega * b.evaluate(b.differentiate(A), [0.0])[:, 0]
        y = np.concatenate([q0, v0])
    else:
        y = np.asarray(state0, dtype=float).copy()
    n_periods = 0
    status, message = -1, "not converged"

    def pmap(z):
        nonlocal n_periods
        n_periods += 1
        return ss.run_period(z)[0]

    try:
        for _ in range(n_plain):
            y_new = pmap(y)
            err = np.max(np.abs(y_new - y))
            y = y_new
            if err < tol:
                status, message = 0, "converged (plain iteration)"
                break
        if status < 0:
            for _ in range(max_newton):
                py = pmap(y)
                r = py - y
                err = np.max(np.abs(r))
                if err < tol:
                    status, message = 0, "converged (Newton on the period map)"
                    break
                h = 1e-7 * max(1.0, np.max(np.abs(y)))
                Jm = np.empty((2 * n, 2 * n))
                for j in range(2 * n):
                    e = np.zeros(2 * n)
                    e[j] = h
                    Jm[:, j] = (pmap(y + e) - py) / h
                step = np.linalg.lstsq(Jm - np.eye(2 * n), -r, rcond=None)[0]
                # damped: accept the first step length that lowers the fixed-point residual
                lam = 1.0
                for _ in range(6):
                    cand = y + lam * step
                    if np.max(np.abs(pmap(cand) - cand)) < err:
                        break
                    lam *= 0.5
                y = cand
    except RuntimeError as exc:
        status, message = -2, f"integration failure: {exc}"
    y_end, segments, stats = ss.run_period(y, record=True)
    residual = float(np.max(np.abs(y_end - y)))
    if status == 0 and residual > 10 * tol:
        status, message = -1, f"fixed-point residual {residual:.2e} above tol"
    tau = basis.time_samples(omega)
    q = np.empty((n, tau.size))
    for (ta, tb, sol, mode) in segments:
        sel = (tau >= ta) & (tau <= tb)
        if np.any(sel):
            q[:, sel] = sol(tau[sel])[:n]
    coef = basis.to_frequency(q)
    rms = np.sqrt(np.mean(q**2, axis=1))
    xw = ss.w @ q
    return NDofReferenceResult(
        omega=float(omega), period=ss.period, state0=y, coefficients=coef,
        basis=hbcore.FourierBasis(n_harmonics, subharmonic), rms=rms,
        contact_rms=float(np.sqrt(np.mean(xw**2))), stick_fraction=stats["stick_time"] / ss.period,
        n_stick_intervals=int(stats["n_stick"]), tau=tau, q=q, status=status, message=message,
        residual=residual, n_periods=n_periods, n_events=stats["n_events"], time=time.perf_counter() - t0,
    )
