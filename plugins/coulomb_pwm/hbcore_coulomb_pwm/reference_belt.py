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

__all__ = ["BeltCycle", "solve_cycle"]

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
