"""Exact event-driven stick-slip reference integrator (the oracle).

System (dimensionless torsional oscillator, paper Eq. 1-3)::

    theta'' + 2 zeta theta' + theta + T_f = Tp sin(Omega tau + phase)
    T_f = r_mu * N(tau) * sgn(theta')                 (slip, theta' != 0)
    |Tp sin(Omega tau + phase) - theta| <= F(tau)     (stick, theta' == 0)

with the friction limit ``F(tau) = r_mu * N(tau)`` (``r_mu`` is r*mu_s).  The
paper's load level is ``load = r_mu*Q/Tp``, so ``F = load*Tp*pulse(tau)``
with a unit pulse; :func:`pwm_load` builds such loads.

Method
------
The period ``[0, T)`` is cut into *pieces* on which ``F`` is smooth (pulse
edges of the exact pulse, zeros of a clipped Fourier load).  On each piece

* slip segments are integrated with ``scipy.integrate.solve_ivp`` (DOP853,
  rtol = atol = 1e-12 by default) with a terminal event at ``theta' = 0``;
  at the event the force balance ``g = Tp sin - theta`` decides between
  stick (``|g| <= F``) and reversal (``sgn theta' := sgn g``);
* stick segments keep ``theta`` fixed; the exit time, the first root of
  ``F(tau) - |g(tau)|``, is bracketed on a fine grid (local minima of the
  sampled function are polished so that shallow dips are not missed) and
  refined with ``brentq``;
* pieces with ``F == 0`` (pulse off, lost contact) are integrated as the
  free linear oscillator without events.

A slip that starts from rest uses the event function ``s*theta'/(tau - tau0)``
(same roots, positive start value), so a slip shorter than the first solver
step is not mistaken for an event at its own start.

Accuracy and cost (defaults): changing rtol/atol to 1e-13 and the stick
bracketing density x4 changes theta_rms by < 1e-12.  One frequency point
takes ~0.05 s (constant load, exact pulse) and ~0.5-0.8 s (50-harmonic
series, whose high harmonics force small DOP853 steps) on one core.

The periodic steady state is the fixed point of the period map
``(theta, theta')(0) -> (theta, theta')(T)`` with ``T = nu*2*pi/Omega``; it
is found with a few plain iterations followed by Newton's method on the
2-D map (forward-difference Jacobian) and a plain-iteration fall-back.
Period averages (rms, harmonics, energies) use Gauss-Legendre quadrature on
the DOP853 dense output of every solver step (exact for stick segments).

A non-positive friction limit (raw, unclipped series below zero) is handled
formally: stick is impossible there and at ``theta' = 0`` the motion
continues in the direction of ``g``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from . import loads as _loads

__all__ = [
    "ReferenceResult",
    "Trajectory",
    "pwm_load",
    "solve_periodic",
    "period_map",
    "sweep",
]

_log = logging.getLogger(__name__)
TWO_PI = 2.0 * math.pi
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


# ============================================================================
# load construction
# ============================================================================
def pwm_load(level, duty, kind="exact", *, n_harmonics=50, delay_phase=0.0,
             tp=1.0, r_mu=1.0):
    """PWM normal load for a given paper load level ``r_mu*Q/Tp``.

    Parameters
    ----------
    level : float
        ``r_mu*Q/Tp >= 0`` (paper's ``r mu_s Q / T_p``).
    duty : float
        Duty ratio in [0, 1].
    kind : {"exact", "series", "series_raw"}
        Exact rectangular pulse, truncated Eq. (10) series clipped at zero,
        or the raw truncated series.
    n_harmonics : int
        Harmonics of the series kinds (default 50, as in the paper).
    delay_phase : float
        ``Omega*tau_g`` in [0, 2*pi).
    tp, r_mu : float
        Forcing amplitude and ``r*mu_s`` used to convert ``level`` into ``Q``.

    Returns
    -------
    loads.RectangularPulse or loads.FourierLoad
    """
    level = _finite("level", level)
    if level < 0:
        raise ValueError(f"level must be >= 0, got {level!r}")
    tp = _positive("tp", tp)
    r_mu = _positive("r_mu", r_mu)
    q = level * tp / r_mu
    if kind == "exact":
        return _loads.RectangularPulse(q, duty, delay_phase)
    if kind in ("series", "series_raw"):
        return _loads.FourierLoad.pwm(q, duty, delay_phase, n_harmonics,
                                      clip=(kind == "series"))
    raise ValueError(f"kind must be one of 'exact', 'series', 'series_raw', got {kind!r}")


# the loads module's validator: same message, one implementation
_finite = _loads._finite_scalar


def _positive(name, v) -> float:
    x = _finite(name, v)
    if x <= 0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    return x


# ============================================================================
# friction-limit pieces
# ============================================================================
class _Piece:
    """Friction limit F on one smooth piece [t0, t1] of the period.

    ``kind`` is "zero" (F == 0), "const" or "series".
    """

    __slots__ = ("t0", "t1", "kind", "c", "w", "ds", "dc")

    def __init__(self, t0, t1, kind, c=0.0, w=None, ds=None, dc=None):
        self.t0, self.t1, self.kind, self.c = t0, t1, kind, c
        self.w, self.ds, self.dc = w, ds, dc

    def scalar(self, t: float) -> float:
        if self.kind == "series":
            wt = self.w * t
            return self.c + float(np.dot(self.ds, np.sin(wt)) + np.dot(self.dc, np.cos(wt)))
        return self.c

    def vector(self, t: np.ndarray) -> np.ndarray:
        if self.kind == "series":
            wt = np.multiply.outer(t, self.w)
            return self.c + np.sin(wt) @ self.ds + np.cos(wt) @ self.dc
        return np.full(np.shape(t), self.c)


def _build_pieces(load, omega, r_mu, period, nu):
    """Cut [0, period] into pieces on which the friction limit is smooth.

    Returns
    -------
    pieces : list of _Piece
    w_max : float
        Highest angular frequency present in F (for sampling grids).
    """
    if isinstance(load, (int, float, np.floating, np.integer)):
        c = r_mu * float(load)
        kind = "zero" if c == 0.0 else "const"
        return [_Piece(0.0, period, kind, c)], 0.0

    if isinstance(load, _loads.RectangularPulse):
        load_period = TWO_PI / omega
        edges = load.edge_times(omega)
        val_on = r_mu * load.magnitude
        if edges.size == 0:
            c = val_on if (load.duty == 1.0 and val_on > 0) else 0.0
            return [_Piece(0.0, period, "const" if c else "zero", c)], 0.0
        brk = _repeat_breaks(edges, load_period, period)
        pieces = []
        for a, b in zip(brk[:-1], brk[1:]):
            mid_phase = omega * 0.5 * (a + b)
            c = r_mu * float(load.value(mid_phase))
            pieces.append(_Piece(a, b, "const" if c > 0 else "zero", c))
        return pieces, 0.0

    if isinstance(load, _loads.FourierLoad):
        kappa = load.kappa
        if nu % kappa:
            raise ValueError(
                f"nu must be a multiple of the load's kappa = {kappa} so that the "
                f"response period contains whole load periods, got nu = {nu!r}")
        d = load.d * r_mu
        nh = load.n_harmonics
        w = np.arange(1, nh + 1) * omega / kappa
        w_max = float(w[-1]) if nh else 0.0
        template = _Piece(0.0, period, "series", float(d[0]), w, d[1::2].copy(), d[2::2].copy())
        if not np.any(d[1:]):
            c = float(d[0])
            if load.clip:
                c = max(c, 0.0)
            return [_Piece(0.0, period, "const" if c != 0.0 else "zero", c)], 0.0
        if not load.clip:
            return [template], w_max
        # clipped: split at the zeros of the raw series so every piece is smooth
        load_period = TWO_PI * kappa / omega
        n_s = max(4096, 64 * nh)
        ts = np.linspace(0.0, load_period, n_s + 1)
        vals = template.vector(ts)
        zeros = []
        for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
            zeros.append(brentq(template.scalar, ts[i], ts[i + 1], xtol=1e-15, rtol=1e-15))
        for i in np.nonzero(vals[:-1] == 0.0)[0]:
            zeros.append(ts[i])
        zeros = np.unique(np.array(zeros))
        if zeros.size == 0:
            if vals.min() >= 0:
                return [template], w_max
            return [_Piece(0.0, period, "zero", 0.0)], 0.0
        brk = _repeat_breaks(zeros, load_period, period)
        pieces = []
        for a, b in zip(brk[:-1], brk[1:]):
            if template.scalar(0.5 * (a + b)) > 0:
                pieces.append(_Piece(a, b, "series", template.c, w, template.ds, template.dc))
            else:
                pieces.append(_Piece(a, b, "zero", 0.0))
        return pieces, w_max

    raise TypeError(
        "normal_load must be a float (constant load), loads.RectangularPulse or "
        f"loads.FourierLoad, got {type(load).__name__}")


def _repeat_breaks(breaks_in_load_period, load_period, period):
    n_rep = int(round(period / load_period))
    pts = [0.0, period]
    for k in range(n_rep):
        pts.extend(k * load_period + np.asarray(breaks_in_load_period))
    pts = np.unique(np.array(pts))
    tol = 1e-13 * period
    keep = [pts[0]]
    for p in pts[1:]:
        if p - keep[-1] > tol:
            keep.append(p)
    keep[-1] = period
    if keep[-1] - keep[-2] <= tol and len(keep) > 2:
        keep.pop(-2)
    return np.array(keep)


# ============================================================================
# trajectory container
# ============================================================================
class Trajectory:
    """Piecewise dense representation of one response period.

    Call with times ``tau`` (any shape); returns ``(theta, dtheta)`` of the
    same shape, using periodicity ``tau mod period``.
    """

    def __init__(self, period, segments):
        self.period = float(period)
        # segments: list of (t0, t1, kind, payload); kind "stick" -> theta_s,
        # else OdeSolution
        self._segments = segments
        self._starts = np.array([s[0] for s in segments])

    @property
    def segments(self):
        """List of ``(t0, t1, kind, payload)`` with kind in {"stick", "slip", "free"}."""
        return list(self._segments)

    def __call__(self, tau):
        tau = np.asarray(tau, dtype=float)
        t = np.mod(tau, self.period).ravel()
        idx = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self._segments) - 1)
        th = np.empty_like(t)
        dth = np.empty_like(t)
        for j in np.unique(idx):
            m = idx == j
            t0, t1, kind, payload = self._segments[j]
            if kind == "stick":
                th[m] = payload
                dth[m] = 0.0
            else:
                y = payload(np.clip(t[m], t0, t1))
                th[m], dth[m] = y[0], y[1]
        return th.reshape(tau.shape), dth.reshape(tau.shape)


# ============================================================================
# result
# ============================================================================
@dataclass(frozen=True, eq=False)
class ReferenceResult:
    """Periodic steady state of the stick-slip oscillator at one frequency.

    Attributes
    ----------
    omega : float
        Forcing frequency.
    period : float
        Response period ``nu*2*pi/omega``.
    nu : int
        Sub-harmonic index of the response.
    state0 : ndarray, shape (2,)
        ``(theta, theta')`` at ``tau = 0`` (mod period).
    theta_rms : float
        ``sqrt(<theta^2>)`` over one period, mean included.
    theta_rms_ac : float
        ``sqrt(<(theta - <theta>)^2>)``, mean removed.
    theta_mean : float
    theta_max_abs : float
        ``max |theta|`` over the period.
    stick_fraction : float
        Fraction of the period spent in stick.
    n_stick_intervals : int
        Number of distinct stick intervals per period (cyclic).
    e_friction : float
        Friction dissipation per period, ``int T_f theta' dtau`` (paper Eq. 13).
    e_viscous : float
        ``int 2 zeta theta'^2 dtau``.
    w_forcing : float
        Work of the forcing ``int Tp sin(.) theta' dtau``.
    harmonics : ndarray, shape (2*n_harmonics+1,)
        ``[a0, a1 (sin 1*Omega/nu tau), a2 (cos ...), ...]`` (paper Eq. 4a).
    grid_tau, grid_theta, grid_dtheta : ndarray, shape (n_grid,)
        Samples of one period on ``[0, period)``.
    trajectory : Trajectory
        Callable ``tau -> (theta, theta')``.
    status : int
        0 converged; 1 converged, but not unique (full stick);
        -1 not converged; -2 integration failure.
    message : str
    residual : float
        ``max |P(x) - x|`` at the returned state.
    n_periods : int
        Period-map evaluations (work counter).
    n_events : int
        Events (theta'=0, stick exits, piece boundaries) in the final period.
    n_fev : int
        Right-hand-side evaluations in total.
    time : float
        Wall time [s].
    """

    omega: float
    period: float
    nu: int
    state0: np.ndarray
    theta_rms: float
    theta_rms_ac: float
    theta_mean: float
    theta_max_abs: float
    stick_fraction: float
    n_stick_intervals: int
    e_friction: float
    e_viscous: float
    w_forcing: float
    harmonics: np.ndarray
    grid_tau: np.ndarray
    grid_theta: np.ndarray
    grid_dtheta: np.ndarray
    trajectory: Trajectory = field(repr=False)
    status: int = 0
    message: str = ""
    residual: float = float("nan")
    n_periods: int = 0
    n_events: int = 0
    n_fev: int = 0
    time: float = 0.0

    @property
    def success(self) -> bool:
        return self.status >= 0

    @property
    def energy_residual(self) -> float:
        """``W_forcing - E_friction - E_viscous`` (0 for a periodic orbit)."""
        return self.w_forcing - self.e_friction - self.e_viscous


# ============================================================================
# the integrator
# ============================================================================
class _Oscillator:
    def __init__(self, omega, normal_load, zeta, tp, r_mu, forcing_phase, nu,
                 rtol, atol, stick_samples):
        self.omega = _positive("omega", omega)
        self.zeta = _finite("zeta", zeta)
        if self.zeta < 0:
            raise ValueError(f"zeta must be >= 0, got {self.zeta!r}")
        self.tp = _finite("tp", tp)
        self.r_mu = _finite("r_mu", r_mu)
        if self.r_mu < 0:
            raise ValueError(f"r_mu must be >= 0, got {self.r_mu!r}")
        self.phase = _finite("forcing_phase", forcing_phase)
        if isinstance(nu, bool) or not isinstance(nu, (int, np.integer)) or nu < 1:
            raise ValueError(f"nu must be an integer >= 1, got {nu!r}")
        self.nu = int(nu)
        self.rtol = _positive("rtol", rtol)
        self.atol = _positive("atol", atol)
        if isinstance(normal_load, (int, float, np.floating, np.integer)):
            nl = _finite("normal_load", normal_load)
            if nl < 0:
                raise ValueError(f"normal_load (constant) must be >= 0, got {nl!r}")
        self.period = self.nu * TWO_PI / self.omega
        self.pieces, w_max = _build_pieces(normal_load, self.omega, self.r_mu,
                                           self.period, self.nu)
        # sampling step for stick-exit brackets: resolve forcing and load harmonics
        fast = max(self.omega, w_max)
        self.dt_sample = min(TWO_PI / self.omega / stick_samples, TWO_PI / fast / 24)
        self.n_fev = 0

    # -- helpers --------------------------------------------------------------
    def g(self, t):
        return self.tp * math.sin(self.omega * t + self.phase)

    def _rhs_factory(self, piece, s):
        tp, om, ph, z2 = self.tp, self.omega, self.phase, 2.0 * self.zeta
        if piece.kind == "zero" or s == 0:
            def rhs(t, y):
                return [y[1], tp * math.sin(om * t + ph) - z2 * y[1] - y[0]]
        elif piece.kind == "const":
            sf = s * piece.c

            def rhs(t, y):
                return [y[1], tp * math.sin(om * t + ph) - z2 * y[1] - y[0] - sf]
        else:
            fs = piece.scalar

            def rhs(t, y):
                return [y[1], tp * math.sin(om * t + ph) - z2 * y[1] - y[0] - s * fs(t)]
        return rhs

    def _integrate(self, piece, t0, t1, y0, s, dense):
        rhs = self._rhs_factory(piece, s)
        events = None
        if s != 0 and y0[1] == 0.0:
            # Slip from rest: s*theta' vanishes at t0 itself, and scipy would
            # report that trivial root whenever the first step overshoots the
            # genuine return to theta' = 0.  s*theta'/(t - t0) has the same
            # later roots but starts at the (positive) initial acceleration.
            a0 = max(s * rhs(t0, y0)[1], 1e-300)

            def ev(t, y):
                dt = t - t0
                return s * y[1] / dt if dt > 0.0 else a0
            ev.terminal = True
            ev.direction = -1.0
            events = ev
        elif s != 0:
            def ev(t, y):
                return s * y[1]
            ev.terminal = True
            ev.direction = -1.0
            events = ev
        res = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=self.rtol,
                        atol=self.atol, events=events, dense_output=dense)
        self.n_fev += res.nfev
        if res.status < 0:
            raise RuntimeError(f"solve_ivp failed on [{t0}, {t1}]: {res.message}")
        hit = res.status == 1
        return res, hit

    def _stick_exit(self, piece, ta, tb, th):
        """First time in [ta, tb] where F - |g| < 0, or None."""
        tp, om, ph = self.tp, self.omega, self.phase

        def h(t):
            return piece.scalar(t) - abs(tp * math.sin(om * t + ph) - th)

        if h(ta) < 0:
            return ta
        n = max(8, int(math.ceil((tb - ta) / self.dt_sample)))
        ts = np.linspace(ta, tb, n + 1)
        hv = piece.vector(ts) - np.abs(tp * np.sin(om * ts + ph) - th)
        neg = np.nonzero(hv < 0)[0]
        j = int(neg[0]) if neg.size else n + 1
        lo = hi = None
        if j <= n:
            lo, hi = ts[j - 1], ts[j]
        # shallow dips between samples: polish local minima before the first sign change
        scale = 0.05 * (abs(tp) + float(np.max(np.abs(hv))) + 1e-300)
        last = min(j, n)
        if last >= 2:
            inner = hv[1:last]
            cand = np.nonzero((inner <= hv[0:last - 1]) & (inner <= hv[2:last + 1]) & (inner < scale))[0] + 1
            for i in cand:
                r = minimize_scalar(h, bounds=(ts[i - 1], ts[i + 1]), method="bounded",
                                    options={"xatol": 1e-14})
                if r.fun < 0:
                    lo, hi = ts[i - 1], float(r.x)
                    if h(lo) < 0:   # dip started in the previous cell
                        lo = ts[i - 2] if i >= 2 else ta
                    break
        if lo is None:
            return None
        if h(lo) < 0:
            return lo
        r = brentq(h, lo, hi, xtol=1e-15, rtol=1e-15)
        # make sure friction is really exceeded at the exit (avoids re-sticking loops)
        step = max(abs(r), 1.0) * 2.2e-16
        while h(r) >= 0 and r < hi:
            r = min(r + step, hi)
            step *= 2.0
        return r

    # -- one period -----------------------------------------------------------
    def run_period(self, y0, record=False, max_events=20000):
        """Integrate one response period from tau = 0.

        Returns
        -------
        y_end : ndarray, shape (2,)
        info : dict with "segments" (if record), "n_events"
        """
        th, v = float(y0[0]), float(y0[1])
        t = 0.0
        segments = []
        n_events = 0
        for piece in self.pieces:
            t = piece.t0
            while piece.t1 - t > 1e-14 * self.period:
                n_events += 1
                if n_events > max_events:
                    raise RuntimeError(f"more than max_events={max_events} events in one period")
                if piece.kind == "zero":
                    res, _ = self._integrate(piece, t, piece.t1, [th, v], 0, record)
                    if record:
                        segments.append((t, piece.t1, "free", res.sol))
                    th, v = res.y[0, -1], res.y[1, -1]
                    t = piece.t1
                    break
                if v == 0.0:
                    gval = self.g(t) - th
                    fval = piece.scalar(t)
                    if abs(gval) <= fval:
                        te = self._stick_exit(piece, t, piece.t1, th)
                        t_end = piece.t1 if te is None else te
                        if record and t_end > t:
                            segments.append((t, t_end, "stick", th))
                        t = t_end
                        if te is None:
                            break
                        gval = self.g(t) - th
                    s = 1 if gval >= 0 else -1
                else:
                    s = 1 if v > 0 else -1
                if _log.isEnabledFor(logging.DEBUG):
                    _log.debug("slip from t=%.17g s=%d theta=%.17g theta'=%.3g g=%.6g F=%.6g",
                               t, s, th, v, self.g(t) - th, piece.scalar(t))
                res, hit = self._integrate(piece, t, piece.t1, [th, v], s, record)
                if record:
                    segments.append((t, float(res.t[-1]), "slip", res.sol))
                th, v = float(res.y[0, -1]), float(res.y[1, -1])
                t = float(res.t[-1])
                if hit:
                    v = 0.0   # exact zero: the stick/reversal decision is made above
                else:
                    t = piece.t1
                    break
        info = {"n_events": n_events}
        if record:
            info["segments"] = _merge_segments(segments)
        return np.array([th, v]), info


def _merge_segments(segments):
    out = [s for s in segments if s[1] > s[0]]
    return out


def _seg_nodes(sol, t0, t1):
    """Gauss-Legendre nodes/weights covering [t0, t1] following solver steps."""
    ts = np.asarray(sol.ts)
    ts = ts[(ts > t0) & (ts < t1)]
    brk = np.concatenate(([t0], ts, [t1]))
    a, b = brk[:-1], brk[1:]
    half = 0.5 * (b - a)
    nodes = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X
    weights = half[:, None] * _GL_W
    return nodes.ravel(), weights.ravel()


def _postprocess(osc, segments, n_harmonics, n_grid):
    T = osc.period
    om, ph, tp = osc.omega, osc.phase, osc.tp
    wh = np.arange(1, n_harmonics + 1) * om / osc.nu
    s1 = s2 = 0.0
    hs = np.zeros(n_harmonics)
    hc = np.zeros(n_harmonics)
    e_fr = e_visc = w_f = 0.0
    stick_time = 0.0
    stick_flags = []
    ext = [0.0]
    piece_starts = np.array([p.t0 for p in osc.pieces])
    for (t0, t1, kind, payload) in segments:
        stick_flags.append((t0, t1, kind == "stick"))
        if kind == "stick":
            th = payload
            dt = t1 - t0
            s1 += th * dt
            s2 += th * th * dt
            if n_harmonics:
                hs += th * (np.cos(wh * t0) - np.cos(wh * t1)) / wh
                hc += th * (np.sin(wh * t1) - np.sin(wh * t0)) / wh
            stick_time += dt
            ext.append(abs(th))
            continue
        x, w = _seg_nodes(payload, t0, t1)
        y = payload(x)
        th, v = y[0], y[1]
        s1 += w @ th
        s2 += w @ (th * th)
        if n_harmonics:
            wt = np.multiply.outer(x, wh)
            hs += (w * th) @ np.sin(wt)
            hc += (w * th) @ np.cos(wt)
        e_visc += 2 * osc.zeta * (w @ (v * v))
        w_f += w @ (tp * np.sin(om * x + ph) * v)
        if kind == "slip":
            piece = osc.pieces[int(np.searchsorted(piece_starts, 0.5 * (t0 + t1), side="right") - 1)]
            e_fr += w @ (piece.vector(x) * np.abs(v))
        ya = payload(t0)
        yb = payload(t1)
        ext.extend([abs(ya[0]), abs(yb[0])])
        # extrema inside the segment (theta' changes sign inside free segments
        # and at sampled level anywhere): refine on a fine grid
        xs = np.linspace(t0, t1, 64)
        vs = payload(xs)[1]
        for i in np.nonzero(np.sign(vs[:-1]) * np.sign(vs[1:]) < 0)[0]:
            r = brentq(lambda tt: payload(tt)[1], xs[i], xs[i + 1], xtol=1e-15)
            ext.append(abs(payload(r)[0]))
        ext.append(float(np.max(np.abs(th))))
    mean = s1 / T
    ms = s2 / T
    rms = math.sqrt(max(ms, 0.0))
    rms_ac = math.sqrt(max(ms - mean * mean, 0.0))
    harm = np.empty(2 * n_harmonics + 1)
    harm[0] = mean
    harm[1::2] = 2.0 * hs / T
    harm[2::2] = 2.0 * hc / T
    # cyclic count of stick intervals
    n_stick = 0
    prev_stick = False
    prev_end = None
    for (t0, t1, st) in stick_flags:
        if st and not (prev_stick and prev_end is not None and abs(t0 - prev_end) <= 1e-12 * T):
            n_stick += 1
        prev_stick, prev_end = st, t1
    if n_stick > 1 and stick_flags[0][2] and stick_flags[-1][2]:
        n_stick -= 1   # the interval wraps around tau = 0
    traj = Trajectory(T, segments)
    gt = np.linspace(0.0, T, n_grid, endpoint=False)
    gth, gdth = traj(gt)
    return dict(theta_rms=rms, theta_rms_ac=rms_ac, theta_mean=mean,
                theta_max_abs=float(max(ext)), stick_fraction=stick_time / T,
                n_stick_intervals=n_stick, e_friction=float(e_fr), e_viscous=float(e_visc),
                w_forcing=float(w_f), harmonics=harm, grid_tau=gt, grid_theta=gth,
                grid_dtheta=gdth, trajectory=traj)


def _linear_guess(osc):
    """State at tau = 0 of the frictionless linear steady state (initial guess)."""
    om, z = osc.omega, osc.zeta
    hden = complex(1 - om * om, 2 * z * om)
    if abs(hden) < 1e-12:
        return np.zeros(2)
    # theta = Im(tp e^{i(om t + ph)} / hden)
    zc = osc.tp * complex(math.cos(osc.phase), math.sin(osc.phase)) / hden
    return np.array([zc.imag, (1j * om * zc).imag])


# ============================================================================
# public API
# ============================================================================
def period_map(state0, omega, normal_load, *, zeta=0.07, tp=1.0, r_mu=1.0,
               forcing_phase=0.0, nu=1, rtol=1e-12, atol=1e-12):
    """Apply the period map once.

    Parameters
    ----------
    state0 : array_like, shape (2,)
        ``(theta, theta')`` at ``tau = 0``.
    omega, normal_load, zeta, tp, r_mu, forcing_phase, nu, rtol, atol
        As in :func:`solve_periodic`.

    Returns
    -------
    ndarray, shape (2,)
        State at ``tau = nu*2*pi/omega``.
    """
    osc = _Oscillator(omega, normal_load, zeta, tp, r_mu, forcing_phase, nu, rtol, atol, 512)
    return osc.run_period(_check_state(state0))[0]


def _check_state(x):
    x = np.asarray(x, dtype=float)
    if x.shape != (2,) or not np.all(np.isfinite(x)):
        raise ValueError(f"state0 must be a finite array of shape (2,), got {x!r}")
    return x


def solve_periodic(omega, normal_load, *, zeta=0.07, tp=1.0, r_mu=1.0,
                   forcing_phase=0.0, nu=None, state0=None, n_harmonics=10,
                   n_grid=512, tol=1e-11, n_plain=3, max_newton=20,
                   max_periods=400, rtol=1e-12, atol=1e-12,
                   stick_samples=512) -> ReferenceResult:
    """Periodic steady state of the stick-slip oscillator (exact oracle).

    Parameters
    ----------
    omega : float
        Forcing frequency ``Omega > 0``.
    normal_load : float, loads.RectangularPulse or loads.FourierLoad
        ``N(tau)``; a float is a constant load.  The friction limit is
        ``r_mu*N`` (clipped or raw for a FourierLoad per its ``clip``).
    zeta : float
        Viscous damping ratio (>= 0), default 0.07.
    tp : float
        Forcing amplitude, default 1.
    r_mu : float
        ``r*mu_s`` (>= 0), default 1.
    forcing_phase : float
        Forcing is ``tp*sin(omega*tau + forcing_phase)`` (``pi/2`` -> cosine).
    nu : int, optional
        Sub-harmonic index of the response, period ``nu*2*pi/omega``; must
        be a multiple of the load's ``kappa``.  Default: ``kappa`` (1 for
        PWM and constant loads).
    state0 : array_like, shape (2,), optional
        Initial guess ``(theta, theta')`` at ``tau = 0`` (warm start); default
        the frictionless linear response.
    n_harmonics : int
        Number of harmonic pairs in ``harmonics`` (>= 0).
    n_grid : int
        Samples in ``grid_*`` (>= 1).
    tol : float
        Fixed-point tolerance on ``max|P(x) - x| / max(1, max|x|)``.
    n_plain : int
        Plain iterations before Newton.
    max_newton, max_periods : int
        Newton iterations and total period-map budget.
    rtol, atol : float
        DOP853 tolerances.
    stick_samples : int
        Minimum samples per forcing period when bracketing stick exits.

    Returns
    -------
    ReferenceResult
    """
    t_start = time.perf_counter()
    if nu is None:
        nu = getattr(normal_load, "kappa", 1)
    if isinstance(n_harmonics, bool) or not isinstance(n_harmonics, (int, np.integer)) or n_harmonics < 0:
        raise ValueError(f"n_harmonics must be an integer >= 0, got {n_harmonics!r}")
    if not isinstance(n_grid, (int, np.integer)) or n_grid < 1:
        raise ValueError(f"n_grid must be an integer >= 1, got {n_grid!r}")
    tol = _positive("tol", tol)
    osc = _Oscillator(omega, normal_load, zeta, tp, r_mu, forcing_phase, nu, rtol, atol,
                      stick_samples)
    x = _linear_guess(osc) if state0 is None else _check_state(state0).copy()
    n_periods = 0
    status, message = -1, ""

    def pmap(z):
        nonlocal n_periods
        n_periods += 1
        return osc.run_period(z)[0]

    def resid_norm(z, pz):
        return float(np.max(np.abs(pz - z))) / max(1.0, float(np.max(np.abs(z))))

    def iterate(x, tol_stage, n_plain_stage):
        px = pmap(x)
        r = resid_norm(x, px)
        # plain iterations: cheap, and stick phases contract the map strongly
        for _ in range(n_plain_stage):
            if r <= tol_stage:
                break
            x = px
            px = pmap(x)
            r = resid_norm(x, px)
        # Newton on F(x) = P(x) - x with a forward-difference Jacobian
        it = 0
        while r > tol_stage and it < max_newton and n_periods < max_periods:
            it += 1
            fx = px - x
            jac = np.empty((2, 2))
            for j in range(2):
                hstep = 1e-7 * max(1.0, abs(x[j]))
                xp = x.copy()
                xp[j] += hstep
                jac[:, j] = ((pmap(xp) - xp) - fx) / hstep
            try:
                dx = -np.linalg.solve(jac, fx)
            except np.linalg.LinAlgError:
                break
            lam, accepted = 1.0, False
            for _ in range(6):
                xn = x + lam * dx
                pn = pmap(xn)
                rn = resid_norm(xn, pn)
                if rn < r:
                    x, px, r, accepted = xn, pn, rn, True
                    break
                lam *= 0.5
            if not accepted:
                break
        # fall back to plain iteration (viscous damping and stick usually contract)
        while r > tol_stage and n_periods < max_periods:
            x = px
            px = pmap(x)
            r = resid_norm(x, px)
        return x, px, r

    try:
        if rtol < 1e-9 or atol < 1e-9:
            # coarse stage: the approach to the fixed point does not need the
            # final accuracy, and DOP853 steps grow ~ (tolerance)^(-1/8)
            osc.rtol, osc.atol = max(rtol, 1e-9), max(atol, 1e-9)
            x, px, r = iterate(x, max(tol, 1e-7), n_plain)
            osc.rtol, osc.atol = rtol, atol
            x, px, r = iterate(x, tol, 0)
        else:
            x, px, r = iterate(x, tol, n_plain)
        if r <= tol:
            status, message = 0, "converged"
        else:
            message = f"fixed point not converged: residual {r:.3e} > tol {tol:.1e}"
            _log.warning("omega=%g: %s", osc.omega, message)
        _, info = osc.run_period(x, record=True)
    except RuntimeError as exc:
        dummy = np.full(2 * n_harmonics + 1, np.nan)
        nan = float("nan")
        return ReferenceResult(
            omega=osc.omega, period=osc.period, nu=osc.nu, state0=x, theta_rms=nan,
            theta_rms_ac=nan, theta_mean=nan, theta_max_abs=nan, stick_fraction=nan,
            n_stick_intervals=0, e_friction=nan, e_viscous=nan, w_forcing=nan,
            harmonics=dummy, grid_tau=np.empty(0), grid_theta=np.empty(0),
            grid_dtheta=np.empty(0), trajectory=Trajectory(osc.period, [(0.0, osc.period, "stick", nan)]),
            status=-2, message=f"integration failure: {exc}", n_periods=n_periods,
            n_fev=osc.n_fev, time=time.perf_counter() - t_start)
    post = _postprocess(osc, info["segments"], int(n_harmonics), int(n_grid))
    if status == 0 and post["stick_fraction"] >= 1.0 - 1e-14:
        status = 1
        message = ("full stick: theta' == 0 and every constant theta0 with "
                   "|Tp sin - theta0| <= F for all tau is periodic; the returned "
                   "theta0 is the one reached from the initial guess")
    return ReferenceResult(omega=osc.omega, period=osc.period, nu=osc.nu, state0=np.array(x),
                           status=status, message=message, residual=r,
                           n_periods=n_periods, n_events=info["n_events"], n_fev=osc.n_fev,
                           time=time.perf_counter() - t_start, **post)


def sweep(omegas: Sequence[float], normal_load, *, state0=None, **kwargs) -> list:
    """Solve over an array of frequencies with warm start.

    Parameters
    ----------
    omegas : array_like, shape (M,)
        Frequencies, solved in the given order.
    normal_load : load or callable
        A load (as in :func:`solve_periodic`) or a callable ``omega -> load``
        (e.g. for a fixed *time* delay, whose phase depends on omega).
    state0 : array_like, shape (2,), optional
        Initial guess for the first point; later points start from the
        previous converged state.
    **kwargs
        Passed to :func:`solve_periodic`.

    Returns
    -------
    list of ReferenceResult, length M
    """
    omegas = np.asarray(omegas, dtype=float)
    if omegas.ndim != 1:
        raise ValueError(f"omegas must be 1-D, got shape {omegas.shape}")
    out = []
    x = state0
    for om in omegas:
        load = normal_load(om) if callable(normal_load) else normal_load
        res = solve_periodic(om, load, state0=x, **kwargs)
        out.append(res)
        if res.status >= 0:
            x = res.state0
    return out
