"""Layer: solvers.  What happens inside an accepted step: special points, grid values and bounds are located.

:class:`StepEvents` is the part of :class:`~hbcore.continuation.Continuation` that appends a
step ``a -> b``.  All locations use one parametrisation of the step, the arclength ``σ`` on the
hyperplanes ``⟨t_a, z − z_a⟩_W = σ`` (``σ = 0`` at ``a``, ``σ_b`` at ``b``), corrected by the
same extended Newton system as the corrector (or at fixed λ), so a located point is a solution
by construction.
In order:

1. sign changes of the test functions (folds first) are located on ``σ`` by inverse interpolation
   (:meth:`_Step.locate`; Brent's method where it stalls or a correction fails), each value at a
   point corrected from the cubic Hermite interpolant of the points and tangents already there;
2. the step is cut at the located folds into pieces monotone in λ;
3. the first piece that leaves ``lam_bounds`` ends the branch at the exact bound;
4. requested λ values crossed by a piece are inserted as exact points (``on_grid``);
   both are a fixed-λ Newton solve from the Hermite prediction (:meth:`StepEvents._at_value`),
   Brent on ``λ(σ)`` and a polish where that fails;
5. everything is appended in arclength order.
"""

import logging
import math
import types

import numpy as np
import scipy.optimize

from .branch import SpecialPoint
from .geometry import LocateError, Point, settling_step

__all__ = ["StepEvents"]

logger = logging.getLogger("hbcore.continuation")

#: Errors of a failed location (the step is kept, the special point reported as not located).
_LOCATE_ERRORS = (LocateError, RuntimeError, ValueError)


#: Evaluations :meth:`_Step.locate` makes before it hands the bracket it has narrowed to Brent.
LOCATE_EVALUATIONS = 8
_EPS = np.finfo(float).eps


class _Fallback(Exception):
    """:meth:`_Step.locate` did not converge: Brent takes over on the bracket ``(lo, hi)``."""

    def __init__(self, lo, hi):
        super().__init__(lo, hi)
        self.lo, self.hi = lo, hi


def _changes_sign(ga, gb):
    """Does a test function change sign from ``ga`` to ``gb`` (finite, ``ga`` not zero)?"""
    # (the values are floats: the signs compared without numpy's per-call dispatch)
    return not (ga == 0.0 or not math.isfinite(ga * gb) or (ga > 0.0) - (ga < 0.0) == (gb > 0.0) - (gb < 0.0))


def _hermite(u, h, y0, m0, y1, m1):
    """The cubic Hermite interpolant at ``u ∈ [0, 1]`` of an interval of length ``h``."""
    u2 = u * u
    u3 = u2 * u
    return ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * m0 + (3 * u2 - 2 * u3) * y1
            + (u3 - u2) * h * m1)


def _hermite_slope(u, y0, m0, y1, m1):
    """``d/du`` of the cubic Hermite interpolant on ``u ∈ [0, 1]`` (:func:`_hermite` with ``h = 1``:
    ``m0``, ``m1`` the end slopes times the interval's length)."""
    return (6 * u * u - 6 * u) * (y0 - y1) + (3 * u * u - 4 * u + 1) * m0 + (3 * u * u - 2 * u) * m1


class _Step:
    """The accepted step ``a -> b`` as a function of its arclength ``σ`` (cached corrections)."""

    def __init__(self, cont, a, b, sigma_b):
        self.cont, self.a, self.b, self.sigma_b = cont, a, b, sigma_b
        self._cache = {0.0: a, sigma_b: b}
        self._slopes = {}  # id(point) -> dz/dσ there (its tangent over ⟨t_a, t⟩_W)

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

    # -- interpolation on the cached corrections ----------------------------------------------
    def slope(self, p):
        """``dz/dσ`` at the cached point ``p``: its tangent scaled to ``⟨t_a, dz/dσ⟩_W = 1``."""
        m = self._slopes.get(id(p))
        if m is None:
            m = self._slopes[id(p)] = p.t / self.cont._inner(self.a.t, p.t)
        return m

    def bracket(self, sigma):
        """The cached points next to ``σ`` on either side: ``(σ0, p0, σ1, p1)``, ``σ0 <= σ <= σ1``."""
        keys = sorted(self._cache)
        lo = max((k for k in keys if k <= sigma), default=keys[0])
        hi = min((k for k in keys if k >= sigma and k != lo), default=keys[-1])
        return lo, self._cache[lo], hi, self._cache[hi]

    def predict(self, sigma):
        """``z`` at ``σ`` by the cubic Hermite interpolant of the cached points next to it and their
        tangents (error ``O(h⁴)`` in their distance ``h``, where the straight line is ``O(h²)``); it
        lies on the hyperplane of ``σ`` (the interpolant reproduces ``⟨t_a, z − z_a⟩_W``, linear)."""
        s0, p0, s1, p1 = self.bracket(sigma)
        h = s1 - s0
        if h == 0.0:
            return p0.z + (sigma - s0) * self.slope(p0)
        return _hermite((sigma - s0) / h, h, p0.z, self.slope(p0), p1.z, self.slope(p1))

    def lam_slope(self, p):
        """``dλ/dσ`` at the cached point ``p``."""
        return float(self.slope(p)[-1])

    # -- location of a zero ---------------------------------------------------------------------
    def converged_at(self, sigma):
        """The corrected point at ``σ`` from the Hermite prediction, at least one Newton step
        from it (the point is as converged as a corrector's; raises :class:`LocateError`)."""
        p = self._cache.get(sigma)
        if p is not None:
            return p
        a = self.a
        res = self.cont._correct(a.z, a.t, sigma, self.predict(sigma), min_steps=1)
        if not res.success:
            raise LocateError(res.message)
        p = self.cont._evaluate(res.x, a.t, res.n_iter)
        self._cache[sigma] = p
        return p

    def fold_guess(self, s0, s1):
        """Where ``dλ/dσ`` of the cubic Hermite interpolant of ``λ(σ)`` on ``[s0, s1]`` vanishes
        (``None`` when it does not change sign there)."""
        p0, p1 = self._cache[s0], self._cache[s1]
        h = s1 - s0
        args = (p0.lam, h * self.lam_slope(p0), p1.lam, h * self.lam_slope(p1))
        try:
            return s0 + h * scipy.optimize.brentq(_hermite_slope, 0.0, 1.0, args=args, xtol=1e-15, rtol=4 * _EPS)
        except ValueError:
            return None

    def locate(self, fun, s0, s1, g0, g1, guess=None):
        """``σ`` in ``[s0, s1]`` (cached ends, ``fun`` of opposite signs ``g0``, ``g1`` there) where
        ``fun(point(σ))`` vanishes, to Brent's tolerance (:meth:`root`).

        Inverse quadratic interpolation through the last three values (the secant through two),
        from ``guess`` (default the secant of the ends), each value at a point corrected from the
        Hermite prediction (:meth:`converged_at`: one or two Newton steps, where the corrections
        from the straight line between the ends took two or three); a step outside the bracket,
        or two that did not halve it, bisects.  Converged when the next step is below the
        tolerance (the last point is returned: the step estimates its distance to the zero) or
        the bracket is narrower than it.  Raises :class:`_Fallback` with the bracket after
        :data:`LOCATE_EVALUATIONS` values (a zero at a jump of ``fun``: Brent goes on from there)
        or when a correction fails.
        """
        xtol = max(1e-13 * abs(s1 - s0), 1e-300)
        lo, glo, hi, ghi = s0, g0, s1, g1
        pts = [(s0, g0), (s1, g1)]
        s = guess if guess is not None else s0 + (s1 - s0) * g0 / (g0 - g1)
        width = hi - lo
        slow = 0
        for _ in range(LOCATE_EVALUATIONS):
            if not lo < s < hi or slow >= 2:
                s, slow = 0.5 * (lo + hi), 0
            try:
                g = fun(self.converged_at(s))
            except _LOCATE_ERRORS:
                # (a correction failed, e.g. next to a branch point, where the corrector's matrix is
                # singular: Brent's corrections from the straight line go on in the bracket)
                raise _Fallback(lo, hi) from None
            if g == 0.0:
                return s
            if (g > 0.0) == (glo > 0.0):
                lo, glo = s, g
            else:
                hi, ghi = s, g
            tol = xtol + 4.0 * _EPS * abs(s)
            if hi - lo <= tol:
                return lo if abs(glo) < abs(ghi) else hi
            slow = slow + 1 if hi - lo > 0.5 * width else 0
            if slow == 0:
                width = hi - lo
            pts.append((s, g))
            (sa, ga), (sb, gb), (sc, gc) = pts[-3:]
            if ga != gb and gb != gc and ga != gc:  # inverse quadratic interpolation
                step = (sa * gb * gc / ((ga - gb) * (ga - gc)) + sb * ga * gc / ((gb - ga) * (gb - gc))
                        + sc * ga * gb / ((gc - ga) * (gc - gb))) - sc
            elif gb != gc:
                step = -gc * (sc - sb) / (gc - gb)
            else:
                step = math.inf
            if abs(step) <= tol:  # (the distance to the zero it estimates within Brent's tolerance)
                return s
            s = sc + step
        raise _Fallback(lo, hi)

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
        a = self._current
        if not (corner or self._tests or self._grid.size) and not _changes_sign(a.values["fold"], b.values["fold"]):
            lo, hi = self._bounds
            if lo <= b.lam <= hi:
                # the usual step: no event, no grid value, inside the bounds (what the steps
                # below come to then: the step's end appended, its arclength the step)
                self._append(b, kind, ds=sigma_b, on_grid=False)
                self._current = b
                self._check_max_points()
                return
        step = _Step(self, a, b, sigma_b)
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
            if not _changes_sign(ga, gb):
                continue
            try:
                fun = lambda p: p.values[name]  # noqa: E731 - (called at once, in this iteration)
                try:
                    s = step.locate(fun, 0.0, step.sigma_b, ga, gb,
                                    guess=step.fold_guess(0.0, step.sigma_b) if name == "fold" else None)
                except _Fallback as fb:
                    s = step.root(fun, fb.lo, fb.hi)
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
            direct = self._at_value(step, bound, s0, s1)
            if direct is not None:
                return direct[1], "located", direct[0], bound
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
                direct = self._at_value(step, value, s0, s1)
                if direct is not None:
                    inserts.append(direct)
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

    def _at_value(self, step, value, s0, s1):
        """``(σ, point)`` of the solution at ``λ = value`` on the piece ``[s0, s1]`` of the step
        (monotone in λ, both ends cached), or ``None`` (then Brent on ``λ(σ) − value`` and the
        polish of :meth:`_polish` locate it).

        One fixed-λ Newton solve from the cubic Hermite prediction at the ``σ`` where the
        Hermite interpolant of ``λ(σ)`` takes the value (the point Brent's corrections on ``σ``
        and the fixed-λ polish reach: a converged solution at exactly ``λ = value``), kept when
        it lies on the piece and near the prediction (else it may be on another branch).
        """
        p0, p1 = step._cache.get(s0), step._cache.get(s1)
        h = s1 - s0
        if p0 is None or p1 is None or h <= 0.0:
            return None
        l0, l1 = p0.lam, p1.lam
        if l1 == l0:
            return None
        m0, m1 = h * step.lam_slope(p0), h * step.lam_slope(p1)
        u = min(max((value - l0) / (l1 - l0), 0.0), 1.0)
        for _ in range(8):  # Newton on the (monotone) cubic in u ∈ [0, 1]
            f = _hermite(u, 1.0, l0, m0, l1, m1) - value
            df = _hermite_slope(u, l0, m0, l1, m1)
            if df == 0.0 or not math.isfinite(f / df):
                break
            u_new = min(max(u - f / df, 0.0), 1.0)
            if u_new == u:
                break
            u = u_new
        a, n = step.a, self._n
        guess = step.predict(s0 + u * h)
        try:
            res = self._fixed_newton(guess[:n], value, self._options.newton)
            if not res.success:
                return None
            x, n_iter = self._settle(res.x, value, res.n_iter)
            z = np.append(x, value)
            sigma = self._inner(a.t, z - a.z)
            d = z - guess
            if not s0 - 1e-8 * h <= sigma <= s1 + 1e-8 * h or math.sqrt(self._inner(d, d)) > 0.5 * h:
                return None
            p = self._evaluate(z, a.t, n_iter)
            p.values.compute()
        except (np.linalg.LinAlgError, *_LOCATE_ERRORS):
            return None
        step._cache.setdefault(sigma, p)
        return sigma, p

    def _settle(self, x, lam, n_iter):
        """One more Newton step at fixed λ from the converged ``x``: ``(x, n_iter)``.

        Newton stops at the first iterate below ``ftol``, which from a close prediction may be
        one quadratic step short of the round-off level (x³ − 3x − 3: 5e-14 off the root where the
        point Brent's corrections and the polish reached is 4e-15 off): :func:`settling_step`.
        """
        settled = settling_step(lambda y: self._R(y, lam), lambda y: self._J(y, lam), x, self._R(x, lam))
        return (x, n_iter) if settled is None else (settled[0], n_iter + 1)

    def _polish(self, p, lam_value, t_ref):
        """Re-correct a located point at exactly ``λ = lam_value`` (fixed-λ Newton)."""
        res = self._fixed_newton(p.z[: self._n], lam_value, self._options.newton)
        if not res.success:
            p.values.compute()  # an appended point: its test values now, where a failure is the location's
            return p
        polished = self._evaluate(np.append(res.x, lam_value), t_ref, p.n_iter + res.n_iter)
        polished.values.compute()
        return polished
