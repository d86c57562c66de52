"""Layer: solvers.  Drivers of the stepper: :func:`continuation` (pseudo-arclength throughout) and
:func:`sweep_or_continue` (a natural sweep that switches to arclength only near folds).

Both drive :class:`~hbcore.continuation.Continuation` through its public stepper protocol
(:mod:`hbcore.continuation.stepper`).
"""

import logging

import numpy as np

from .. import _validate
from ..errors import ConvergenceError
from ..newton import Newton
from .branch import join_halves
from .options import ContinuationStatus, PseudoArclength, check_lam_bounds
from .march import March, PointRecord
from .stepper import Continuation

__all__ = ["continuation", "sweep_or_continue"]

logger = logging.getLogger("hbcore.continuation")


def continuation(problem, x0, lam0, *, arclength=None, direction=+1, lam_bounds=(-np.inf, np.inf), max_points=500,
                 callback=None, test_functions=None, record=None, lam_grid=None, throw=False, options=None):
    """Trace the solution curve of ``R(x, λ) = 0`` through ``(x0, lam0)`` by pseudo-arclength.

    The start guess is first corrected at fixed ``lam0`` by Newton; then :meth:`Continuation.step`
    is repeated until the branch leaves ``lam_bounds``, reaches ``max_points``, closes on itself,
    the ``callback`` stops it, or a step fails at ``ds_min`` (see the module docstring for the
    predictor, the corrector and the step control).

    Parameters
    ----------
    problem : object
        ``residual(x, lam)``, ``jacobian(x, lam)``, ``dlam(x, lam)``; see the module docstring.
    x0 : array_like, shape (n,)
    lam0 : float
    arclength : PseudoArclength, optional
    direction : {+1, -1, 'both'}
        Initial sign of ``dλ/ds``.  ``'both'`` runs ``-1`` and ``+1`` from the start point and
        joins them into one branch ordered along the arclength (the ``-1`` half reversed, its
        tangents negated; ``max_points`` applies to each half).  At a bound of ``lam_bounds``
        only the direction into the interval is run.
    lam_bounds : (float, float)
    max_points : int
    callback : callable ``callback(index, x, lam) -> bool or None``, optional
    test_functions : dict of str to callable ``f(x, lam, tangent, J) -> float``, optional
    record : callable ``record(x, lam) -> dict``, optional
    lam_grid : array_like, optional
        λ values at which exact points are inserted (flagged ``on_grid``).
    throw : bool
        Raise :class:`~hbcore.errors.ConvergenceError` (with the branch as ``.result``) when the
        continuation fails instead of returning the failed branch.
    options : PseudoArclength, optional
        The old spelling of ``arclength`` (DeprecationWarning).

    Returns
    -------
    Branch

    Raises
    ------
    ValueError, TypeError
        Invalid arguments (the message names the argument).
    ConvergenceError
        Only with ``throw=True``, when the status is ``'failed'``.

    Examples
    --------
    >>> import numpy as np
    >>> circle = ContinuationProblem(
    ...     residual=lambda x, lam: np.array([x[0]**2 + lam**2 - 1.0]),
    ...     jacobian=lambda x, lam: np.array([[2.0 * x[0]]]),
    ...     dlam=lambda x, lam: np.array([2.0 * lam]))
    >>> branch = continuation(circle, [1.0], 0.0)
    >>> [round(p.lam, 8) for p in branch.folds]
    [1.0, -1.0]
    """
    arclength = _validate.renamed("arclength", arclength, "options", options)
    kwargs = dict(arclength=arclength, lam_bounds=lam_bounds, max_points=max_points, callback=callback,
                  test_functions=test_functions, record=record, lam_grid=lam_grid)
    if isinstance(direction, str):
        if direction != "both":
            raise ValueError(f"`direction` must be +1, -1 or 'both', got {direction!r}.")
        lo, hi = check_lam_bounds(lam_bounds)
        if float(lam0) in (lo, hi):  # at a bound only one direction leads into the interval
            return continuation(problem, x0, lam0, direction=1 if float(lam0) == lo else -1, throw=throw, **kwargs)
        back = Continuation(problem, x0, lam0, direction=-1, **kwargs)
        _run(back)
        if back.n_points == 0:
            branch = back.branch()
        else:
            fwd = Continuation(problem, back.start_x, lam0, direction=+1, correct_start=False, **kwargs)
            _run(fwd)
            branch = join_halves(back.branch(), fwd.branch())
    else:
        cont = Continuation(problem, x0, lam0, direction=direction, **kwargs)
        _run(cont)
        branch = cont.branch()
    return _report(branch, "continuation", throw, title="Continuation")


class _FoldSwitch:
    """:func:`sweep_or_continue`'s policy of the march: step ``index`` reaches ``lams[index + 1]``
    by natural steps (rule 2), else switches to arclength mode (rule 3) and steps the
    continuation until it may return (rule 5); the march then goes on at the first grid value
    beyond the continuation (:meth:`March.resume_at`), or stops where the curve ended."""

    def __init__(self, cont, lams, sign, fold_threshold, theta, n):
        self.cont, self.lams, self.sign, self.fold_threshold, self.theta, self.n = (
            cont, lams, sign, fold_threshold, theta, n)

    def solve(self, march, index, target):
        cont, running = self.cont, ContinuationStatus.RUNNING
        if self.theta * abs(cont.tangent[self.n]) < self.fold_threshold:
            reason = "fold ahead"
        else:
            ok = cont.natural_step(target)
            if not ok:
                mid = 0.5 * (cont.lam + target)
                ok = cont.natural_step(mid)
                ok = ok and cont.status == running and cont.natural_step(target)
            if ok:
                return PointRecord(value=cont.lam, x=cont.x, success=True, data={"mode": "natural"})
            reason = "Newton failed"
        if cont.status == running:
            logger.info("sweep: switching to arclength at λ = %.6g (%s)", cont.lam, reason)
            self._arclength(march, cont.lam, target, len(cont.special_points))
        if cont.status != running:
            march.stop()
        return PointRecord(value=cont.lam, x=cont.x, success=cont.status == running, data={"mode": "arclength"})

    def _arclength(self, march, entry_lam, entry_target, entry_folds):
        """Arclength steps until the curve moves on in the sweep direction past its obstacle."""
        cont, lams, sign = self.cont, self.lams, self.sign
        while True:
            cont.step()
            if cont.status != ContinuationStatus.RUNNING:
                return
            t_lam = self.theta * cont.tangent[self.n] * sign
            folds = sum(1 for p in cont.special_points[entry_folds:] if p.kind == "fold")
            progressed = folds > 0 or (cont.lam - entry_target) * sign >= 0
            if t_lam >= self.fold_threshold and progressed:
                ahead = np.nonzero((lams - cont.lam) * sign > 1e-13 * (1 + abs(cont.lam)))[0]
                if ahead.size == 0:
                    cont.finish("Reached the end of `lams`.")
                    return
                march.resume_at(int(ahead[0]) - 1)
                logger.info("sweep: back to the natural sweep at λ = %.6g (from λ = %.6g)", cont.lam, entry_lam)
                return


def _report(branch, name, throw, title=None):
    """Warn of a failed branch (and raise ``ConvergenceError`` with ``throw``); returns it."""
    if not branch.success:
        logger.warning("%s failed: %s", name, branch.message)
        if throw:
            raise ConvergenceError(f"{title or name} failed: {branch.message}", branch)
    return branch


def _run(cont):
    while cont.status == ContinuationStatus.RUNNING:
        cont.step()


def sweep_or_continue(problem, x0, lams, *, newton=Newton(), arclength=PseudoArclength(), fold_threshold=0.25,
                      max_points=None, callback=None, test_functions=None, record=None, throw=False):
    """Natural-parameter sweep over ``lams`` that switches to pseudo-arclength only where needed.

    The cheap path (one fixed-λ Newton solve per requested value) is taken wherever it is safe;
    pseudo-arclength is used only across the parts of the curve that a sweep cannot follow.

    Rule
    ----
    1. The start guess ``x0`` is corrected at ``lams[0]`` (fixed λ, ``newton`` options).
    2. *Sweep mode.*  From the current point, solve at the next value ``lams[i+1]`` with Newton
       at fixed λ, warm-started by the secant predictor through the last two points (the
       tangent predictor after the start or after arclength mode).  A sweep step is accepted
       only under the arclength guards (turning angle ≤ ``arclength.max_angle``, correction no
       larger than the predictor step) and if the tangent keeps the sweep direction in λ: this
       catches silent jumps to another branch near a fold.
    3. Switch to *arclength mode* when either
       (a) the step to ``lams[i+1]`` is rejected, then also a retry at the midpoint
       ``(λ_i + lams[i+1])/2`` (kept as an off-grid point) or the step from that midpoint; or
       (b) a fold is ahead: the scaled λ-component of the tangent at the current point,
       ``θ·|dλ/ds|`` (in ``[0, 1]``), is below ``fold_threshold``.
    4. In arclength mode :meth:`Continuation.step` is repeated; every crossing of a value in
       ``lams`` (in either λ direction) is inserted as an exact point flagged ``on_grid``, so a
       folded curve yields several points at the same grid λ, ordered along the arclength.
    5. Return to sweep mode after an arclength step that ends moving in the sweep direction with
       ``θ·dλ/ds·sign >= fold_threshold`` and that has made progress: either a fold was passed
       since entering arclength mode or λ is beyond the grid value the sweep could not reach.
       The sweep resumes at the first grid value beyond the current λ.
    6. Stop at the last grid value (or where the curve leaves ``[min(lams), max(lams)]``), at
       ``max_points``, or with status ``'failed'`` when arclength steps fail at ``ds_min``.

    Parameters
    ----------
    problem : object
        ``residual``, ``jacobian``, ``dlam`` (module docstring).
    x0 : array_like, shape (n,)
        Guess of the solution at ``lams[0]``.
    lams : array_like, shape (k,)
        Strictly monotone λ values, ``k >= 2``.
    newton : Newton
        Options of the fixed-λ solves (start and sweep steps).
    arclength : PseudoArclength
        Options of arclength mode (its ``newton`` is the corrector).
    fold_threshold : float
        In ``[0, 1)``; see rule 3(b).  0 disables the tangent test (switch only on failure).
    max_points : int, optional
        Default ``20·k + 100``.
    callback, test_functions, record
        As for :func:`continuation`.
    throw : bool
        Raise :class:`~hbcore.errors.ConvergenceError` on failure.

    Returns
    -------
    Branch
        ``step_kind`` tells which points came from the sweep (``'natural'``), from arclength
        steps (``'arclength'``) or were inserted at grid values (``'located'``); select the
        grid values with ``branch.on_grid``.
    """
    lams = _validate.finite_array("lams", lams, ndim=1)
    if lams.size < 2:
        raise ValueError(f"`lams` must hold at least 2 values, got {lams.size}.")
    steps = np.diff(lams)
    if not (np.all(steps > 0) or np.all(steps < 0)):
        raise ValueError(f"`lams` must be strictly monotone, got {lams!r}.")
    newton = _validate.options("newton", newton, Newton)
    arclength = _validate.options("arclength", arclength, PseudoArclength)
    fold_threshold = _validate.finite_float("fold_threshold", fold_threshold, minimum=0.0)
    if fold_threshold >= 1.0:
        raise ValueError(f"`fold_threshold` must be < 1, got {fold_threshold}.")
    sign = 1 if steps[0] > 0 else -1
    if max_points is None:
        max_points = 20 * lams.size + 100
    x0 = _validate.finite_array("x0", x0, ndim=1)

    cont = Continuation(
        problem, x0, float(lams[0]), arclength=arclength, direction=sign,
        lam_bounds=(float(lams.min()), float(lams.max())), max_points=max_points, callback=callback,
        test_functions=test_functions, record=record, lam_grid=lams, start_newton=newton)
    if cont.status == ContinuationStatus.RUNNING:
        # the march over the grid values beyond the start, one value (or an arclength stretch) a step
        March(lams[1:], _FoldSwitch(cont, lams, sign, fold_threshold, arclength.theta, x0.shape[0]), history=0,
              label="sweep_or_continue", single_threaded=False).run()
        if cont.status == ContinuationStatus.RUNNING:
            cont.finish("Reached the end of `lams`.")
    return _report(cont.branch(), "sweep_or_continue", throw)


