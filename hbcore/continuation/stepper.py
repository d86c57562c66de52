"""Layer: solvers.  The pseudo-arclength stepper :class:`Continuation` (predictor, corrector, step control).

The maths is in the docstring of :mod:`hbcore.continuation`; the location of special points,
grid values and bounds inside an accepted step is :mod:`hbcore.continuation.events`.

Stepper protocol
----------------
What a driver (:func:`~hbcore.sweep_or_continue`, the fold crossing of
:func:`hbcore.frequency_response`) may use: ``status``, ``message``, ``x``, ``lam``,
``tangent``, ``ds``, ``n_points``, ``special_points``, ``start_x``, ``point(i)``, ``step()``,
``natural_step(lam, predictor=None)``, ``predict(lam)``, ``finish(message)``, ``branch()``.
Everything else is private.
"""

import logging
import math
import types

import numpy as np
import scipy.linalg
import scipy.sparse

from .. import _validate
from ..newton import Newton, NewtonResult, ddot, linear_solve, newton
from .branch import Branch, confirm_folds
from .events import StepEvents
from .geometry import KnownValues, Point, TestValues, bordered, settling_step, solve
from .options import ARCLENGTH_DEFAULT, ContinuationStatus, PseudoArclength, check_problem, check_lam_bounds

__all__ = ["Continuation"]

logger = logging.getLogger("hbcore.continuation")

_F64 = np.dtype(np.float64)
# (the status is always one of the members: an identity test, where == runs Status.__eq__ in Python)
_RUNNING = ContinuationStatus.RUNNING

#: Corner test of :meth:`Continuation.step` (:meth:`Continuation._corner`): a step rejected for
#: its turning angle is across a corner when the angle stayed above ``CORNER_RATIO`` times its
#: previous value over ``CORNER_HALVINGS`` halvings (a smooth curve halves it each time) and is
#: at most ``CORNER_MAX_ANGLE`` (beyond, the hyperplane of the step barely meets the new piece).
#: Measured at the rotor's contact-onset corner (issue 23): 66.0°, 62.2°, 60.6°, 61.0° ... from
#: ds = 0.1 down to 1e-6; at the Jenkins slip onset 30°.
CORNER_HALVINGS = 2
CORNER_RATIO = 0.8
CORNER_MAX_ANGLE = math.radians(85.0)


class Continuation(StepEvents):
    """Pseudo-arclength continuation that advances one predictor–corrector step per ``step()``.

    Parameters
    ----------
    problem : object
        Provides ``residual(x, lam)``, ``jacobian(x, lam)`` and ``dlam(x, lam)`` (module
        docstring), e.g. a :class:`ContinuationProblem`.
    x0 : array_like, shape (n,)
        Start guess; corrected at fixed ``lam0`` by Newton unless ``correct_start=False``.
    lam0 : float
    arclength : PseudoArclength, optional
        Predictor, corrector and step control (default ``PseudoArclength()``).
    direction : {+1, -1}
        Initial sign of ``dλ/ds``.
    lam_bounds : (float, float)
        Stop (status ``'finished'``) at the exact point where the branch leaves this interval.
    max_points : int
        Stop after the step in which the branch reaches this many points.
    callback : callable ``callback(index, x, lam) -> bool or None``, optional
        Called for every new point; returning ``True`` stops the continuation.
    test_functions : dict of str to callable ``f(x, lam, tangent, J) -> float``, optional
        Each sign change between consecutive points is located and recorded as a
        :class:`SpecialPoint` of that name.  ``tangent`` has shape ``(n + 1,)`` and ``J`` is
        ``problem.jacobian(x, lam)``.  The name ``'fold'`` is reserved.
    record : callable ``record(x, lam) -> dict``, optional
        Per-point values (scalars or fixed-shape arrays) stored in :attr:`Branch.record`.
    lam_grid : array_like, shape (k,), optional
        λ values at which exact points are inserted whenever the branch crosses them
        (flagged ``on_grid``).
    tangent : array_like, shape (n + 1,), optional
        Orientation hint for the first tangent (overrides ``direction``).
    correct_start : bool
        Correct ``x0`` at fixed λ before starting.
    start_newton : Newton, optional
        Options of the fixed-λ start correction (default: ``arclength.newton``).
    options : PseudoArclength, optional
        The old spelling of ``arclength`` (DeprecationWarning).

    Attributes
    ----------
    status : ContinuationStatus
        ``'running'``, ``'finished'`` or ``'failed'``.
    message : str
    x, lam, tangent, ds
        Current point, its tangent and the next step length.
    """

    def __init__(self, problem, x0, lam0, *, arclength=None, direction=+1, lam_bounds=(-np.inf, np.inf),
                 max_points=500, callback=None, test_functions=None, record=None, lam_grid=None, tangent=None,
                 correct_start=True, start_newton=None, options=None):
        check_problem(problem)
        self._problem = problem
        self._start_newton = self._options_newton(start_newton)
        arclength = _validate.renamed("arclength", arclength, "options", options)
        self._options = (ARCLENGTH_DEFAULT if arclength is None
                         else _validate.options("arclength", arclength, PseudoArclength))
        x0 = _validate.finite_array("x0", x0, ndim=1)
        lam0 = _validate.finite_float("lam0", lam0)
        self._n = n = x0.shape[0]
        self._shape = (n,)
        self._residual = problem.residual
        self._w = self._options.weights(n)
        # the default metric is the identity: W·a is a itself, bit for bit (no product then)
        self._unit_w = bool(np.all(self._w == 1.0))
        self._theta2 = float(self._w[n])  # θ², the metric's λ weight
        self._cos_max = math.cos(self._options.max_angle)  # the turning-angle guard's bound on ⟨t_a, t_b⟩_W
        self._e_last = np.zeros(n + 1)  # right-hand side of the tangent's bordered system
        self._e_last[n] = 1.0
        self._e_last.setflags(write=False)
        fused = getattr(problem, "bordered", None)
        self._fused = fused if callable(fused) else None
        self._bordered_shape = (n + 1, n + 1)
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ValueError(f"`direction` must be +1 or -1, got {direction!r}.")
        self._direction = int(direction)
        lo, hi = check_lam_bounds(lam_bounds)
        if not lo <= lam0 <= hi:
            raise ValueError(f"`lam0` = {lam0} lies outside `lam_bounds` = ({lo}, {hi}).")
        self._bounds = (lo, hi)
        self._max_points = _validate.positive_int("max_points", max_points)
        if callback is not None and not callable(callback):
            raise TypeError(f"`callback` must be callable, got {callback!r}.")
        self._callback = callback
        self._tests = dict(test_functions or {})
        for name, f in self._tests.items():
            if not isinstance(name, str) or name == "fold":
                raise ValueError(f"`test_functions` keys must be strings other than 'fold', got {name!r}.")
            if not callable(f):
                raise TypeError(f"`test_functions[{name!r}]` must be callable, got {f!r}.")
        if record is not None and not callable(record):
            raise TypeError(f"`record` must be callable, got {record!r}.")
        self._record = record
        if lam_grid is None:
            self._grid = np.empty(0)
        else:
            self._grid = np.sort(_validate.finite_array("lam_grid", lam_grid, ndim=1))
        self.n_fev = self.n_jev = 0
        self.n_steps = self.n_failed_steps = 0
        self._ds = self._options.ds
        self.status = ContinuationStatus.RUNNING
        self.message = "Running."
        self._arrays = {k: [] for k in ("z", "t", "n_iter", "n_fev", "n_jev", "ds", "on_grid", "kind")}
        self._work_mark = (0, 0)  # (n_fev, n_jev) when the last point was kept: the next one's work starts there
        self._values = {name: [] for name in self._tests}
        self._records = []
        self._special = []
        self._current = None
        if self._start_newton is None:
            self._start_newton = self._options.newton

        n_iter = 0
        if correct_start:
            res = self._fixed_newton(x0, lam0, self._start_newton)
            if not res.success:
                self._fail(f"Newton failed to correct the start point at fixed λ = {lam0:.6g}: {res.message}")
                return
            x0, n_iter = res.x, res.n_iter
        z0 = np.append(x0, lam0)
        if tangent is None:
            t_ref = np.zeros(n + 1)
            t_ref[n] = self._direction
        else:
            # (contiguous: _inner's BLAS product reads the stepper's vectors as numpy's does)
            t_ref = np.ascontiguousarray(_validate.finite_array("tangent", tangent, shape=(n + 1,)))
        try:
            point = self._evaluate(z0, t_ref, n_iter)
            point.values.compute()
        except np.linalg.LinAlgError as exc:
            self._fail(f"No tangent at the start point (λ = {lam0:.6g}): {exc}")
            return
        self._start = point
        self._current = point
        self._append(point, "start", ds=0.0, on_grid=self._is_grid(lam0))
        self._check_max_points()

    # -- counted problem calls --------------------------------------------------------------

    def _R(self, x, lam):
        self.n_fev += 1
        r = self._residual(x, lam)
        # (a float64 ndarray of the right shape, the usual answer, is what np.asarray returns as is)
        if type(r) is not np.ndarray or r.dtype is not _F64 or r.shape != self._shape:
            r = self._checked_residual(r)
        return r

    def _checked_residual(self, r):
        r = np.asarray(r, dtype=float)
        if r.shape != self._shape:
            raise ValueError(f"`problem.residual` returned shape {r.shape}, expected ({self._n},).")
        return r

    def _J(self, x, lam):
        self.n_jev += 1
        J = self._problem.jacobian(x, lam)
        if not scipy.sparse.issparse(J):
            J = np.asarray(J, dtype=float)
        if J.shape != (self._n, self._n):
            raise ValueError(f"`problem.jacobian` returned shape {J.shape}, expected ({self._n}, {self._n}).")
        return J

    def _dlam(self, x, lam):
        r = np.asarray(self._problem.dlam(x, lam), dtype=float)
        if r.shape != (self._n,):
            raise ValueError(f"`problem.dlam` returned shape {r.shape}, expected ({self._n},).")
        return r

    def _bordered(self, x, lam, row):
        """``([[J, R_λ], [row]], J, R_λ)`` at ``(x, λ)`` (one counted Jacobian).

        A problem with the optional ``bordered(x, lam, row)`` (module docstring of
        :mod:`hbcore.continuation`) fills the dense matrix itself (no separate ``J`` and ``R_λ``
        arrays copied into it); ``J`` and ``R_λ`` are then ``None``: the blocks of ``A``.
        """
        if self._fused is not None:
            A = self._fused(x, lam, row)
            if A is not None:
                self.n_jev += 1
                if A.shape != self._bordered_shape:
                    raise ValueError(f"`problem.bordered` returned shape {A.shape}, expected {self._bordered_shape}.")
                return A, None, None
        J = self._J(x, lam)
        r_lam = self._dlam(x, lam)
        return bordered(J, r_lam, row), J, r_lam

    # -- geometry -----------------------------------------------------------------------------

    def _inner(self, a, b):
        # a, b: the stepper's own flat contiguous float vectors (tangents, points and their
        # differences): BLAS ddot, ndarray.dot's product bit for bit (newton.ddot) at a third of its cost
        if self._unit_w:
            return ddot(a, b)
        return ddot(self._w * a, b)

    def _weighted(self, t):
        """``W t`` (``t`` itself, not copied, for the identity metric: it is only read)."""
        return t if self._unit_w else self._w * t

    def _tangent(self, A, J, r_lam, t_ref):
        """Unit tangent from the bordered system ``A = [[J, R_λ], [(W t_ref)ᵀ]]``, oriented so that
        ``⟨t_ref, t⟩_W > 0``."""
        try:
            # (a dense matrix straight to LAPACK: geometry.solve's route for it)
            dense = type(A) is np.ndarray and A.dtype is _F64
            tau = linear_solve(A, self._e_last) if dense else solve(A, self._e_last)
        except (np.linalg.LinAlgError, ValueError, RuntimeError):
            tau = None
        if tau is not None:
            # the usual case in one reduction: a finite, non-zero ⟨τ, τ⟩_W means τ is finite and
            # not zero (the checks below, passed), and its root is the norm they would take
            nn = self._inner(tau, tau)
            if nn > 0.0 and math.isfinite(nn):
                return tau / math.sqrt(nn)
        if tau is None or not np.isfinite(tau).all() or not tau.any():
            # Border orthogonal to the tangent (or a singular point): fall back to the null
            # vector of [J, R_λ] and orient it by t_ref, else by the largest component.
            if J is None:  # (a bordered matrix the problem filled: its blocks)
                J, r_lam = A[:self._n, :self._n], A[:self._n, self._n]
            Jd = J.toarray() if scipy.sparse.issparse(J) else J
            tau = scipy.linalg.svd(np.column_stack([Jd, r_lam]))[2][-1]
            sign = self._inner(t_ref, tau)
            if abs(sign) < 1e-12 * math.sqrt(self._inner(tau, tau)):
                sign = tau[np.argmax(np.abs(tau))] * self._direction
            tau = tau if sign > 0 else -tau
        norm = math.sqrt(self._inner(tau, tau))
        if not math.isfinite(norm) or norm == 0.0:
            raise np.linalg.LinAlgError("the bordered tangent system is singular")
        return tau / norm

    def _evaluate(self, z, t_ref, n_iter):
        x, lam = z[: self._n], float(z[self._n])
        A, J, r_lam = self._bordered(x, lam, self._weighted(t_ref))
        t = self._tangent(A, J, r_lam, t_ref)
        if not self._tests:
            return Point(z, t, KnownValues(fold=t.item(self._n)), n_iter)
        if J is None:
            J = A[:self._n, :self._n]
        # the other test functions run when a value is read (an accepted point reads them all)
        values = TestValues({"fold": float(t[self._n])}, self._tests, (x, lam, t, J))
        # (z is a fresh array of the caller's, a Newton iterate or an np.append: kept, not copied)
        return Point(z, t, values, n_iter)

    def _fixed_newton(self, x0, lam, options):
        """Newton on ``R(x, λ) = 0`` at fixed ``lam`` (start correction, natural steps, polishing)."""
        return newton(lambda x: self._R(x, lam), x0, jac=lambda x: self._J(x, lam), options=options)

    def _rejection(self, a, b, z_pred, step, *, monotone=False):
        """Why the step ``a -> b`` from the prediction ``z_pred`` is rejected ('' when accepted).

        The guards of both step kinds: turning angle at most ``max_angle``, correction no larger
        than the predictor step; for fixed-λ steps (``monotone``) also no turn back in λ.
        """
        cos = self._inner(a.t, b.t)
        d = b.z - z_pred
        dist = math.sqrt(self._inner(d, d))
        if cos < self._cos_max:
            return f"turning angle {math.degrees(math.acos(min(cos, 1.0))):.1f}° > `max_angle`"
        if monotone and (b.t[self._n] * a.t[self._n] <= 0 or self._inner(a.t, b.z - a.z) <= 0):
            return "the tangent turned back in λ"
        if dist > step:
            return f"correction {dist:.3g} larger than the step {step:.3g}"
        return ""

    def _correct(self, z_base, t_base, sigma, guess, min_steps=0):
        """Newton on ``[R(x, λ); ⟨t_base, z − z_base⟩_W − σ] = 0`` (the composed constraint).

        ``min_steps=1``: at least one Newton step, also from a ``guess`` whose residual is below
        ``ftol`` already (a prediction that close is taken one quadratic step further, to a point
        as converged as a corrector's, where Newton would stop at once; the step is kept when it
        does not raise the residual); the result is then a :class:`~hbcore.NewtonResult` with the
        forced step in its counters and histories.
        """
        n = self._n
        row = self._weighted(t_base)
        R, bordered = self._R, self._bordered

        def fun(z):
            out = np.empty(n + 1)  # (np.append's concatenation costs a few µs a call here)
            out[:n] = R(z[:n], z[n])
            out[n] = ddot(row, z - z_base) - sigma
            return out

        def jac(z):
            return bordered(z[:n], z[n], row)[0]

        options = self._options.newton
        if not min_steps:
            return newton(fun, guess, jac=jac, options=options)
        r0 = fun(guess)
        if float(np.max(np.abs(r0))) <= options.ftol:
            settled = settling_step(fun, jac, guess, r0)
            if settled is not None:
                res = newton(fun, settled[0], jac=jac, options=options, r0=settled[1])
                # the forced step first: fun at the guess and at its end, one Jacobian
                return NewtonResult(res.x, res.success, res.status, res.message, res.n_iter + 1, res.n_fev + 2,
                                    res.n_jev + 1, np.concatenate(([float(np.max(np.abs(r0)))], res.residual_norms)),
                                    np.concatenate(([float(np.max(np.abs(settled[0] - guess)))], res.step_norms)))
        return newton(fun, guess, jac=jac, options=options, r0=r0)

    # -- public state -------------------------------------------------------------------------

    @property
    def x(self):
        return self._current.z[: self._n].copy()

    @property
    def lam(self):
        return self._current.lam

    @property
    def tangent(self):
        return self._current.t.copy()

    @property
    def ds(self):
        return self._ds

    @property
    def n_points(self):
        return len(self._arrays["z"])

    @property
    def special_points(self):
        """The special points located so far, ordered along the branch (tuple of SpecialPoint)."""
        return tuple(self._special)

    @property
    def start_x(self):
        """The corrected start point ``x`` (shape (n,)), e.g. to start the opposite direction."""
        return self._start.z[: self._n].copy()

    def point(self, i):
        """Point ``i`` of the branch so far: ``(x, lam, tangent, kind)`` (negative ``i`` from the end)."""
        a = self._arrays
        z = a["z"][i]
        return z[: self._n].copy(), float(z[self._n]), a["t"][i].copy(), a["kind"][i]

    # -- bookkeeping --------------------------------------------------------------------------

    def _fail(self, message):
        self.status = ContinuationStatus.FAILED
        self.message = message
        # The drivers (continuation, sweep_or_continue) warn once; a caller stepping by itself
        # reads the status (a fold crossing inside a sweep may fail by design).
        logger.info("continuation failed: %s", message)

    def finish(self, message):
        """Stop a running continuation with status ``'finished'`` and ``message`` (a driver's call)."""
        if self.status is _RUNNING:
            self.status = ContinuationStatus.FINISHED
            self.message = message
            logger.info("continuation finished: %s", message)

    def _is_grid(self, lam):
        return bool(self._grid.size) and bool(np.any(np.abs(self._grid - lam) <= 1e-13 * (1.0 + abs(lam))))

    def _append(self, point, kind, *, ds, on_grid):
        a = self._arrays
        a["z"].append(point.z)
        a["t"].append(point.t)
        a["n_iter"].append(point.n_iter)
        # every evaluation since the last kept point (rejected attempts, halvings, located
        # events) counts on this one
        a["n_fev"].append(self.n_fev - self._work_mark[0])
        a["n_jev"].append(self.n_jev - self._work_mark[1])
        self._work_mark = (self.n_fev, self.n_jev)
        a["ds"].append(ds)
        a["on_grid"].append(on_grid)
        a["kind"].append(kind)
        for name in self._tests:
            self._values[name].append(point.values[name])
        if self._record is not None:
            self._records.append(dict(self._record(point.z[: self._n].copy(), point.lam)))
        if self._callback is not None and self._callback(len(a["z"]) - 1, point.z[: self._n].copy(), point.lam) is True:
            self.finish("Stopped by `callback`.")

    def _check_max_points(self):
        if self.n_points >= self._max_points:
            self.finish(f"Reached `max_points` = {self._max_points}.")

    # -- stepping -----------------------------------------------------------------------------

    def step(self):
        """Take one predictor–corrector step (with step-size control) and return the status.

        Raises
        ------
        RuntimeError
            If the continuation is no longer running.
        """
        if self.status is not _RUNNING:
            raise RuntimeError(f"Attempt to step a continuation whose status is {self.status.value.lower()!r}.")
        opt = self._options
        a = self._current
        ds = self._ds
        angles = []  # turning angles of the consecutive rejections for the angle (corner test)
        corner = False
        for attempt in range(opt.max_halvings + 1):
            b, res, reason = self._attempt(a, ds)
            if not reason:
                break
            corner = self._corner(a, b, ds, angles)
            if corner:
                break
            self.n_failed_steps += 1
            new_ds = ds * opt.shrink
            logger.debug("step rejected at λ = %.6g with ds = %.3g: %s", a.lam, ds, reason)
            if new_ds < opt.ds_min or attempt == opt.max_halvings:
                self._fail(
                    f"The corrector failed at λ = {a.lam:.6g} after {attempt + 1} attempts down to "
                    f"ds = {ds:.3g} (`ds_min` = {opt.ds_min}, `max_halvings` = {opt.max_halvings}); "
                    f"last reason: {reason}"
                )
                self._ds = ds
                return self.status
            ds = new_ds
        self.n_steps += 1
        factor = min(max(opt.target_iterations / max(res.n_iter, 1), opt.shrink), opt.grow)
        self._ds = min(max(ds * factor, opt.ds_min), opt.ds_max)
        if logger.isEnabledFor(logging.DEBUG):  # (a debug call costs ten times its test)
            logger.debug("step %d: λ = %.8g, ds = %.3g, %d Newton iterations", self.n_steps, b.lam, ds, res.n_iter)
        base = self.n_points - 1
        self._accept(b, "arclength", ds, corner=corner)
        if self.status is _RUNNING and self._closes_loop(base):
            self.finish("The branch closed on itself (it returned to the start point).")
        return self.status

    def _corner(self, a, b, ds, angles):
        """Is the step ``a -> b`` (rejected for its turning angle) across a corner of the branch?

        A kink of a non-smooth branch (a contact or a slip that starts) turns the tangent by the
        same angle however short the step, where a smooth curve turns by an angle proportional
        to the step.  After :data:`CORNER_HALVINGS` halvings of the step that each kept at least
        :data:`CORNER_RATIO` of the previous turning angle (and at most :data:`CORNER_MAX_ANGLE`),
        the corrected point is accepted with a relaxed test: a correction up to ``ds·(1 + tan θ)``
        (the hyperplane meets the new piece that far from the prediction).  ``angles`` holds the
        angles of the consecutive rejections of this step (updated here).
        """
        if b is None:
            angles.clear()
            return False
        cos = self._inner(a.t, b.t)
        angle = math.acos(max(min(cos, 1.0), -1.0))
        if angle <= self._options.max_angle:
            angles.clear()  # rejected for another reason
            return False
        angles.append(angle)
        if len(angles) <= CORNER_HALVINGS or angle > CORNER_MAX_ANGLE:
            return False
        recent = angles[-CORNER_HALVINGS - 1:]
        if any(later < CORNER_RATIO * earlier for earlier, later in zip(recent, recent[1:])):
            return False
        z_pred = a.z + ds * a.t
        dist = math.sqrt(self._inner(b.z - z_pred, b.z - z_pred))
        if dist > ds * (1.0 + math.tan(angle)):
            return False
        logger.debug("corner at λ ≈ %.6g: turning angle %.1f° kept over %d halvings", a.lam, math.degrees(angle),
                     CORNER_HALVINGS)
        return True

    def _attempt(self, a, ds):
        """One predictor-corrector attempt of length ``ds``: ``(point, NewtonResult, reason)``."""
        z_pred = a.z + ds * a.t
        res = self._correct(a.z, a.t, ds, z_pred)
        if not res.success:
            return None, res, res.message
        try:
            b = self._evaluate(res.x, a.t, res.n_iter)
            reason = self._rejection(a, b, z_pred, ds)
            if not reason:
                b.values.compute()  # a failing test function rejects the step, as a failing tangent
        except np.linalg.LinAlgError as exc:
            return None, res, f"no tangent at the corrected point ({exc})"
        return b, res, reason

    def predict(self, lam_target):
        """Guess of ``x`` at ``lam_target``: the secant through the last two points when both came
        from fixed-λ steps, else the tangent predictor; shape (n,)."""
        a = self._arrays
        n = self._n
        z1 = a["z"][-1]
        if len(a["z"]) >= 2 and a["kind"][-1] == "natural":
            z0 = a["z"][-2]
            if z1[n] != z0[n]:
                return z1[:n] + (z1[:n] - z0[:n]) * (lam_target - z1[n]) / (z1[n] - z0[n])
        t = self._current.t
        if t[n] == 0.0:
            return z1[:n].copy()
        return z1[:n] + t[:n] / t[n] * (lam_target - z1[n])

    def natural_step(self, lam_target, predictor=None):
        """Fixed-λ Newton step to ``lam_target`` from ``predictor`` (default :meth:`predict`).

        Accepted under the same guards as an arclength step (turning angle, correction size)
        plus: the tangent keeps the sign of dλ/ds.  Grid crossings, special points and bounds
        between the current point and the new one are handled as for :meth:`step`.

        Returns
        -------
        bool
            ``True`` when the step was accepted (the branch gained the point).
        """
        if self.status is not _RUNNING:
            raise RuntimeError(f"Attempt to step a continuation whose status is {self.status.value.lower()!r}.")
        if predictor is None:
            predictor = self.predict(lam_target)
        a = self._current
        n = self._n
        res = self._fixed_newton(predictor, lam_target, self._start_newton)
        ok, reason = False, res.message
        if res.success:
            z_b = np.append(res.x, lam_target)
            z_pred = np.append(predictor, lam_target)
            try:
                b = self._evaluate(z_b, a.t, res.n_iter)
                sigma = self._inner(a.t, z_b - a.z)
                step = math.sqrt(self._inner(z_pred - a.z, z_pred - a.z))
                reason = self._rejection(a, b, z_pred, step, monotone=True)
                if not reason:
                    b.values.compute()
            except np.linalg.LinAlgError as exc:
                reason = str(exc)
            else:
                ok = not reason
        if not ok:
            self.n_failed_steps += 1
            logger.debug("natural step to λ = %.6g rejected: %s", lam_target, reason)
            return False
        self.n_steps += 1
        self._accept(b, "natural", sigma)
        return True

    def _closes_loop(self, base):
        """Did the last step pass the start point (a closed curve traced once)?"""
        if base < 2:
            return False
        z0 = self._start.z
        za, zb = self._arrays["z"][base], self._arrays["z"][-1]
        u = zb - za
        uu = self._inner(u, u)
        if uu == 0:
            return False
        # A pass needs ‖z0 − za‖_W <= (frac + 1/4)‖u‖_W <= 1.25‖u‖_W, and ‖z0 − za‖_W >= θ|λ0 − λa|:
        # a start farther in λ alone (the usual step) is decided without the projection (the
        # factor 2 > 1.25² leaves the rounding of both sides far behind: the same answers)
        dlam = z0[self._n] - za[self._n]
        if self._theta2 * dlam * dlam > 2.0 * uu:
            return False
        frac = self._inner(z0 - za, u) / uu
        if not 0.0 <= frac <= 1.0:
            return False
        gap = z0 - (za + frac * u)
        return math.sqrt(self._inner(gap, gap)) <= 0.25 * math.sqrt(uu) and self._inner(self._start.t, self._current.t) > 0

    # -- events between two accepted points ---------------------------------------------------

    def branch(self):
        """The branch computed so far, as a :class:`Branch`."""
        a = self._arrays
        n = self._n
        z = np.array(a["z"], dtype=float).reshape(-1, n + 1)
        x = z[:, :n]
        record = {}
        if self._records:
            for key in self._records[0]:
                record[key] = np.array([r[key] for r in self._records])
        arrays = dict(
            lam=z[:, n].copy(),
            x=x.copy(),
            tangent=np.array(a["t"], dtype=float).reshape(-1, n + 1),
            norm=np.linalg.norm(x, axis=1),
            newton_iterations=np.array(a["n_iter"], dtype=int),
            n_fev=self._per_point("n_fev", self.n_fev),
            n_jev=self._per_point("n_jev", self.n_jev),
            ds=np.array(a["ds"], dtype=float),
            on_grid=np.array(a["on_grid"], dtype=bool),
            step_kind=np.array(a["kind"], dtype="<U9"),
        )
        values = {k: np.array(v, dtype=float) for k, v in self._values.items()}
        for arr in [*arrays.values(), *record.values(), *values.values()]:
            arr.setflags(write=False)
        return Branch(
            **arrays,
            special_points=confirm_folds(arrays["lam"], arrays["x"], self._special,
                                         start_direction=float(np.sign(arrays["tangent"][0, n])) if z.shape[0] else 0),
            status=self.status,
            message=self.message,
            n_steps=self.n_steps,
            n_failed_steps=self.n_failed_steps,
            record=types.MappingProxyType(record),
            test_values=types.MappingProxyType(values),
        )

    def _per_point(self, name, total):
        """The per-point counts of ``name``, the evaluations after the last kept point (steps that
        failed at the end of the run) on that point: they sum to ``total``."""
        counts = np.array(self._arrays[name], dtype=int)
        if counts.size:
            counts[-1] += total - int(counts.sum())
        return counts

    def __repr__(self):
        return (
            f"Continuation(status={self.status.value.lower()!r}, n_points={self.n_points}, "
            f"lam={self._current.lam if self.n_points else float('nan'):.6g}, ds={self._ds:.3g})"
        )

    @staticmethod
    def _options_newton(value):
        if value is not None and not isinstance(value, Newton):
            raise TypeError(f"`start_newton` must be a hbcore.Newton options object, got {value!r}.")
        return value

