"""Exact event-driven reference for the mass on a belt (the oracle of :mod:`.belt`).

System::

    x'' + 2ζx' + x = F,    slip (x' ≠ v_b):  F = N·μ(|v_r|)·sgn(v_r),  v_r = v_b − x'
                           stick (x' = v_b): |x + 2ζv_b| <= μs·N,     x = x₀ + v_b (τ − τ₀)

with the Stribeck law ``μ(s) = μd + (μs − μd) exp(−s/vs)`` and a constant normal load ``N``.
Independent of hbcore's harmonic balance: plain ``scipy.integrate.solve_ivp``.

Method
------
During stick ``x`` grows linearly (v_b > 0) until the force the belt must transmit,
``x + 2ζv_b``, reaches ``μs N``: stick always ends at the same state
``(x_s, v_b)``, ``x_s = μs N − 2ζ v_b``.  That state is a Poincaré section hit exactly once per
stick-slip cycle, so the cycle is computed in one pass without any fixed-point iteration: slip
from ``(x_s, v_b)`` (DOP853, rtol = atol = 1e-12, terminal event at ``x' = v_b``); at each event
the stick condition decides between stick (then the linear stick phase back to ``x_s``) and a
slip reversal.  Period, amplitude, rms and the stick fraction follow from the segments (rms by
16-point Gauss-Legendre quadrature on each solver step's dense output, exact on stick).

A cycle without stick (pure slip, above the critical belt speed or for weak velocity weakening)
is not covered: the result then has ``success = False`` and says so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = ["BeltCycle", "solve_cycle", "solve_locked_cycle"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


@dataclass(frozen=True)
class BeltCycle:
    """The stick-slip cycle of the oracle.

    Attributes
    ----------
    period, amplitude : float
        Period and half the peak-to-peak displacement ``(max x − min x)/2``.
    x_max, x_min, mean, rms, rms_ac : float
    stick_fraction : float
        Time in stick over the period.
    n_events : int
        Slip/stick transitions in the cycle.
    success : bool
    message : str
    time : float
    """

    period: float
    amplitude: float
    x_max: float
    x_min: float
    mean: float
    rms: float
    rms_ac: float
    stick_fraction: float
    n_events: int
    success: bool
    message: str
    time: float


def _mu(s, mu_s, mu_d, v_s):
    return mu_d + (mu_s - mu_d) * math.exp(-s / v_s)


def solve_cycle(v_belt, *, normal=1.0, zeta=0.05, mu_s=0.4, mu_d=0.25, v_s=0.5, rtol=1e-12, atol=1e-12,
                max_events=50, t_max=1e4):
    """The stick-slip cycle of the mass on a belt at ``v_belt`` (module docstring).

    Returns
    -------
    BeltCycle
    """
    t0 = time.perf_counter()
    for name, val in (("v_belt", v_belt), ("normal", normal), ("zeta", zeta), ("v_s", v_s)):
        if not (np.isfinite(val) and val > 0 or (name == "zeta" and val == 0)):
            raise ValueError(f"`{name}` must be a finite number > 0, got {val!r}.")
    limit = mu_s * normal
    xs = limit - 2.0 * zeta * v_belt
    t, y = 0.0, np.array([xs, v_belt])
    s = 1.0  # sgn(v_r): after stick the mass falls behind the belt (v_r > 0)
    steps = []   # (t_a, t_b, dense) slip pieces
    sticks = []  # (t_a, t_b, x_a) stick pieces
    n_ev = 0
    while n_ev < max_events:
        def rhs(_, z, s=s):
            return [z[1], s * normal * _mu(abs(v_belt - z[1]), mu_s, mu_d, v_s) - 2.0 * zeta * z[1] - z[0]]

        def ev(_, z):
            return z[1] - v_belt

        ev.terminal = True
        ev.direction = 1.0 if s > 0 else -1.0  # v_r > 0 ends when x' rises through v_b
        sol = solve_ivp(rhs, (t, t + t_max), y, method="DOP853", rtol=rtol, atol=atol, events=ev,
                        dense_output=True)
        if sol.status != 1:
            return BeltCycle(*([math.nan] * 8), n_ev, False, "no return to the belt velocity: no stick-slip cycle "
                             "(pure slip or divergence)", time.perf_counter() - t0)
        ts = sol.t_events[0][0]
        steps.append((t, ts, sol.sol, sol.t[sol.t <= ts]))
        n_ev += 1
        t, y = ts, np.array([sol.y_events[0][0][0], v_belt])
        if abs(y[0] + 2.0 * zeta * v_belt) <= limit:
            # stick: x rides with the belt up to xs, back at the section
            t_exit = t + (xs - y[0]) / v_belt
            sticks.append((t, t_exit, y[0]))
            t = t_exit
            break
        s = -s
    else:
        return BeltCycle(*([math.nan] * 8), n_ev, False, f"no stick within {max_events} slip reversals",
                         time.perf_counter() - t0)
    period = t
    # extremes and period integrals
    grid_max, grid_min = [], []
    i1 = i2 = 0.0
    for ta, tb, dense, tnodes in steps:
        nodes = np.unique(np.concatenate([tnodes, [tb]]))
        for a, b in zip(nodes[:-1], nodes[1:]):
            tt = 0.5 * (b - a) * _GL_X + 0.5 * (a + b)
            x = dense(tt)[0]
            i1 += 0.5 * (b - a) * np.sum(_GL_W * x)
            i2 += 0.5 * (b - a) * np.sum(_GL_W * x * x)
        fine = np.linspace(ta, tb, 4001)
        xf = dense(fine)[0]
        grid_max.append(xf.max())
        grid_min.append(xf.min())
    for ta, tb, xa in sticks:
        xb = xa + v_belt * (tb - ta)
        i1 += 0.5 * (xa + xb) * (tb - ta)
        i2 += (xb ** 3 - xa ** 3) / (3.0 * v_belt)
        grid_max.append(max(xa, xb))
        grid_min.append(min(xa, xb))
    mean = i1 / period
    ms = i2 / period
    x_max, x_min = max(grid_max), min(grid_min)
    stick_time = sum(tb - ta for ta, tb, _ in sticks)
    return BeltCycle(period=period, amplitude=0.5 * (x_max - x_min), x_max=x_max, x_min=x_min, mean=mean,
                     rms=math.sqrt(ms), rms_ac=math.sqrt(max(ms - mean * mean, 0.0)),
                     stick_fraction=stick_time / period, n_events=n_ev, success=True,
                     message="stick-slip cycle", time=time.perf_counter() - t0)


# ----------------------------------------------------------------------------------------------
# time-varying normal load: the cycle locked to the load period
# ----------------------------------------------------------------------------------------------


def _simulate(t0, t1, y, mode, s, N, Nv, v_belt, zeta, mu_s, mu_d, v_s, rtol, atol, dt_stick, record):
    """Event-driven motion from ``t0`` to ``t1``; ``mode`` 'slip' (sign ``s`` of v_r) or 'stick'."""
    t = t0
    stick_time = 0.0
    n_ev = 0
    while t < t1 - 1e-14:
        if mode == "stick":
            xa = y[0]

            def h(tt):
                return mu_s * max(N(tt), 0.0) - abs(xa + v_belt * (tt - t) + 2.0 * zeta * v_belt)

            grid = np.arange(t, t1, dt_stick)
            grid = np.append(grid, t1)
            vals = mu_s * np.maximum(Nv(grid), 0.0) - np.abs(xa + v_belt * (grid - t) + 2.0 * zeta * v_belt)
            neg = np.nonzero(vals[1:] < 0.0)[0]
            if neg.size == 0:
                te = t1
            else:
                k = neg[0] + 1
                te = brentq(h, grid[k - 1], grid[k], xtol=1e-14) if vals[k - 1] >= 0.0 else grid[k - 1]
            xe = xa + v_belt * (te - t)
            if record is not None:
                record.append(("stick", t, te, xa))
            stick_time += te - t
            n_ev += te < t1
            t, y = te, np.array([xe, v_belt])
            if te < t1:
                mode, s = "slip", (1.0 if xe + 2.0 * zeta * v_belt > 0 else -1.0)
            continue

        def rhs(tt, z, s=s):
            return [z[1], s * max(N(tt), 0.0) * _mu(abs(v_belt - z[1]), mu_s, mu_d, v_s) - 2.0 * zeta * z[1] - z[0]]

        def ev(tt, z):
            return z[1] - v_belt

        ev.terminal = True
        ev.direction = 1.0 if s > 0 else -1.0
        sol = solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=rtol, atol=atol, events=ev, dense_output=True)
        if sol.status == 1:
            te = float(sol.t_events[0][0])
            if record is not None:
                record.append(("slip", t, te, sol.sol))
            y = np.array([sol.y_events[0][0][0], v_belt])
            t = te
            n_ev += 1
            if abs(y[0] + 2.0 * zeta * v_belt) <= mu_s * max(N(t), 0.0):
                mode = "stick"
            else:
                s = -s
        else:
            if record is not None:
                record.append(("slip", t, t1, sol.sol))
            y, t = sol.y[:, -1].copy(), t1
    return y, mode, s, stick_time, n_ev


def solve_locked_cycle(v_belt, load, load_omega, *, zeta=0.05, mu_s=0.4, mu_d=0.25, v_s=0.5, rtol=1e-11,
                       atol=1e-12, max_periods=400, tol=1e-9):
    """The stick-slip motion locked to a periodic normal load ``N(load_omega·τ)``.

    The load is any object with ``value(phi)`` (a plugin load: PWM series or exact pulse); it is
    clipped at zero (no contact, no friction).  The motion is integrated event by event (slip:
    DOP853 with a terminal event at ``x' = v_b``; stick: ``x`` linear, exit at the first root of
    ``μs N(τ) − |x + 2ζ v_b|`` bracketed on a grid of 1/4000 load period and refined by Brent)
    from the stick-exit state for up to ``max_periods`` load periods, until the state at the
    period boundary repeats to ``tol``: the locked cycle is attracting, so plain iteration of the
    period map converges.  A cycle that does not lock (quasi-periodic) returns ``success=False``.

    Returns
    -------
    BeltCycle
        ``period`` is the load period ``2π/load_omega``.
    """
    t_start = time.perf_counter()
    T = 2.0 * math.pi / float(load_omega)

    def N(t):
        return float(load.value(np.array([load_omega * t]))[0])

    def Nv(t):
        return np.asarray(load.value(load_omega * np.asarray(t, dtype=float)), dtype=float)

    y = np.array([mu_s * max(N(0.0), 0.0) - 2.0 * zeta * v_belt, v_belt])
    mode, s = "slip", 1.0
    dt = T / 4000.0
    args = (N, Nv, v_belt, zeta, mu_s, mu_d, v_s, rtol, atol, dt)
    ok = False
    for k in range(max_periods):
        y_new, mode_new, s_new, _, _ = _simulate(k * T, (k + 1) * T, y, mode, s, *args, None)
        change = float(np.max(np.abs(y_new - y)))
        y, mode, s = y_new, mode_new, s_new
        if change < tol and k > 2:
            ok = True
            break
    if not ok:
        return BeltCycle(*([math.nan] * 8), 0, False, f"the motion did not lock onto the load period within "
                         f"{max_periods} periods (last change {change:.1e}): quasi-periodic or slow transient",
                         time.perf_counter() - t_start)
    record = []
    t0 = (k + 1) * T
    _, _, _, stick_time, n_ev = _simulate(t0, t0 + T, y, mode, s, *args, record)
    i1 = i2 = 0.0
    xs_all = []
    for kind, ta, tb, data in record:
        if kind == "stick":
            xa, xb = data, data + v_belt * (tb - ta)
            i1 += 0.5 * (xa + xb) * (tb - ta)
            i2 += (xb ** 3 - xa ** 3) / (3.0 * v_belt)
            xs_all += [xa, xb]
            continue
        nodes = np.linspace(ta, tb, max(2, int(200 * (tb - ta) / T) + 2))
        for a, b in zip(nodes[:-1], nodes[1:]):
            tt = 0.5 * (b - a) * _GL_X + 0.5 * (a + b)
            x = data(tt)[0]
            i1 += 0.5 * (b - a) * np.sum(_GL_W * x)
            i2 += 0.5 * (b - a) * np.sum(_GL_W * x * x)
        xs_all += list(data(np.linspace(ta, tb, 2001))[0])
    mean, ms = i1 / T, i2 / T
    return BeltCycle(period=T, amplitude=0.5 * (max(xs_all) - min(xs_all)), x_max=max(xs_all), x_min=min(xs_all),
                     mean=mean, rms=math.sqrt(ms), rms_ac=math.sqrt(max(ms - mean * mean, 0.0)),
                     stick_fraction=stick_time / T, n_events=n_ev, success=True,
                     message=f"locked to the load period after {k + 1} periods", time=time.perf_counter() - t_start)
