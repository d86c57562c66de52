"""Layer: orbit.  One period of the event-driven (Filippov) flow, :class:`PeriodFlow`.

The vector field, its modes and events are those of :class:`hbcore.orbit.hybrid.HybridSystem`
(module docstring there: the sliding dynamics, the saltation matrices, the assumptions);
:class:`PeriodFlow` integrates it over one period with the variational equations, event by
event, and is what the shooting problem (:mod:`hbcore.orbit.shooting`) and
:func:`hbcore.simulate` solve on.
"""

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import HBError
from ..switching import hybrid_saltation
from .expm import Propagator, expm_batch
from .segments import Closed, Segment, Still, event_kind, merged_terms, segment_groups

__all__ = ["BudgetError", "PeriodFlow", "ZenoError", "expm_batch"]


class ZenoError(HBError):
    """Too many switching events in one period (an accumulation of events, Zeno behaviour)."""


class BudgetError(HBError):
    """A caller's work budget ran out: integrated periods or wall time (:attr:`PeriodFlow.budget`)."""


class PeriodFlow:
    """One period of the event-driven flow from a state (the period map and its Jacobian).

    Parameters
    ----------
    hybrid : HybridSystem
    rtol, atol : float
        ``solve_ivp`` (DOP853) tolerances.
    max_events : int
        Switching events allowed per period; more raise :class:`ZenoError`.
    """

    def __init__(self, hybrid, *, rtol=1e-10, atol=1e-12, max_events=2000, method="DOP853"):
        self.h = hybrid
        self.rtol, self.atol = float(rtol), float(atol)
        self.max_events = int(max_events)
        self.method = method
        self.n_fev = 0
        self._locked = False
        #: ``(max_periods, deadline)`` (``time.monotonic()`` seconds), either ``None``: the work a
        #: caller allows (``refine(max_periods=, max_time=)``); :class:`BudgetError` beyond it.
        self.budget = None
        self.n_periods = 0
        #: The saltation matrix of the last event applied (``None`` without the variational equations).
        self.saltation = None
        self._propagators = {}  # segment matrix (bytes) -> Propagator
        #: limits given as series (:meth:`hbcore.CoulombSwitching.limit_harmonics`): segment matrices by (modes, piece)
        self._series_laws = any(getattr(t.law, "piecewise_harmonic", False) for t in hybrid.switching)
        self._series_segments = {}
        self._limit_segments = {}  # (modes, the slipping limits' values on a piece) -> segment matrix data

    def _check_budget(self, new_period=False):
        if self.budget is None:
            return
        max_periods, deadline = self.budget
        if new_period:
            self.n_periods += 1
            if max_periods is not None and self.n_periods > max_periods:
                raise BudgetError(f"the budget of {max_periods} integrated periods (`max_periods`) ran out")
        if deadline is not None and time.monotonic() > deadline:
            raise BudgetError(f"the wall-time budget (`max_time`) ran out after {self.n_periods} integrated periods")

    def _events(self, t0, y0, modes):
        h = self.h
        n = h.n
        evs = []
        for j, term in enumerate(h.switching):
            s, w = modes[j], term.w
            if s != 0:
                start_zero = abs(float(w @ y0[n:2 * n])) <= 1e-12 * (1.0 + float(np.max(np.abs(y0[n:2 * n]))))

                def ev(t, z, s=s, w=w, start_zero=start_zero):
                    v = s * float(w @ z[n:2 * n])
                    if start_zero:
                        # a slip that starts from v = 0 (reversal, stick exit): same roots, positive
                        # start, so the start itself is not taken for an event
                        return 1.0 if t <= t0 else v / (t - t0)
                    return v

                ev.terminal, ev.direction = True, -1
                ev.velocity = (s, w, start_zero)  # what _exponential evaluates on a whole grid at once
                evs.append(("v", j, ev))
            else:
                for side in (1, -1):
                    def ev(t, z, j=j, w=w, side=side):
                        _, lam, _ = h.evaluate(t, z[:2 * n], modes)
                        lo, hi = h.interval(j, float(w @ z[:n]), t)
                        return (hi - lam[j]) if side > 0 else (lam[j] - lo)

                    ev.terminal, ev.direction = True, -1
                    evs.append(("exit", j, ev, side))
        for k, term in enumerate(h.stateful):
            mode = h.state_modes(modes, k)
            for key, direction in term.law.guards(mode):
                def ev(t, z, k=k, mode=mode, key=key):
                    return h.law_guard(k, mode, key, z, t)[0]

                ev.terminal, ev.direction = True, direction
                evs.append(("guard", k, ev, key))
        return evs

    def _integrate(self, t0, t1, y0, Phi0, modes, variational, dense):
        h = self.h
        m = h.dim
        if h.closed_form and t1 - t0 > 1e-14 * h.period and not h.mode_data(modes)["frozen"]:
            out = self._exponential(t0, t1, y0, Phi0, modes, variational)
            if out is not None:
                return out
        if variational and h.linear_modes:
            # A is constant in a mode (linear M, C, K; branches ±F(τ)): Φ = expm(A Δτ) Φ0 exactly,
            # and only the state is integrated (cheaper steps, step size set by y alone)
            te, y, _, ev, sol = self._integrate(t0, t1, y0, None, modes, False, dense)
            if te - t0 <= 0:
                return te, y, Phi0, ev, sol
            A = h.mode_data(modes)["A_lin"]
            return te, y, expm_batch((A * (te - t0))[None])[0] @ Phi0, ev, sol  # numpy Padé: fast for 2x2

        n2 = 2 * h.n
        if variational:
            def rhs(t, z):
                qdd, _, A = h.evaluate(t, z[:m], modes, jac=True)
                parts = [z[h.n:n2], qdd]
                if h.n_states:
                    parts.append(h.rates(t, z[:m], modes)[0])
                parts.append((A @ z[m:].reshape(m, m)).ravel())
                return np.concatenate(parts)
            z0 = np.concatenate([y0, Phi0.ravel()])
        else:
            def rhs(t, z):
                qdd, _, _ = h.evaluate(t, z, modes)
                if h.n_states:
                    return np.concatenate([z[h.n:n2], qdd, h.rates(t, z, modes)[0]])
                return np.concatenate([z[h.n:n2], qdd])
            z0 = y0
        jac = None
        if not variational and self.method in ("Radau", "BDF", "LSODA"):
            def jac(t, z):  # stiff regularised laws: the implicit methods get A(τ) itself
                return h.evaluate(t, z, modes, jac=True)[2]
        if t1 - t0 <= 1e-14 * h.period:  # nothing left of this piece
            return t1, y0, Phi0, None, Still(y0, m)
        h.piece = (t0, t1)
        evs = [] if self._locked else self._events(t0, y0, modes)
        if h.mode_data(modes)["frozen"]:
            return self._frozen(t0, t1, y0, Phi0, evs, variational, m)
        # a sticking contact (or slider) barely moves the state: bound the step so exits are found
        max_step = h.stick_max_step if any(s == 0 for s in modes) else np.inf
        sol = solve_ivp(rhs, (t0, t1), z0, method=self.method, rtol=self.rtol, atol=self.atol,
                        events=[e[2] for e in evs] or None, dense_output=dense, max_step=max_step,
                        **({"jac": jac} if jac is not None else {}))
        self.n_fev += sol.nfev
        if sol.status == -1:
            raise RuntimeError(f"solve_ivp failed at τ={sol.t[-1]:.6g}: {sol.message}")
        hit = None
        if sol.status == 1:
            for k, e in enumerate(evs):
                if sol.t_events[k].size:
                    te = float(sol.t_events[k][0])
                    if hit is None or te < hit[0]:
                        hit = (te, k, sol.y_events[k][0])
        if hit is None:
            z = sol.y[:, -1]
            return float(sol.t[-1]), z[:m].copy(), (z[m:].reshape(m, m) if variational else None), None, sol
        te, k, z = hit
        return te, z[:m].copy(), (z[m:].reshape(m, m).copy() if variational else None), evs[k], sol

    def _exponential(self, t0, t1, y0, Phi0, modes, variational):
        """Closed-form segment of a linear mode with constant limits: ``z = (y, cos ω_kτ, sin ω_kτ, 1)``
        obeys ``z' = Â z`` with a constant ``Â``, so ``z(τ) = expm(Â(τ−τ0)) z(τ0)``; events are
        bracketed on a grid (64 points a period) and polished by ``brentq``; ``Φ`` is the
        leading block of the same exponential.  A limit given as a series
        (:meth:`hbcore.CoulombSwitching.limit_harmonics`) adds its harmonics to the ``ω_k`` (the
        grid then has 8 points a period of the highest); ``None`` when ``Â`` has no usable
        eigendecomposition (the caller integrates the segment instead)."""
        from scipy.optimize import brentq

        h = self.h
        n, m = h.n, h.dim
        h.piece = (t0, t1)
        c = h.mode_data(modes)
        tm = 0.5 * (t0 + t1)
        # a series limit is one trigonometric polynomial a piece between breaks: its segment matrix
        # (and propagator) is built once a mode set and piece, not at every segment and Newton step
        piece = (tuple(modes), int(np.searchsorted(h.breaks, tm))) if self._series_laws else None
        built = self._series_segments.get(piece) if piece is not None else None
        if built is None:
            built = self._piece_matrix(modes, tm, c) if piece is not None else self._segment_matrix(modes, tm, c)
            if piece is not None:
                self._series_segments[piece] = built
        Ah, wks, w_top, series, prop = built
        z0 = np.empty(m + 2 * wks.size + 1)  # (y, cos ω_kτ0, sin ω_kτ0 for each k, 1)
        z0[:m] = y0
        z0[m:-1:2] = np.cos(wks * t0)
        z0[m + 1:-1:2] = np.sin(wks * t0)
        z0[-1] = 1.0
        if series and prop.V is None:
            # no eigendecomposition: a Padé exponential of the (size, size) matrix at every grid
            # time would cost more than integrating the segment
            return None

        # a series limit: only the state rows are evaluated on the grid (the harmonic states are
        # cos/sin of τ, not needed), on 8 points a period of its highest harmonic
        orbit = prop.orbit(z0, head=m if series else None)

        def states(ts):
            return orbit(np.asarray(ts) - t0)  # (k, size)

        evs = [] if self._locked else self._events(t0, y0, modes)
        k = max(3, int(math.ceil(64 * (t1 - t0) / h.period)) + 1)
        if h.affine_states and prop.w is not None:  # 16 points a period of the segment's fastest mode
            k = max(k, int(math.ceil(16 * float(np.abs(prop.w.imag).max()) * (t1 - t0) / (2 * math.pi))) + 1)
        if series:
            k = max(k, int(math.ceil(8 * w_top * (t1 - t0) / (2 * math.pi))) + 1)
        grid = np.linspace(t0, t1, k)
        Z = states(grid)
        hit, found = None, []
        for e in evs:
            fn = e[2]
            if e[0] == "guard" and h.affine_states:  # an affine guard: its gradient at y0 holds everywhere
                g0, grad, _ = h.guard_gradient(e[1], h.state_modes(modes, e[1]), e[3], y0, t0)
                g = g0 + (Z[:, :m] - y0) @ grad
                fn = lambda t, z, g0=g0, grad=grad: g0 + (z - y0) @ grad  # noqa: E731
            elif e[0] == "v":
                # a velocity's sign on the whole grid in one product (the grid only brackets the
                # roots; each is polished on the scalar function below); 1 DOF: the scalar's digits
                side, w, start_zero = fn.velocity
                g = side * (Z[:, n:2 * n] @ w)
                if start_zero:  # as the scalar function: 1 at the start, v/(τ − τ0) after it
                    after = grid > t0
                    g = np.where(after, g, 1.0)
                    g[after] /= grid[after] - t0
            else:
                g = np.array([fn(t, z[:m]) for t, z in zip(grid, Z)])
            bad = np.nonzero(g[1:] <= 0)[0]
            if bad.size:
                found.append((int(bad[0]) + 1, e, fn, g))
        # a root bracketed in a later grid interval lies strictly after every root of the first
        # bracketing interval: only those are polished
        first = min((f[0] for f in found), default=None)
        for i, e, fn, g in found:
            if i != first:
                continue
            # a root in the first interval may be a graze (a slip that ends as it starts: the sign of
            # a velocity of size O(τ³) decides): polished on the Padé form there, as it always was
            at = states if i > 1 else (lambda ts: expm_batch(Ah[None] * (np.asarray(ts) - t0)[:, None, None]) @ z0)
            f = lambda t, fn=fn, at=at: fn(t, at(np.array([t]))[0][:m])  # noqa: E731
            te = grid[i] if g[i] == 0 or f(grid[i - 1]) <= 0 else brentq(f, grid[i - 1], grid[i], xtol=1e-15, rtol=1e-15)
            if hit is None or te < hit[0]:
                hit = (te, e)
        te, ev = (t1, None) if hit is None else hit
        self.n_fev += k
        if series:
            # the harmonic states do not act on the state block: its exponential is that of A's
            # (m, m) block, the state at te the grid formula's; Gauss steps 2 a period of the
            # highest harmonic for the measures' quadrature (8-point Gauss: 1e-15 of that harmonic)
            y = states(np.array([te]))[0, :m].copy()
            Phi = expm_batch((Ah[:m, :m] * (te - t0))[None])[0] @ Phi0 if variational else None
            steps = max(32, int(math.ceil(2 * w_top * (te - t0) / (2 * math.pi))))
            return te, y, Phi, ev, Closed(states, t0, te, m, Ah[:m, :m].copy() if h.affine_states else None, steps)
        E = prop.matrix(te - t0)
        y = (E @ z0)[:m]
        Phi = E[:m, :m] @ Phi0 if variational else None
        return te, y, Phi, ev, Closed(states, t0, te, m, Ah[:m, :m].copy() if h.affine_states else None)

    def _limits(self, modes, tm):
        """Per switching element: ``None`` (sticking), the series of its slipping limit on the piece
        of ``tm`` (:meth:`~hbcore.CoulombSwitching.limit_harmonics`) or ``(None, branch force)``."""
        h = self.h
        out = []
        for j, term in enumerate(h.switching):
            sw = term.law
            if modes[j] == 0:
                out.append(None)
                continue
            lim = sw.limit_harmonics(tm, h.omega) if getattr(sw, "piecewise_harmonic", False) else None
            out.append(lim if lim is not None else (None, sw.branch(modes[j], 0.0, 0.0, tm, h.omega)[0]))
        return out

    def _piece_matrix(self, modes, tm, c):
        """:meth:`_segment_matrix` of a piece of a series limit, shared by the pieces whose limits are
        the same (a clipped load's positive pieces all carry the load's own series, its clipped ones
        zero: two or three matrices a mode set, not one a piece).  Valid where the segment matrix
        depends on ``tm`` through the limits alone (no affine sliders)."""
        if self.h.affine_states:
            return self._segment_matrix(modes, tm, c)
        lims = self._limits(modes, tm)
        key = (tuple(modes),) + tuple(None if lim is None else tuple(
            v if v is None or isinstance(v, float) else np.asarray(v, dtype=float).tobytes() for v in lim)
            for lim in lims)
        built = self._limit_segments.get(key)
        if built is None:
            if len(self._limit_segments) > 256:
                self._limit_segments.clear()
            built = self._limit_segments[key] = self._segment_matrix(modes, tm, c, lims)
        return built

    def _segment_matrix(self, modes, tm, c, lims=None):
        """``(Â, frequencies of its (cos, sin) states, highest of them, a series limit?, Propagator)``
        of the closed-form segment in ``modes`` at the piece of time ``tm`` (``c``: the mode data;
        ``lims``: :meth:`_limits` there, when known)."""
        h = self.h
        n, m = h.n, h.dim
        P = c["P"] if c["P"] is not None else np.eye(n)
        rconst = h.const_force.copy()
        series = []  # (freqs, sin amplitudes (k, n), cos amplitudes (k, n)) of slipping limits given as series
        if lims is None:
            lims = self._limits(modes, tm)
        for j, (term, lim) in enumerate(zip(h.switching, lims)):
            w = term.w
            if lim is None:  # sticking
                continue
            if lim[0] is None:  # a limit constant on the piece: its branch force
                rconst = rconst - w * lim[1]
            else:  # the branch side·F(τ) with F a series: its constant and its harmonics as forcing
                c0, fk, a, b = lim
                rconst = rconst - w * (modes[j] * c0)
                series.append((fk, -modes[j] * np.outer(a, w), -modes[j] * np.outer(b, w)))
        freqs = [(wk, a, None) for wk, a in h.sin_terms] + [(wk, None, a) for wk, a in h.cos_terms]
        w_top = 0.0
        if series:
            freqs = merged_terms(freqs, series, n)
            w_top = max((abs(wk) for wk, _, _ in freqs), default=0.0)
        size = m + 2 * len(freqs) + 1
        Ah = np.zeros((size, size))
        B = P @ h.Minv
        if h.affine_states:  # affine sliders: the field is A y + g + the forcing's harmonics
            zero = np.zeros(m)
            Ah[:m, :m] = h.evaluate(tm, zero, modes, jac=True)[2]
            g = h.field(tm, zero, modes)
            g[n:2 * n] -= h.Minv @ (h.forcing(tm) - h.const_force)
            Ah[:m, size - 1] = g
        else:
            Ah[:m, :m] = c["A_lin"]
        for k, (wk, a_sin, a_cos) in enumerate(freqs):
            ic, is_ = m + 2 * k, m + 2 * k + 1  # (cos ω τ, sin ω τ)' = (−ω sin, ω cos)
            Ah[ic, is_], Ah[is_, ic] = -wk, wk
            if a_sin is not None:
                Ah[n:2 * n, is_] = B @ a_sin
            if a_cos is not None:
                Ah[n:2 * n, ic] = B @ a_cos
        if not h.affine_states:
            Ah[n:m, size - 1] = B @ rconst
        # the same segment matrices recur at every Newton step (same modes, same pieces): one
        # decomposition each
        key = Ah.tobytes()
        prop = self._propagators.get(key)
        if prop is None:
            if len(self._propagators) > 256:
                self._propagators.clear()
            prop = self._propagators[key] = Propagator(Ah)
        return Ah, np.array([float(wk) for wk, _, _ in freqs]), w_top, bool(series), prop

    def _frozen(self, t0, t1, y0, Phi0, evs, variational, m):
        """Every coordinate locked (sticking directions span the space): the state is constant,
        ``Φ(τ) = [[I, (τ−τ0)I], [0, I]] Φ0``, and the exits are roots of functions of τ alone,
        bracketed on a grid of a quarter of the sticking step and polished by ``brentq``."""
        from scipy.optimize import brentq

        n = self.h.n
        z = np.asarray(y0, dtype=float)
        k = max(2, int(math.ceil((t1 - t0) / (self.h.stick_max_step / 4))) + 1)
        grid = np.linspace(t0, t1, k)
        hit = None
        many = self._margins_on_grid(grid, z, evs)
        for idx, e in enumerate(evs):
            fn = e[2]
            g = many[idx] if many is not None else np.array([fn(t, z) for t in grid])
            self.n_fev += k
            bad = np.nonzero(g <= 0)[0]
            if bad.size:
                i = int(bad[0])
                if i == 0 or g[i] == 0:
                    te = grid[i]
                else:
                    te = brentq(lambda t: fn(t, z), grid[i - 1], grid[i], xtol=1e-15, rtol=1e-15)
                if hit is None or te < hit[0]:
                    hit = (te, e)
        te, ev = (t1, None) if hit is None else hit
        Phi = None
        if variational:
            U = np.eye(m)
            U[:n, n:] = (te - t0) * np.eye(n)
            Phi = U @ Phi0
        return te, z.copy(), Phi, ev, Still(z, m)

    def _margins_on_grid(self, grid, z, evs):
        """Exit margins of a locked state at all grid times in one pass, or ``None`` (then the
        scalar event functions are sampled): needs no smooth elements, every element sticking."""
        h = self.h
        if h.smooth or h.multi or h.stateful or any(e[0] != "exit" for e in evs):
            return None
        n = h.n
        q = z[:n]
        p = np.broadcast_to(h.const_force[:, None], (n, grid.size)).copy()
        if h.sin_terms:
            p += h.amp_sin @ np.sin(np.outer(h.w_sin, grid))
        if h.cos_terms:
            p += h.amp_cos @ np.cos(np.outer(h.w_cos, grid))
        r = p - (h.K @ q)[:, None]
        modes = (0,) * len(h.switching)
        c = h.mode_data(modes)
        lam = c["Ginv_Wt"] @ (h.Minv @ r)  # (n_stuck, k), stuck = all elements here
        d = 1e-12 * h.period
        a, b = h.piece if h.piece is not None else (grid[0], grid[-1])
        tl = np.clip(grid, a + d, b - d)
        out = []
        cache = {}
        for e in evs:
            j, side = e[1], e[3]
            if j not in cache:
                term = h.switching[j]
                cache[j] = term.law.stick_intervals(float(term.w @ q), tl, h.omega)
            lo, hi = cache[j]
            row = c["stuck"].index(j)
            out.append((hi - lam[row]) if side > 0 else (lam[row] - lo))
        return out

    def run(self, y0, *, variational=True, record=False, locked=False, vtol=None):
        """Integrate one period from ``y0`` (at τ = 0).

        Parameters
        ----------
        y0 : ndarray, shape (2n,)
        variational : bool
            Also integrate ``Φ`` (with saltation).
        record : bool
            Keep the dense segments and the event list.
        locked : bool
            Every switching element sticks the whole period (no exits): the locked dynamics of a
            fully stuck orbit.
        vtol : float, optional
            ``|v_e| <= vtol`` at τ = 0 counts as on the switching surface.

        Returns
        -------
        dict
            ``y`` (2n,) at τ = T, ``Phi`` (2n, 2n) or None, ``events`` (list of dicts),
            ``segments``, ``stick_time`` per element, ``modes0``, ``fully_stuck``; with ``record``
            and ``variational`` also ``jumps``: ``(k, S)`` for every saltation ``S`` applied to
            ``Φ`` before segment ``k`` (at its start time), in order.
        """
        h = self.h
        m = h.dim
        nsw = h.n_switching
        T = h.period
        self._check_budget(new_period=True)
        self._locked = bool(locked)
        y = np.array(y0, dtype=float)
        if vtol is None:
            vtol = 1e-11 * (1.0 + float(np.max(np.abs(y))))
        Phi = np.eye(m) if variational else None
        if locked:
            modes = (0,) * len(h.switching)
        else:
            modes = h.initial_modes(0.0, y, vtol)
        jumps = []  # (index of the next segment, saltation) of every jump of Φ (hbcore.orbit.bloch)
        if any(s == 0 for s in modes[:nsw]):
            S0 = h.stick_projector(modes)
            y = S0 @ y if np.any(y[h.n:] != 0) else y  # on the surface (the M-orthogonal projection)
            Phi = S0 @ Phi if variational else None
            jumps.append((0, S0))
        modes0 = modes
        events, segments = [], []
        stick_time = np.zeros(len(modes))  # Filippov elements, then the stateful components
        t = 0.0
        n_events = 0
        same_time = 0
        for b1 in h.breaks[1:]:
            while t < b1:
                t_new, y_new, Phi_new, ev, sol = self._integrate(t, b1, y, Phi, modes, variational, record)
                self._check_budget()
                for j, s in enumerate(modes):
                    if s == 0:
                        stick_time[j] += t_new - t
                if record:
                    segments.append(Segment(t, t_new, modes, sol.sol, Phi))
                same_time = same_time + 1 if t_new - t <= 1e-12 * T else 0
                t, y = t_new, y_new
                if variational:
                    Phi = Phi_new
                if ev is None:
                    t = b1
                    break
                n_events += 1
                if n_events > self.max_events or same_time > 50:
                    raise ZenoError(
                        f"more than {self.max_events if n_events > self.max_events else 50} switching events "
                        f"{'per period' if n_events > self.max_events else 'at one instant'} near τ={t:.6g} "
                        "(an accumulation of events: Zeno behaviour, or a chattering contact)."
                    )
                kind, j = ev[0], ev[1]
                old = modes
                if kind == "guard":
                    modes, y, Phi, ev_rec = self._guard(t, y, Phi, modes, j, ev[3], variational)
                    events.append(ev_rec)
                    jumps.append((len(segments), self.saltation))
                    # guards that sit at zero at this instant and are crossing fire now: a root at a
                    # segment's start is invisible to the next integration (parallel sliders that
                    # reverse together)
                    for _ in range(4 * h.n_states):
                        due = self._due_guard(t, y, modes)
                        if due is None:
                            break
                        modes, y, Phi, ev_rec = self._guard(t, y, Phi, modes, due[0], due[1], variational)
                        events.append(ev_rec)
                        jumps.append((len(segments), self.saltation))
                    continue
                if kind == "v":
                    modes, y, Phi = self._velocity_event(t, y, Phi, modes, j, variational)
                    jumps.append((len(segments), self.saltation))
                else:
                    side = ev[3]
                    modes = h.release(t, y, modes[:j] + (side,) + modes[j + 1:])
                    # tangential exit: the field is continuous, S = I
                events.append({"time": t, "element": j, "kind": event_kind(old[j], modes[j]),
                               "from": old[j], "to": modes[j]})
            # a time break: sticking contacts may have to let go (S = I at a fixed time)
            if b1 < T and not locked:
                k = int(np.searchsorted(h.breaks, b1))
                h.piece = (b1, float(h.breaks[min(k + 1, len(h.breaks) - 1)]))
                new = h.release(b1, y, modes)
                if new != modes:
                    for j in range(len(new)):
                        if new[j] != modes[j]:
                            events.append({"time": b1, "element": j, "kind": event_kind(modes[j], new[j]),
                                           "from": modes[j], "to": new[j]})
                    modes = new
        fw = [e for e in events if e["element"] < nsw]
        fully = bool(h.switching) and all(s == 0 for s in modes0[:nsw]) and not fw
        # internal states that are free along the orbit (a slider stuck the whole period): every
        # nearby value is periodic, δs(T) = δs(0) and nothing else depends on it — a unit row of Φ
        stuck_states = np.zeros(0, dtype=int)
        if Phi is not None and h.n_states:
            rows = Phi[2 * h.n:] - np.eye(m)[2 * h.n:]
            stuck_states = 2 * h.n + np.nonzero(np.max(np.abs(rows), axis=1) <= 1e-13)[0]
        state_stuck = bool(h.stateful) and stuck_states.size == h.n_states
        return {"y": y, "Phi": Phi, "events": events, "segments": segments, "stick_time": stick_time,
                "modes0": modes0, "fully_stuck": fully, "state_stuck": state_stuck,
                "stuck_states": stuck_states, "n_events": n_events,
                "jumps": [(k, S) for k, S in jumps if S is not None] if record else None}

    def _velocity_event(self, t, y, Phi, modes, j, variational):
        """Switching element ``j`` reaches ``v_j = 0``: its new mode, the state, ``Φ`` times the saltation."""
        h = self.h
        old = modes
        new_j = h.decide(t, y, modes, j)
        if new_j == modes[j]:  # grazing: the velocity touches zero and turns back
            new_j = -modes[j] if new_j != 0 else 0
        modes = h.release(t, y, modes[:j] + (new_j,) + modes[j + 1:])
        if modes[j] == 0:
            y = h.stick_projector(modes) @ y  # land exactly on the surface
        if variational:
            normal = np.zeros(h.dim)
            normal[h.n:2 * h.n] = h.switching[j].w
            S = h.switching[j].law.saltation(h.field(t, y, old), h.field(t, y, modes), normal)
            Phi = S @ Phi
        self.saltation = S if variational else None
        return modes, y, Phi

    def _due_guard(self, t, y, modes):
        """``(k, key)`` of a stateful guard that is zero at ``(t, y)`` and crossing in its direction
        in the current mode (``direction·dh/dt > 0`` beyond round-off), or ``None``."""
        h = self.h
        n = h.n
        F = h.field(t, y, modes)
        aq = 1.0 + float(np.max(np.abs(y[:n])))
        av = 1.0 + float(np.max(np.abs(y[n:2 * n])))
        aF = 1.0 + float(np.max(np.abs(F)))
        for k, term in enumerate(h.stateful):
            sl = term.states
            mode = h.state_modes(modes, k)
            for key, direction in term.law.guards(mode):
                g, grad, gt = h.guard_gradient(k, mode, key, y, t)
                gx, gv, gs = grad[:n], grad[n:2 * n], grad[sl]
                as_ = 1.0 + float(np.max(np.abs(y[sl]))) if gs.size else 1.0
                scale = float(np.abs(gx).sum()) * aq + float(np.abs(gv).sum()) * av + float(np.abs(gs).sum()) * as_
                if abs(g) > 1e-9 * scale:
                    continue
                rate = float(gx @ F[:n]) + float(gv @ F[n:2 * n]) + float(gs @ F[sl]) + gt
                rscale = (float(np.abs(gx).sum()) + float(np.abs(gv).sum()) + float(np.abs(gs).sum())) * aF
                if direction == 0 or direction * rate < -1e-9 * rscale:
                    continue
                if direction * rate > 1e-9 * rscale:
                    return k, key
        return None

    def _guard(self, t, y, Phi, modes, k, key, variational):
        """Apply guard ``key`` of stateful element ``k`` at ``t``: new modes, reset state, saltation."""
        h = self.h
        mode = h.state_modes(modes, k)
        new_mode, y_new, R = h.reset(k, mode, key, y, t, jac=variational)
        new_modes = h.release(t, y_new, h.with_state_modes(modes, k, new_mode))
        if variational:
            _, grad, ht = h.guard_gradient(k, mode, key, y, t)
            S = hybrid_saltation(h.field(t, y, modes), h.field(t, y_new, new_modes), grad, ht, R)
            Phi = S @ Phi
        self.saltation = S if variational else None
        comp = [i for i in range(len(mode)) if mode[i] != new_mode[i]]
        c = comp[0] if comp else 0
        rec = {"time": t, "element": h.n_switching + k, "component": c, "kind": event_kind(mode[c], new_mode[c]),
               "from": mode[c], "to": int(new_mode[c])}
        return new_modes, y_new, Phi, rec

    def sample(self, segments, tau):
        """States ``y(τ)`` at sorted times ``tau`` from recorded segments, shape (dim, len(tau))."""
        m = self.h.dim
        out = np.empty((m, len(tau)))
        tau = np.asarray(tau, dtype=float)
        for seg, sel in segment_groups(segments, tau):
            out[:, sel] = seg.sol(tau[sel])[:m]
        return out


    def sample_monodromy(self, segments, tau):
        """``Φ(τ)`` (the monodromy from τ = 0, saltations included) at sorted times ``tau``, shape
        (len(tau), dim, dim), from segments recorded with the variational equations.

        Where the flow integrated ``Φ`` (``solve_ivp`` on the variational system) it is the dense
        output's; where it did not (a linear mode: closed-form segments, constant ``A``, a locked
        state) it is ``expm(A_m (τ − t0)) Φ(t0)``, the formula the flow itself applies.
        """
        m = self.h.dim
        tau = np.asarray(tau, dtype=float)
        out = np.empty((tau.size, m, m))
        for seg, sel in segment_groups(segments, tau):
            if seg.phi0 is None:
                raise ValueError("the segments were recorded without the variational equations (no Φ).")
            z = np.asarray(seg.sol(tau[sel]))
            if z.shape[0] >= m + m * m:
                out[sel] = z[m:m + m * m].T.reshape(-1, m, m)
            else:  # a closed-form segment of affine sliders carries its (dim, dim) matrix
                A = getattr(seg.sol, "A", None)
                A = self.h.mode_data(seg.modes)["A_lin"] if A is None else A
                out[sel] = expm_batch(A[None] * (tau[sel] - seg.t0)[:, None, None]) @ seg.phi0
        return out
