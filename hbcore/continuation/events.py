"""Layer: solvers.  What happens inside an accepted step: special points, grid values and bounds are located.

:class:`StepEvents` is the part of :class:`~hbcore.continuation.Continuation` that appends a
step ``a -> b``.  All locations use one parametrisation of the step, the arclength ``σ`` on the
hyperplanes ``⟨t_a, z − z_a⟩_W = σ`` (``σ = 0`` at ``a``, ``σ_b`` at ``b``), corrected by the
same extended Newton system as the corrector, so a located point is a solution by construction.
In order:

1. sign changes of the test functions (folds first) are located by Brent's method on ``σ``;
2. the step is cut at the located folds into pieces monotone in λ;
3. the first piece that leaves ``lam_bounds`` ends the branch at the exact bound;
4. requested λ values crossed by a piece are inserted as exact points (``on_grid``);
5. everything is appended in arclength order.
"""

import logging
import math
import types

import numpy as np
import scipy.optimize

from .branch import SpecialPoint
from .geometry import LocateError, Point

__all__ = ["StepEvents"]

logger = logging.getLogger("hbcore.continuation")

#: Errors of a failed location (the step is kept, the special point reported as not located).
_LOCATE_ERRORS = (LocateError, RuntimeError, ValueError)


class _Step:
    """The accepted step ``a -> b`` as a function of its arclength ``σ`` (cached corrections)."""

    def __init__(self, cont, a, b, sigma_b):
        self.cont, self.a, self.b, self.sigma_b = cont, a, b, sigma_b
        self._cache = {0.0: a, sigma_b: b}

    def at(self, sigma):
        """The corrected point at ``σ`` (raises :class:`LocateError` when the correction fails)."""
        if sigma in self._cache:
            return self._cache[sigma]
        a = self.a
        guess = a.z + (sigma / self.sigma_b) * (self.b.z - a.z)
        res = self.cont._correct(a.z, a.t, sigma, guess)
        if not res.success:
            raise LocateError(res.message)
        p = self.cont._evaluate(res.x, a.t, res.n_iter)
        self._cache[sigma] = p
        return p

    def root(self, fun, s0, s1):
        """``σ`` in ``[s0, s1]`` where ``fun(point(σ)) = 0`` (Brent)."""
        xtol = max(1e-13 * abs(s1 - s0), 1e-300)
        return scipy.optimize.brentq(lambda s: fun(self.at(s)), s0, s1, xtol=xtol, maxiter=200)

    def interpolate(self, sigma):
        return self.a.z + (sigma / self.sigma_b) * (self.b.z - self.a.z)


class _CornerPoint(Point):
    """A located corner: the point where the tangent switches, and whether λ turns back there."""

    def __init__(self, z, t, values, n_iter, turn):
        super().__init__(z, t, values, n_iter)
        self.turn = turn


class StepEvents:
    """Mixin of :class:`~hbcore.continuation.Continuation`: :meth:`_accept` appends a step."""

    def _accept(self, b, kind, sigma_b, corner=False):
        """Append the step ``current → b``: locate special points, grid crossings and bounds.

        ``corner``: the step crosses a corner of the branch (:meth:`Continuation._corner`); the
        corner is located and reported as a special point ``'corner'``, never as a fold.
        """
        step = _Step(self, self._current, b, sigma_b)
        events = self._sign_changes(step)
        if corner:
            events = self._corner_event(step, events)
        cuts = [0.0] + [e[0] for e in events if e[1] in ("fold", "corner") and e[3] and 0.0 < e[0] < sigma_b
                        and (e[1] == "fold" or e[2].turn)] + [sigma_b]
        pieces = list(zip(cuts[:-1], cuts[1:]))
        end, end_kind, s_end, hit = self._bound_exit(step, pieces, kind)
        if hit is not None:
            pieces = [(p0, min(p1, s_end)) for p0, p1 in pieces if p0 < s_end]
            events = [e for e in events if e[0] <= s_end]
        inserts = self._grid_inserts(step, pieces, end, s_end)
        self._append_step(step, events, inserts, end, end_kind, s_end)
        if hit is not None:
            side = "`lam_bounds[1]`" if hit == self._bounds[1] else "`lam_bounds[0]`"
            self.finish(f"Reached the bound {side} = {hit:.6g}.")
        self._check_max_points()

    def _sign_changes(self, step):
        """1. ``(σ, name, point or None, located)`` per sign change of a test function, by σ."""
        a, b = step.a, step.b
        events = []
        for name in ("fold", *self._tests) if self._tests else ("fold",):
            ga, gb = a.values[name], b.values[name]
            # (the values are floats: the signs compared without numpy's per-call dispatch)
            if ga == 0.0 or not math.isfinite(ga * gb) or (ga > 0.0) - (ga < 0.0) == (gb > 0.0) - (gb < 0.0):
                continue
            try:
                s = step.root(lambda p: p.values[name], 0.0, step.sigma_b)
                events.append((s, name, step.at(s), True))
            except _LOCATE_ERRORS as exc:
                logger.warning("could not locate %r between λ = %.6g and %.6g: %s", name, a.lam, b.lam, exc)
                events.append((step.sigma_b * ga / (ga - gb), name, None, False))
        events.sort(key=lambda e: e[0])
        return events

    def _corner_event(self, step, events):
        """The events of a step across a corner: the corner located where the tangent switches
        from the incoming piece's to the outgoing one's (Brent on ``⟨t, t_a − t_b⟩``, a sign change
        at the kink), in place of the fold a turn back in λ there shows (the sign of ``t_λ`` jumps
        at the kink, it does not pass zero)."""
        a, b = step.a, step.b
        turn = bool(a.t[self._n] * b.t[self._n] < 0)
        dt = a.t - b.t

        def g(p):
            return self._inner(p.t, dt)

        # a corner that turns back in λ is where λ is extreme: the sign change of t_λ located
        # there (the grazing of the exact gap: its closed form to 1e-7, the switch of the
        # tangent 5e-4 off on a sampled kink); else the switch of the tangent
        turns = [e for e in events if e[1] == "fold" and e[3]] if turn else []
        if turns:
            s, _, p, located = turns[0]
        else:
            try:
                s = step.root(g, 0.0, step.sigma_b)
                p, located = step.at(s), True
            except _LOCATE_ERRORS as exc:
                logger.warning("could not locate the corner between λ = %.6g and %.6g: %s", a.lam, b.lam, exc)
                s, p, located = 0.5 * step.sigma_b, None, False
        if p is not None:
            p = _CornerPoint(p.z, p.t, {**p.values, "corner": g(p)}, p.n_iter, turn)
        others = [e for e in events if e[1] != "fold"]
        return sorted(others + [(s, "corner", p, located)], key=lambda e: e[0])

    def _bound_exit(self, step, pieces, kind):
        """3. ``(end point, its kind, σ_end, bound or None)``: where the step leaves ``lam_bounds``."""
        lo, hi = self._bounds
        for s0, s1 in pieces:
            lam1 = step.at(s1).lam
            bound = hi if lam1 > hi else lo if lam1 < lo else None
            if bound is None:
                continue
            try:
                s_end = step.root(lambda p: p.lam - bound, s0, s1)
                return self._polish(step.at(s_end), bound, step.a.t), "located", s_end, bound
            except _LOCATE_ERRORS as exc:
                logger.warning("could not locate the bound λ = %.6g: %s; keeping the overshooting point", bound, exc)
                return step.b, kind, step.sigma_b, bound
        return step.b, kind, step.sigma_b, None

    def _grid_inserts(self, step, pieces, end, s_end):
        """4. ``(σ, point)`` of the requested λ values crossed by the pieces, in arclength order.

        Pieces are half-open (start excluded, end included except at the end point of the step,
        which is flagged directly).
        """
        if not self._grid.size:
            return []
        inserts = []
        for s0, s1 in pieces:
            l0, l1 = step.at(s0).lam, (end.lam if s1 == s_end else step.at(s1).lam)
            mask = (self._grid > min(l0, l1)) & (self._grid < max(l0, l1))
            if s1 != s_end:
                mask |= self._grid == l1
            vals = self._grid[mask] if l1 >= l0 else self._grid[mask][::-1]
            for value in vals:
                if s1 == s_end and self._is_grid(end.lam) and abs(value - end.lam) <= 1e-13 * (1 + abs(value)):
                    continue
                try:
                    s = step.root(lambda p: p.lam - value, s0, s1)
                    inserts.append((s, self._polish(step.at(s), value, step.a.t)))
                except _LOCATE_ERRORS as exc:
                    logger.warning("could not insert the grid point λ = %.6g: %s", value, exc)
        inserts.sort(key=lambda e: e[0])
        # A grid value that (numerically) touches a fold is crossed twice within rounding; keep
        # one point of such a pair.
        kept = []
        for s, p in inserts:
            if kept and p.lam == kept[-1][1].lam and s - kept[-1][0] <= 1e-4 * step.sigma_b:
                continue
            kept.append((s, p))
        return kept

    def _append_step(self, step, events, inserts, end, end_kind, s_end):
        """5. Record the special points and append the inserted points and the end point."""
        a, n = step.a, self._n
        base = self.n_points - 1
        for s, name, p, located in events:
            idx = base + sum(1 for si, _ in inserts if si < s)
            if located:
                x, lam, t, value = p.z[:n].copy(), p.lam, p.t.copy(), p.values[name]
            else:
                z = step.interpolate(s)
                x, lam, t, value = z[:n], float(z[n]), None, None
            values = (a.values.get(name), step.b.values.get(name))
            extra = {"turn": p.turn} if name == "corner" and located else {}
            data = types.MappingProxyType({"bracket": (idx, idx + 1), "located": located, "tangent": t,
                                           "value": value, "values": values, **extra})
            self._special.append(SpecialPoint(name, idx, float(lam), x, data))
            logger.info("%s between points %d and %d at λ = %.10g", name, idx, idx + 1, lam)
        s_prev = 0.0
        for s, p in inserts:
            self._append(p, "located", ds=s - s_prev, on_grid=True)
            s_prev = s
        self._append(end, end_kind, ds=s_end - s_prev, on_grid=self._is_grid(end.lam))
        self._current = end

    def _polish(self, p, lam_value, t_ref):
        """Re-correct a located point at exactly ``λ = lam_value`` (fixed-λ Newton)."""
        res = self._fixed_newton(p.z[: self._n], lam_value, self._options.newton)
        if not res.success:
            p.values.compute()  # an appended point: its test values now, where a failure is the location's
            return p
        polished = self._evaluate(np.append(res.x, lam_value), t_ref, p.n_iter + res.n_iter)
        polished.values.compute()
        return polished
