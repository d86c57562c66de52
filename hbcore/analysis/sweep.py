"""Layer: analysis.  The point solver and the frequency sweep behind :func:`hbcore.frequency_response`.

A sweep marches Ω with a warm start and a secant predictor.  Each point is solved by
:class:`PointSolver`, which retries a failed point before it reports it as failed (never as an
answer):

1. secant prediction from the last two converged points (or the last point alone);
2. restart from the last converged solution without the predictor;
3. sub-steps: the interval to the last converged frequency is split into 2, then 4 pieces;
4. regularisation homotopy: the elements' regularisation (``Element.homotopy``) is enlarged
   100× and 10× and brought back, each stage warm-starting the next.

Folds
-----
A warm start cannot pass a fold: beyond it the branch it follows does not exist.  With
``folds='follow'`` (the default of :func:`hbcore.frequency_response`) a point that fails, or
that converged suspiciously far from its secant prediction (a silent jump to another branch:
the correction is larger than the predictor step, the guard of
:func:`hbcore.sweep_or_continue`), is reached instead by pseudo-arclength continuation
(:class:`hbcore.Continuation`) from the last converged point.  The continuation follows the
curve through its folds and stops where it *first crosses the target frequency moving in the
sweep direction* (the continuation's ``lam_bounds`` end exactly there).  That is the state a
quasi-static sweep lands on after a jump (for a hardening Duffing up-sweep: the lower branch
after the upper fold); the folds passed on the way are located and reported.  A non-smooth
branch has corners (a contact or a slip that starts): the continuation crosses them
(:meth:`hbcore.Continuation.step`, the corner test) and reports each as a special point of kind
``'corner'``; one where the curve turns back in Ω is a jump like a fold.  A point that the
crossing cannot reach either is tried by a cold start (the first point's ladder) and by the
forcing ramp of :func:`hbcore.solve` before it is reported as failed.

Multilevel predictor
--------------------
At high harmonic counts a Newton step costs O(n³) and the fine start decides how many are
needed.  With a coarse problem (the same system on fewer harmonics, ``frequency_response(...,
multilevel=)``) every point is first solved on the coarse basis, warm-started along the coarse
sweep, and the fine Newton starts from ``x_f(Ω₁) + P(x_c(Ω) − x_c(Ω₁))`` (``P`` zero-pads the
harmonics): the previous fine solution moved by the coarse level's change, which carries the
low harmonics' motion the secant misses where stick-slip transitions move; the padded coarse
solution ``P x_c(Ω)`` itself is a third candidate (at Nh = 1000 a warm start can be farther
from the stick/slip set than the coarse solution at the same Ω, as cold starts show).  Of these
and the secant guess the one with the smallest residual is tried first, the others and the
previous point stay behind it in the retry ladder.  The coarse level runs only after a point that needed
:data:`MULTILEVEL_MIN_STEPS` fine steps or more (on easy stretches it would cost more than it
saves) and its Newton steps are counted with the point.  The coarse solution at a sweep
point is kept only when it is the image of the fine one (within 25 % of its truncation);
otherwise (the coarse sweep jumped elsewhere, or after a fold crossing) the coarse level is
re-anchored by a coarse Newton from the fine solution's truncation.

Cold start
----------
The first point of a sweep starts from the linear response, which can be far from a stiff
regularised law's solution (tanh(v/ε) friction: the direct damped Newton needs 30-130 steps and
as many line-search halvings again).  When the elements declare a regularisation
(``Element.homotopy``) and the start is that cold linear one, one direct Newton step is taken:
if it needed at most :data:`COLD_FIRST_HALVINGS` halvings the direct Newton goes on (an easy start,
the iterates of before); otherwise the point is solved along the regularisation homotopy from the
linear start: :data:`COLD_HOMOTOPY` times the regularisation, each stage warm-starting the next,
then the law itself.  Should that fail, the direct start and the ladder follow; the answer is
always a converged point of the law itself.

A suspected jump of a *converged* point is confirmed before any continuation starts
(:func:`_confirm_jump`): a jump is a discontinuity, which does not shrink when the step does,
while a strongly curved but continuous piece of curve (regularised friction near a stick-slip
transition) becomes a straight line.  The interval is halved up to :data:`JUMP_CHECK_LEVELS`
times, each midpoint solved by the warm start a finer grid would have used; a midpoint near the
chord of its interval ends the check (no jump: the point is kept, no continuation).  A fold-free
curve therefore costs a few extra Newton solves at its suspect points instead of a continuation
each (``FrequencyResponse.crossings`` counts the continuations a sweep attempted).
"""

import dataclasses
import logging
import math

import numpy as np

from .. import _validate
from ..errors import ArgumentTypeError
from ..continuation import Continuation, ContinuationStatus, PseudoArclength
from ..newton import Newton, NewtonStatus, newton as _newton, self_dot
from ..orbit.family import ResponseFamily
from ..results import FrequencyResponse, ResponseSpecialPoint, Solution
from ..status import Status
from .._krylov import RecycledLU
from ..continuation.march import March, PointRecord, Work
from .multilevel import CoarseLevel, rank_starts

__all__ = ["OmegaProblem", "PointSolver", "full_coefficients", "newton_at", "sweep", "to_solution"]

logger = logging.getLogger(__name__)


def full_coefficients(problem, x, omega):
    """Coefficients on all DOFs, shape (n_dof, n_coef), from the solver's unknowns."""
    if hasattr(problem, "recover"):
        return problem.recover(x, omega)
    return problem.unpack(x).copy()


def newton_at(problem, omega, x0, options, workspace=None, r0=None):
    """Damped Newton on ``R(x, Ω)/scale = 0`` at fixed ``omega``; a :class:`~hbcore.NewtonResult`.

    ``workspace``: a :class:`~hbcore._krylov.RecycledLU` shared by the solves of one sweep level
    (Newton's Krylov solve reuses its factorisation across points).  ``r0``: the scaled residual
    ``R(x0, Ω)/scale`` when the caller has it (Newton's ``r0``).
    """
    scale = problem.residual_scale
    residual, jacobian = problem.residual, problem.jacobian
    if scale == 1.0:  # x/1.0 is x bit for bit: no pass and no new array per residual or Jacobian
        def fun(a):
            return residual(a, omega)

        def jac(a):
            return jacobian(a, omega)
    else:
        def fun(a):
            return residual(a, omega) / scale

        def jac(a):
            return jacobian(a, omega) / scale

    change = getattr(problem, "jacobian_change", None)

    def jac_change(a, a_ref, *, max_rank=None):  # Newton's low-rank solve (linear_solver, lowrank)
        uv = change(a, omega, a_ref, max_rank=max_rank)
        return uv if uv is None or scale == 1.0 else (uv[0], uv[1] / scale)

    return _newton(fun, x0, jac=jac, options=options, workspace=workspace,
                   jac_change=None if change is None else jac_change, r0=r0)


def to_solution(problem, omega, res, work, elapsed):
    """A :class:`~hbcore.Solution` from a Newton result at ``omega``; ``work`` (a
    :class:`~hbcore.continuation.march.Work` or a record) the point's counters, retries included."""
    return Solution(
        omega=float(omega),
        coefficients=full_coefficients(problem, res.x, omega),
        basis=problem.basis,
        success=bool(res.success),
        status=res.status.name,
        message=res.message,
        n_iter=int(work.n_iter),
        n_fev=int(work.n_fev),
        n_jev=int(work.n_jev),
        residual_norms=res.residual_norms,
        time=elapsed,
        problem=problem,
    )


class PointSolver:
    """Point solver with the fall-back ladder of the module docstring (shared by solve and sweeps).

    Parameters
    ----------
    problem : HBProblem or CondensedProblem
    options : Newton
    """

    def __init__(self, problem, options):
        self.problem = problem
        # the stall test ('auto': on here, where a stalled start has a next rung to go to)
        self.options = dataclasses.replace(options, stall=True) if options.stall == "auto" else options
        self._homotopy = {}
        self.workspace = RecycledLU()  # Newton's recycled factorisation, shared by the points

    def _homotopy_problem(self, factor):
        if factor not in self._homotopy:
            new = [e.homotopy(factor) for e in self.problem.elements]
            if all(n is None for n in new):
                self._homotopy[factor] = None
            else:
                els = [n if n is not None else e for n, e in zip(new, self.problem.elements)]
                self._homotopy[factor] = self.problem.with_elements(els)
        return self._homotopy[factor]

    # --- the cold start of a regularised sweep (module docstring) -----------------------------
    def cold(self, omega, x0):
        """Solve the first point of a sweep from the cold start ``x0``; returns as :meth:`point`.

        One direct damped-Newton step; when it needed at most :data:`COLD_FIRST_HALVINGS`
        line-search halvings the direct Newton goes on (the iterates of :meth:`point`), else the
        regularisation homotopy (:data:`COLD_HOMOTOPY`) from ``x0``; should either fail,
        :meth:`point` from ``x0``.  Without a regularisation: :meth:`point` from ``x0``.
        """
        if not COLD_HOMOTOPY or all(e.homotopy(COLD_HOMOTOPY[0]) is None for e in self.problem.elements):
            return self.point(omega, [x0])
        opt = self.options
        first = newton_at(self.problem, omega, x0, dataclasses.replace(opt, max_iter=1), self.workspace)
        total = Work()
        total.add(first)
        if first.success:
            return first, total, 0
        # n_fev = the start's residual + the full step's + one per halving
        if first.n_iter == 1 and first.n_fev - 2 <= COLD_FIRST_HALVINGS:
            res = total.add(newton_at(self.problem, omega, first.x, opt, self.workspace))
            if res.success:
                return res, total, 0
        x = x0
        for factor in COLD_HOMOTOPY:
            res = total.add(newton_at(self._homotopy_problem(factor), omega, x, opt))
            if res.success:  # a failed stage hands on its start: the next one is smoother than the law
                x = res.x
        res = total.add(newton_at(self.problem, omega, x, opt, self.workspace))
        if res.success:
            return res, total, 1
        best, work, tries = self.point(omega, [x0])
        if not best.success and res.residual_norm < best.residual_norm:
            best = res
        total.add(work)
        return best, total, tries + 1
    # --- end of the cold start ---------------------------------------------------------------

    def point(self, omega, guesses, fallback_omega=None, fallback_x=None, residuals=(), *, substeps=True):
        """Solve at ``omega`` trying ``guesses`` then the ladder.

        ``residuals``: the scaled residuals ``R(g, Ω)/scale`` of the first guesses, when the
        caller evaluated them already (Newton then starts from them, see :func:`newton_at`).
        ``substeps=False`` leaves out the sub-steps from ``fallback_x`` (not the homotopy).

        Returns
        -------
        (NewtonResult, Work, int)
            The best result (converged, or the one with the smallest residual), the work spent
            in total (:class:`~hbcore.continuation.march.Work`: Newton steps, residual and
            Jacobian evaluations) and the number of fall-backs tried.
        """
        total = Work()
        best = None
        tries = 0
        for j, g in enumerate(guesses):
            r0 = residuals[j] if j < len(residuals) else None
            res = total.add(newton_at(self.problem, omega, g, self.options, self.workspace, r0))
            if res.success:
                return res, total, tries
            best = res if best is None or res.residual_norm < best.residual_norm else best
            tries += 1
        if substeps and fallback_x is not None and fallback_omega is not None and fallback_omega != omega:
            for n_sub in (2, 4):
                x = fallback_x
                ok = True
                for om in np.linspace(fallback_omega, omega, n_sub + 1)[1:]:
                    res = total.add(newton_at(self.problem, om, x, self.options, self.workspace))
                    if not res.success:
                        ok = False
                        break
                    x = res.x
                tries += 1
                if ok:
                    return res, total, tries
                best = res if res.residual_norm < best.residual_norm else best
        start = fallback_x if fallback_x is not None else guesses[0]
        if self._homotopy_problem(100.0) is not None:
            x = start
            for factor in (100.0, 10.0, 3.0):
                hp = self._homotopy_problem(factor)
                res = total.add(newton_at(hp, omega, x, self.options))
                if res.success:
                    x = res.x
            res = total.add(newton_at(self.problem, omega, x, self.options, self.workspace))
            tries += 1
            if res.success:
                return res, total, tries
            best = res if res.residual_norm < best.residual_norm else best
        return best, total, tries


def OmegaProblem(problem):
    """``R(x, Ω)/scale`` of one harmonic-balance problem, the continuation problem in Ω (old name of
    :meth:`hbcore.orbit.family.ResponseFamily.in_omega`)."""
    return ResponseFamily.in_omega(problem)


#: From this many harmonics a multilevel sweep crosses folds on its coarse level (the folds it
#: reports are then located on Nh/4 harmonics: 2e-6 off in Ω on a Duffing at 4 of 16 harmonics;
#: below it the fine crossing locates them on the sweep's own basis).
COARSE_CROSSING_HARMONICS = 128

#: Budget of one fold crossing.  In the scaled norm a fold spans O(1), steps are at most 0.2 and
#: at least 1e-6 (a non-smooth law whose kinks make the corrector crawl gives up quickly and
#: leaves the point to the retry ladder's result).
_MAX_POINTS = 200


@dataclasses.dataclass(frozen=True)
class _Crossing:
    x: np.ndarray
    special_points: tuple
    branch: object


def _cross(problem, history, omega_to, far, newton_options, work):
    """Follow the curve from the last converged point to its first forward crossing of ``omega_to``
    (the continuation's work added to ``work``, a :class:`~hbcore.continuation.march.Work`).

    ``history`` holds the last (Ω, x) pairs (one or two); ``far`` is the other end of the
    swept range.  Returns a :class:`_Crossing` or ``None`` when the curve leaves the range,
    closes, or a step fails before it gets there.
    """
    w1, x1 = history[-1]
    sign = 1 if omega_to > w1 else -1
    bounds = (min(far, w1), omega_to) if sign > 0 else (omega_to, max(far, w1))
    span = max(abs(far - omega_to), abs(omega_to - w1))
    amp = max(float(np.max(np.abs(x1))), 1e-12)
    # Unknowns scaled by the response size and Ω by the swept range: a fold then spans O(1)
    # in both, and one step of the sweep is the natural first arclength step.
    tangent = None
    ds = abs(omega_to - w1) / span
    if len(history) >= 2:
        w0, x0 = history[-2]
        tangent = np.append(x1 - x0, w1 - w0) * (1 if (w1 - w0) * sign > 0 else -1)
        ds = math.hypot(float(np.linalg.norm(x1 - x0)) / amp, (w1 - w0) / span)
    options = PseudoArclength(
        ds=min(max(ds, 1e-4), 0.1), ds_min=1e-6, ds_max=0.2, theta=1.0 / span, x_scale=amp,
        newton=dataclasses.replace(newton_options, max_iter=min(newton_options.max_iter, 12)),
        max_halvings=8,
    )
    try:
        cont = Continuation(OmegaProblem(problem), x1, w1, arclength=options, direction=sign,
                            lam_bounds=bounds, max_points=_MAX_POINTS, tangent=tangent, correct_start=False)
    except (ValueError, np.linalg.LinAlgError):
        return None
    while cont.status == ContinuationStatus.RUNNING:
        cont.step()
    br = work.add_branch(cont.branch())
    if br.status != ContinuationStatus.FINISHED or br.n_points < 2:
        return None
    if abs(br.lam[-1] - omega_to) > 1e-12 * (1.0 + abs(omega_to)):
        return None
    return _Crossing(br.x[-1].copy(), br.special_points, br)


def _turns(point):
    """A special point of a crossing where the curve turns back in Ω: a fold, or a corner that
    is one (a kink of a non-smooth branch where it turns: ``data['turn']``)."""
    return point.kind == "fold" or (point.kind == "corner" and bool(point.data.get("turn")))


def _special(problem, points, n_coef=None):
    """The crossing's special points as response points; ``n_coef``: pad a coarse level's
    coefficients to the sweep's basis (their harmonics above the coarse basis are zero)."""
    n_dof = problem.system.n_dof
    out = []
    for p in points:
        coef = full_coefficients(problem, np.asarray(p.x), p.lam).reshape(n_dof, -1)
        if n_coef is not None and coef.shape[1] < n_coef:
            coef = np.pad(coef, ((0, 0), (0, n_coef - coef.shape[1])))
        out.append(ResponseSpecialPoint(kind=p.kind, index=-1, value=float(p.lam), omega=float(p.lam),
                                        coefficients=coef, located=p.located))
    return out


#: Regularisation factors of the homotopy that solves a hard cold first point (module docstring,
#: "Cold start"), largest first; the law itself (factor 1) ends the path.  Measured on tanh
#: friction (the 40 bench_core --peer cases and the --step sweep, Nh 10-50, ε = 1e-2 and 1e-3):
#: (50, 7) and (30, 5) cost the least Newton work, (100, 10, 3) ~2 % more, (10,) or (20,) 5-10 %.
COLD_HOMOTOPY = (50.0, 7.0)
#: A cold start whose first direct Newton step needs more line-search halvings than this (a stiff
#: law far from its solution) goes to the homotopy; otherwise the direct Newton goes on.  Measured
#: on the same 42 cold starts (Newton work, a halving counted as 0.4 step): 1 costs 895 units,
#: 0 901, 2 1500 (= the direct start, 1514); stopping the direct Newton at its first step with
#: more than 2 halvings 893, but 20-45 % dearer on the moderate Nh = 10 peer windows.
COLD_FIRST_HALVINGS = 1

#: The multilevel predictor runs after a point that needed at least this many fine Newton steps
#: (stick-slip stretches); on easy stretches (1 step from the secant, pure slip) the coarse solve
#: would cost more than it saves.  Measured (docs/benchmarks.md section 5, *Fewer Newton steps at
#: stick-slip points*): 2 instead of 3 takes 4.8 % fewer fine steps on 28 stick-slip windows at
#: Nh = 200 and on 8 at Nh = 500 (a 2-step point is often followed by a 5-11-step one when the
#: coarse level idles), and costs ~4 more coarse steps (on Nh/4) per 11-point slip window.
MULTILEVEL_MIN_STEPS = 2


def sweep(problem, omegas, *, x0_guess, options, predictor="secant", folds="follow", progress=False,
          callback=None, coarse=None, cold_homotopy=False, ramp=None, substeps=True):
    """Sweep ``problem`` over ``omegas`` (validated by the caller); returns a FrequencyResponse.

    The :class:`~hbcore.analysis.march.March` over ``omegas`` driving :class:`SweepPolicy`.
    ``coarse``: the same problem on fewer harmonics, for the multilevel predictor (or ``None``).
    ``cold_homotopy``: ``x0_guess`` is the cold linear start; a point without a converged
    predecessor is then solved by :meth:`PointSolver.cold` (module docstring, "Cold start").
    ``ramp``: ``ramp(problem, omega, options) -> (NewtonResult or None, Newton steps)``, the last
    rung of a point that a failed crossing left (:func:`hbcore.solve`'s forcing ramp), or ``None``.
    ``substeps=False``: no sub-steps in the ladder (:meth:`PointSolver.point`; hbcore.steady_states).
    """
    policy = SweepPolicy(problem, omegas, x0_guess=x0_guess, options=options, predictor=predictor, folds=folds,
                         coarse=coarse, cold_homotopy=cold_homotopy, ramp=ramp, substeps=substeps)
    user = None
    if callback is not None:
        def user(i, rec):
            callback(i, to_solution(problem, rec.value, rec.data["res"], rec, rec.time))
    records = March(omegas, policy, callback=user, progress=progress, label="frequency_response").run()
    return _response(problem, omegas, records, policy)


class SweepPolicy:
    """One point of a frequency sweep (the march's policy): warm start, secant predictor, the
    retry ladder, the multilevel predictor and, with ``folds='follow'``, the fold crossing."""

    def __init__(self, problem, omegas, *, x0_guess, options, predictor, folds, coarse, cold_homotopy, ramp=None,
                 substeps=True):
        self.problem, self.options, self.predictor, self.folds = problem, options, predictor, folds
        self.x0_guess, self.cold_homotopy, self.ramp, self.substeps = x0_guess, cold_homotopy, ramp, substeps
        self.solver = PointSolver(problem, options)
        self.level = CoarseLevel(problem, coarse, options, newton_at) if coarse is not None else None
        self.last_fine = MULTILEVEL_MIN_STEPS  # fine Newton steps of the last point (the first is cold)
        self.last_win = -2  # rank_starts: the start chosen last time (from the end; -2 the coarse-corrected)
        self.specials = []
        self.lo, self.hi = float(omegas.min()), float(omegas.max())

    def _starts(self, march, om, work):
        """The starts of the point at ``om``: (guesses, their residuals, secant guess, coarse used);
        the residuals evaluated to rank them counted in ``work``."""
        history, level = march.history, self.level
        guesses, start_residuals, x_pred, use_level = [], (), None, False
        if not history:
            guesses.append(self.x0_guess(om))
            return guesses, start_residuals, x_pred, use_level
        use_level = level is not None and self.last_fine >= MULTILEVEL_MIN_STEPS
        if level is not None and not use_level:
            level.history = []  # idle on an easy stretch: re-anchored when it is needed
        if self.predictor == "secant":
            x_pred = march.secant(om)
            if x_pred is not None:
                guesses.append(x_pred)
        coarse_starts = level.predict(history, om) if use_level else ()
        if coarse_starts:
            guesses, start_residuals, self.last_win = rank_starts(self.problem, om, guesses + list(coarse_starts),
                                                                   self.last_win)
            work.n_fev += len(guesses)
        guesses.append(march.last[1])
        return guesses, start_residuals, x_pred, use_level

    def _cross_here(self, history, om, far, work):
        """The fold crossing to ``om``: ``(crossing, fine starts at om, the problem it ran on)``.

        With a coarse level from :data:`COARSE_CROSSING_HARMONICS` harmonics (a multilevel sweep,
        Nh >= 128 by default) the crossing runs there and its end, prolonged (moved from the last
        fine point by the coarse change, and padded), is the fine start: a crossing on the exact
        friction law at Nh = 1000 took 200 continuation points and 190 s on the fine level without
        arriving, 39 points and 1.3 s on Nh = 250 (docs/benchmarks.md, section 5).  Its work is
        the coarse level's (counted with the point); a fine crossing's goes to ``work``.  The fine
        crossing is the fall-back where the coarse level cannot be anchored."""
        level = self.level
        coarse = level is not None and self.problem.basis.n_harmonics >= COARSE_CROSSING_HARMONICS
        anchored = level.anchor(history[-2:]) if coarse else []
        if not anchored:
            crossing = _cross(self.problem, history, om, far, self.options, work)
            return crossing, (() if crossing is None else (crossing.x,)), self.problem
        crossing = _cross(level.coarse, anchored, om, far, self.options, level.work)
        if crossing is None:
            return None, (), level.coarse
        moved = history[-1][1] + level.prolong(crossing.x - anchored[-1][1])
        return crossing, (moved, level.prolong(crossing.x)), level.coarse

    def _follow(self, march, i, om, res, work, n_retry, rec):
        """``folds='follow'``: a failed or jumped point reached by continuation through the folds
        (its work added to ``work``)."""
        history, problem, options = march.history, self.problem, self.options
        far = self.lo if om > history[-1][0] else self.hi
        rec.data["crossings"] += 1
        crossing, starts, ran_on = self._cross_here(history, om, far, work)
        if crossing is not None:
            if len(starts) > 1:
                starts, _, _ = rank_starts(problem, om, list(starts), -1)
                work.n_fev += len(starts)
            for start in starts:
                polished = work.add(newton_at(problem, om, start, options, self.solver.workspace))
                if polished.success:
                    break
            if polished.success:
                n_fold = sum(1 for p in crossing.special_points if _turns(p))
                if n_fold or not res.success:
                    rec.data["jumped"] = n_fold > 0
                    res = polished
                    n_retry += 1
                self.specials.extend((i, p) for p in _special(ran_on, crossing.special_points, problem.n_coef))
                if n_fold:
                    logger.info("frequency_response: passed %d fold(s) before Ω=%g", n_fold, om)
        return res, n_retry

    def _restart(self, om, res, work, n_retry, rec):
        """A point the warm starts and the fold crossing could not reach: a cold start at ``om``
        (the first point's ladder), then the forcing ramped in (:func:`hbcore.solve`'s last rung).
        The state found is on another branch than the history's (``jumped``; the fold or corner
        between them was not located; its work added to ``work``)."""
        x = self.x0_guess(om)
        if self.cold_homotopy:
            cold, w, tries = self.solver.cold(om, x)
        else:
            cold, w, tries = self.solver.point(om, [x])
        work.add(w)
        n_retry += tries + 1
        if not cold.success and cold.status.name != "SINGULAR" and self.ramp is not None:
            ramp, w = self.ramp(self.problem, om, self.options, self.level.coarse if self.level is not None else None)
            work.add(w)
            n_retry += 1
            cold = ramp if ramp is not None else cold
        if cold.success:
            rec.data["jumped"] = True
            logger.info("frequency_response: Ω=%g reached by a cold start after a failed crossing", om)
            return cold, n_retry
        return (cold if cold.residual_norm < res.residual_norm else res), n_retry

    def solve(self, march, i, om):
        """Solve the sweep point ``i`` at ``om``; returns its :class:`PointRecord`."""
        problem, level, history = self.problem, self.level, march.history
        rec = PointRecord(value=om, x=None, success=False, data=dict(jumped=False, crossings=0, coarse=0))
        coarse0 = dataclasses.replace(level.work) if level is not None else None
        work = Work()
        guesses, start_residuals, x_pred, use_level = self._starts(march, om, work)
        fb_om, fb_x = march.last
        if self.cold_homotopy and not history:
            res, w, n_retry = self.solver.cold(om, guesses[0])
        else:
            res, w, n_retry = self.solver.point(om, guesses, fb_om, fb_x, start_residuals, substeps=self.substeps)
        work.add(w)
        suspect = not res.success
        if (self.folds == "follow" and not suspect and x_pred is not None
                and _jump_suspected(res.x, x_pred, history[-1][1])):
            suspect, w = _confirm_jump(problem, history, om, res.x, self.options)
            work.add(w)
        if self.folds == "follow" and history and suspect and om != history[-1][0]:
            res, n_retry = self._follow(march, i, om, res, work, n_retry, rec)
            if not res.success:
                res, n_retry = self._restart(om, res, work, n_retry, rec)
        jumped = rec.data["jumped"]
        if res.success:
            if jumped:
                march.forget()  # the secant through a jump would point off the new branch
            march.accept(om, res.x)
            if use_level or (level is not None
                             and work.n_iter - level.work.since(coarse0).n_iter >= MULTILEVEL_MIN_STEPS):
                level.accept(om, res.x, restart=bool(jumped))
        else:
            logger.debug("frequency_response: no convergence at Ω=%g (%s)", om, res.status.name)
        if level is not None:  # the coarse level's work belongs to the point it served
            coarse = level.work.since(coarse0)
            rec.data["coarse"] = coarse.n_iter
            self.last_fine = work.n_iter
            work.add(coarse)
        rec.add_work(work)
        rec.x, rec.success, rec.retries, rec.status = res.x, bool(res.success), n_retry, _STATUS_NAME[res.status]
        # (the point's coefficients, ``full_coefficients`` of ``rec.x``, are gathered by _response)
        data = rec.data
        data["res"], data["residual"] = res, res.residual_norm
        return rec


def _response(problem, omegas, records, policy):
    """The FrequencyResponse of a sweep from its march's records."""
    m = omegas.size
    n_dof = problem.system.n_dof
    shape = (m, n_dof, problem.n_coef)
    if hasattr(problem, "recover"):  # a condensed problem: every DOF recovered at the point's Ω
        raw = np.zeros(shape)
        for i, r in enumerate(records):
            raw[i] = problem.recover(r.x, r.value)
    else:  # full_coefficients of every point (its unknowns as they are), in one copy
        raw = np.array([r.x for r in records], dtype=float).reshape(shape)
    conv = np.array([r.success for r in records], dtype=bool).reshape(m)
    coefs = np.full(shape, np.nan)
    coefs[conv] = raw[conv]
    iters = np.array([r.n_iter for r in records], dtype=int).reshape(m)
    n_fev = np.array([r.n_fev for r in records], dtype=int).reshape(m)
    n_jev = np.array([r.n_jev for r in records], dtype=int).reshape(m)
    resid = np.array([r.data["residual"] for r in records], dtype=float).reshape(m)
    times = np.array([r.time for r in records], dtype=float).reshape(m)
    retries = np.array([r.retries for r in records], dtype=int).reshape(m)
    jumped = np.array([r.data["jumped"] for r in records], dtype=bool).reshape(m)
    crossings = np.array([r.data["crossings"] for r in records], dtype=int).reshape(m)
    coarse_iters = np.array([r.data["coarse"] for r in records], dtype=int).reshape(m) if policy.level is not None else None
    special_points = tuple(dataclasses.replace(p, index=_bracket(omegas, conv, i)) for i, p in policy.specials)
    message = _sweep_message(omegas, conv, special_points, policy.folds)
    for arr in (coefs, raw, conv, jumped, crossings) + ((coarse_iters,) if coarse_iters is not None else ()):
        arr.setflags(write=False)
    return FrequencyResponse(
        omega=omegas.copy(), coefficients=coefs, basis=problem.basis, converged=conv, iterations=iters,
        residual=resid, times=times, retries=retries, status=tuple(_point_status(r.status) for r in records),
        message=message,
        problem=problem, raw_coefficients=raw, special_points=special_points, jumped=jumped, crossings=crossings,
        coarse_iterations=coarse_iters, n_fev=n_fev, n_jev=n_jev,
    )


#: The :class:`~hbcore.NewtonStatus` names a point record keeps (``enum`` members' ``name`` is a
#: Python-level property: a dict read a point instead), and the :class:`~hbcore.Status` of each.
_STATUS_NAME = {s: s.name for s in NewtonStatus}
_POINT_STATUS = {s.name: Status.of(s.name) for s in NewtonStatus}


def _point_status(name):
    """``Status.of(name)`` of a record's status name, by a dict read for Newton's."""
    status = _POINT_STATUS.get(name)
    return Status.of(name) if status is None else status


def _sweep_message(omegas, conv, special_points, folds):
    """The sweep's message (and the one warning that names its unconverged points)."""
    m = omegas.size
    n_fail = int(m - conv.sum())
    folds_found = [p.value for p in special_points if p.kind == "fold"]
    if n_fail == 0:
        message = "all points converged"
    else:
        message = (f"{n_fail} of {m} points did not converge (NaN in every measure; last iterates in "
                   f"`raw_coefficients`, reasons in `status`)")
    if folds_found:
        message += "; folds at Ω = " + ", ".join(f"{w:.6g}" for w in folds_found)
    corners = [p.value for p in special_points if p.kind == "corner"]
    if corners:
        message += "; corners at Ω = " + ", ".join(f"{w:.6g}" for w in corners)
    if n_fail:
        bad = omegas[~conv]
        hint = ("try a finer Ω grid, more harmonics or `newton=hbcore.Newton(max_iter=...)`; "
                "`hbcore.steady_states` or `hbcore.continue_response` follow every branch")
        if folds == "ignore":
            hint = "pass `folds='follow'` to continue through folds; or " + hint
        logger.warning("frequency_response: %d of %d points did not converge (Ω in [%.6g, %.6g]); %s.",
                       n_fail, m, bad.min(), bad.max(), hint)
    return message


def _bracket(omegas, conv, i):
    """Index of the converged point before point ``i`` (the fold lies between it and ``i``)."""
    ok = np.nonzero(conv[:i])[0]
    return int(ok[-1]) if ok.size else 0


def _jump_suspected(x, x_pred, x_last):
    """A silent jump to another branch? (module docstring)

    The corrector moved farther than the predictor step, and the point moved more than twice as
    far as the secant predicted: a discontinuity of the curve, not a coarse grid on a smooth one.
    """
    step = _norm2(x_pred - x_last)
    corr = _norm2(x - x_pred)
    move = _norm2(x - x_last)
    return corr > max(step, 1e-8 * (1.0 + _norm2(x_last))) and move > 2.0 * step


def _norm2(v):
    """``float(np.linalg.norm(v))`` of a flat float vector, bit for bit: numpy's norm is
    ``sqrt(v.dot(v))`` there, without its Python-level dispatch (once a point, four norms);
    ``v·v`` by Newton's BLAS product (:data:`hbcore.newton.self_dot`, numpy's bit for bit)."""
    return math.sqrt(self_dot(v))


#: Halvings of the interval a suspected silent jump is checked on (:func:`_confirm_jump`): a
#: jump must still be there on an eighth of the sweep step.
JUMP_CHECK_LEVELS = 3
#: A midpoint farther than this from its interval's chord, relative to half the chord, keeps the
#: jump suspected.  A continuous curve ``x0 + a·h + b·h²`` gives at most 0.5 (pure curvature), a
#: kink at most 1 on one level and 0 inside the half that holds it; a jump stays near 1.
JUMP_CHORD_RATIO = 0.75


def _confirm_jump(problem, history, omega, x, options):
    """Is the converged ``x`` at ``omega`` across a jump from the last converged point?

    Bisection of the last sweep interval (module docstring): each midpoint is solved from the
    secant through the two points before it on the old branch's side.  Returns
    ``(suspected, newton_steps)``: ``True`` when the change stays concentrated in one half on
    every level (or a midpoint does not converge), ``False`` as soon as a midpoint lies near
    the chord of its interval.  ``newton_steps`` is a :class:`~hbcore.continuation.march.Work`
    (with the residual and Jacobian evaluations).
    """
    (w_prev, x_prev), (wa, xa) = (history[-2], history[-1]) if len(history) >= 2 else ((None, None), history[-1])
    wb, xb = omega, x
    steps = Work()
    for _ in range(JUMP_CHECK_LEVELS):
        wm = 0.5 * (wa + wb)
        start = xa if w_prev is None or w_prev == wa else xa + (xa - x_prev) * (wm - wa) / (wa - w_prev)
        res = steps.add(newton_at(problem, wm, start, options))
        if not res.success:
            return True, steps
        half = 0.5 * float(np.linalg.norm(xb - xa))
        off = float(np.linalg.norm(res.x - 0.5 * (xa + xb)))
        if off <= JUMP_CHORD_RATIO * max(half, 1e-300):
            return False, steps
        # go on in the half that holds most of the change, marching from the old branch's side
        if np.linalg.norm(res.x - xa) >= np.linalg.norm(xb - res.x):
            wb, xb = wm, res.x
        else:
            (w_prev, x_prev), (wa, xa) = (wa, xa), (wm, res.x)
    return True, steps


def check_sweep_options(predictor, folds):
    """Validate the sweep's option strings (errors name the argument)."""
    _validate.one_of("predictor", predictor, {"secant", "none"})
    _validate.one_of("folds", folds, {"follow", "ignore"})


def default_newton(newton):
    """``newton`` or the default :class:`~hbcore.Newton`, type-checked."""
    opts = newton if newton is not None else Newton()
    if not isinstance(opts, Newton):
        raise ArgumentTypeError(f"`newton` must be an hbcore.Newton options object, got {type(opts).__name__}.")
    return opts
