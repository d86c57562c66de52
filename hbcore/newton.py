"""Layer: solvers.  A generic damped Newton solver.

It sees a residual function, its Jacobian and a starting point, nothing else: it knows nothing
about harmonic balance (an architecture test enforces that this module imports no HB module).

Convergence is declared only when the residual norm is below ``ftol``; a step that becomes
tiny while the residual is still large is reported as stagnation, never as success.
"""

import enum
import logging
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.linalg.blas
import scipy.linalg.lapack
import scipy.sparse
import scipy.sparse.linalg

from . import _validate
from ._krylov import RecycledLU
from .errors import ArgumentError, ArgumentTypeError, ConvergenceError

__all__ = ["Newton", "NewtonResult", "NewtonStatus", "newton"]

logger = logging.getLogger(__name__)


class NewtonStatus(enum.Enum):
    """Termination reasons; each value is the message shown to the user."""

    CONVERGED = "The residual norm is below `ftol`."
    MAX_ITER = "The iteration cap `max_iter` was reached before the residual fell below `ftol`; try a better start, a finer sweep step or a larger `max_iter`."
    STAGNATED = "The Newton step fell below `xtol` while the residual is still above `ftol`; the problem may be non-smooth or ill-conditioned at this point."
    SINGULAR = "The Jacobian is singular (or not finite) at the current iterate."
    NONFINITE = "The residual became non-finite (NaN or inf)."
    LINE_SEARCH = "The line search found no decrease of the residual after `max_backtracks` halvings."
    STALLED = ("The residual stopped improving for half of `max_iter` steps (the stall test, `Newton(stall=...)`); "
               "a retry ladder goes on to its next start.")

    @property
    def success(self):
        return self is NewtonStatus.CONVERGED


@dataclass(frozen=True, init=False)
class NewtonResult:
    """Outcome of one Newton solve.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Last iterate (the solution when ``success``).
    success : bool
    status : NewtonStatus
    message : str
    n_iter : int
        Newton steps taken (Jacobian factorisations).
    n_fev, n_jev : int
        Residual and Jacobian evaluations.
    residual_norms : ndarray, shape (n_iter + 1,)
        ``‖R‖∞`` at every accepted iterate, starting with ``x0``: the history that shows
        quadratic (or merely linear) convergence.
    step_norms : ndarray, shape (n_iter,)
    """

    x: np.ndarray
    success: bool
    status: NewtonStatus
    message: str
    n_iter: int
    n_fev: int
    n_jev: int
    residual_norms: np.ndarray = field(repr=False)
    step_norms: np.ndarray = field(repr=False)

    def __init__(self, x, success, status, message, n_iter, n_fev, n_jev, residual_norms, step_norms):
        # one per Newton solve, several per sweep point: one instance-dict update instead of the
        # frozen dataclass's object.__setattr__ per field (the same fields, still frozen)
        self.__dict__.update(x=x, success=success, status=status, message=message, n_iter=n_iter, n_fev=n_fev,
                             n_jev=n_jev, residual_norms=residual_norms, step_norms=step_norms)

    @property
    def residual_norm(self):
        return float(self.residual_norms[-1])


@dataclass(frozen=True)
class Newton:
    """Options of the damped Newton method (frozen: change them with ``dataclasses.replace``).

    Parameters
    ----------
    ftol : float
        Convergence when ``‖R(x)‖∞ <= ftol``.
    xtol : float
        Stagnation when ``‖dx‖∞ <= xtol·(1 + ‖x‖∞)`` while the residual is above ``ftol`` (and the
        step is below half the size of the iterate: tiny-scale solutions are not stagnating).
    max_iter : int
        Cap on Newton steps.
    line_search : bool
        Backtrack (halve the step) until ``‖R‖`` decreases (Armijo on ``‖R‖₂``).
    max_backtracks : int or 'auto'
        Halvings allowed per step; when none decreases the residual the full step is taken
        once more only if ``accept_uphill`` (useful for non-smooth laws), else the solve stops.
        ``'auto'`` (default): :data:`BACKTRACKS` (8) below :data:`DEEP_LINE_SEARCH_UNKNOWNS`
        unknowns, :data:`DEEP_BACKTRACKS` (30) from there, where a residual evaluation costs a
        few percent of a step and semi-smooth laws need steps of 2⁻¹⁰ … 2⁻²⁰ (exact friction at
        1000 harmonics: an uphill full step after 8 halvings undid tens of steps of progress).
    accept_uphill : bool
        Take the undamped step when the line search fails instead of stopping.
    stall : {'auto', True, False}
        The stall test: stop (status ``STALLED``) a run whose best residual has not improved
        for ``max(2·STALL_WINDOW, max_iter // 2)`` steps (it would end at ``max_iter`` anyway
        but for a jump, which semi-smooth runs make after shorter plateaus).  ``'auto'``
        (default): on in the retry ladders of :func:`hbcore.solve` and the sweeps, where a
        stalled start has a next rung to go to; off in a bare :func:`newton` call.  Only plateaus
        count: a slow rate does not (semi-smooth runs crawl and then converge superlinearly).
    linear_solver : {'auto', 'lu', 'krylov', 'lowrank'}
        How ``J dx = r`` is solved for a dense ``J``.  ``'lu'``: a fresh LU every step.
        ``'krylov'``: GMRES preconditioned by the LU of an earlier Jacobian, refactorised only
        when GMRES stalls (:mod:`hbcore._krylov`; the factorisation is kept across solves that
        share a ``workspace``); on a singular ``J`` it stops with SINGULAR only once it
        refactorises.  ``'lowrank'``: when the caller passes ``jac_change`` (the Jacobian's
        change since an earlier iterate as a low-rank product ``U V``), a Woodbury solve on the
        LU of that earlier Jacobian, without calling ``jac`` (a full Jacobian and a fresh LU when
        the change is unknown or its rank exceeds ``n/4``, or the solve fails its residual
        check); without ``jac_change`` as ``'lu'``.  ``'auto'`` (default): ``'lowrank'`` when
        ``jac_change`` is given and there are at least :data:`LOWRANK_MIN_UNKNOWNS` unknowns,
        else ``'krylov'`` from :data:`KRYLOV_MIN_UNKNOWNS` unknowns, where an LU costs more than
        tens of Krylov iterations, else ``'lu'``.  Sparse Jacobians are always solved directly.
    """

    ftol: float = 1e-10
    xtol: float = 1e-14
    max_iter: int = 50
    line_search: bool = True
    max_backtracks: object = "auto"
    accept_uphill: bool = True
    linear_solver: str = "auto"
    stall: object = "auto"

    def __post_init__(self):
        if not (self.stall is True or self.stall is False or (isinstance(self.stall, str) and self.stall == "auto")):
            raise ArgumentError(f"`stall` must be 'auto', True or False, got {self.stall!r}.")
        _validate.one_of("linear_solver", self.linear_solver, {"auto", "lu", "krylov", "lowrank"})
        _validate.finite_float("ftol", self.ftol, minimum=0.0, strict_minimum=True)
        _validate.finite_float("xtol", self.xtol, minimum=0.0)
        _validate.positive_int("max_iter", self.max_iter)
        # flags: a string such as 'no' is truthy and would silently do the opposite
        _validate.flag("line_search", self.line_search)
        _validate.flag("accept_uphill", self.accept_uphill)
        if isinstance(self.max_backtracks, str):
            if self.max_backtracks != "auto":
                raise ArgumentError(f"`max_backtracks` must be an integer >= 0 or 'auto', got {self.max_backtracks!r}.")
        else:
            try:
                _validate.positive_int("max_backtracks", self.max_backtracks, minimum=0)
            except (ArgumentError, ArgumentTypeError) as exc:  # the message names 'auto' too
                raise type(exc)(f"`max_backtracks` must be an integer >= 0 or 'auto', "
                                f"got {self.max_backtracks!r}.") from None

    def backtracks(self, n):
        """Halvings the line search may take per step on ``n`` unknowns (resolves ``'auto'``)."""
        if not isinstance(self.max_backtracks, str):
            return int(self.max_backtracks)
        return DEEP_BACKTRACKS if n >= DEEP_LINE_SEARCH_UNKNOWNS else BACKTRACKS

    def solve(self, fun, x0, *, jac, throw=False, callback=None, jac_change=None, r0=None):
        """Solve ``fun(x) = 0``; see :func:`newton`."""
        return newton(fun, x0, jac=jac, options=self, throw=throw, callback=callback, jac_change=jac_change,
                      r0=r0)


_CONVERGED = NewtonStatus.CONVERGED
_DEFAULT_OPTIONS = Newton()  # (frozen: one instance serves every call without options)
_MESSAGE = {s: s.value for s in NewtonStatus}  # (an enum's .value is a property: a dict read is cheaper)

#: The stall test (``Newton(stall=)``) stops a run without a new best residual in
#: ``max(2·STALL_WINDOW, max_iter // 2)`` steps.
STALL_WINDOW = 10


def _stalled(norms, n_iter, opt):
    """The stall test of :class:`Newton` (``stall``): no new best residual in the last
    ``max(2·STALL_WINDOW, max_iter // 2)`` steps.

    Only a plateau: semi-smooth runs crawl and then converge superlinearly once the stick/slip
    set settles (exact friction at Nh = 50 crawled from 1 to 0.03 in 20 steps at the rate of a
    failing run, then converged at step 30), and plateau before a jump (Nh = 1000: 30 steps at
    2e-5, converged at step 82 with max_iter 300), so a rate cannot tell them from failures."""
    plateau = max(2 * STALL_WINDOW, opt.max_iter // 2)
    return n_iter >= plateau and not min(norms[-plateau:]) < min(norms[:-plateau])


_GETRF, _GETRS = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), dtype=np.float64)
_MAX, _ABS = np.maximum.reduce, np.abs
# BLAS level 1 through f2py: ~1 600 instructions a call where a numpy reduction costs ~8 000
# (callgrind, n = 21); used only where the value cannot move an iterate (see _norm_finite)
_IDAMAX = scipy.linalg.blas.idamax
_FDOT = scipy.linalg.blas.ddot
_F64 = np.dtype(np.float64)


def _max_abs(v):
    """``‖v‖∞`` (NaN if ``v`` holds one): the ufunc reduction, ~3x cheaper than ``np.abs(v).max()`` on HB sizes."""
    return float(_MAX(_ABS(v))) if v.size else 0.0


def _norm_finite(v, v2):
    """``‖v‖∞`` as :func:`_max_abs` gives it, for a float64 ``v`` whose ``v·v`` is ``v2``.

    A finite ``v2`` proves every entry finite; then the entry BLAS ``idamax`` picks is one of
    largest modulus, whose modulus is the maximum exactly (no rounding in a max).  A non-finite
    ``v2`` (a NaN or an infinity in ``v``, or a finite ``v`` whose squares overflow) takes the
    ufunc reduction, which propagates the NaN.
    """
    if v2 <= _FLOAT_MAX and v.ndim == 1 and v.size:  # NaN and inf fail the comparison
        return abs(float(v[_IDAMAX(v)]))
    return _max_abs(v)


_FLOAT_MAX = float(np.finfo(np.float64).max)


def _inf_norm(v):
    """``‖v‖∞`` as :func:`_max_abs` gives it (NaN for a non-finite ``v``), by BLAS for a
    non-empty flat float64 ``v``: ``v·v`` by BLAS ``ddot`` decides finiteness only (its value
    moves no iterate), then :func:`_norm_finite`."""
    if v.ndim == 1 and v.dtype is _F64 and v.size:
        return _norm_finite(v, _FDOT(v, v))
    return _max_abs(v)


def _as_float(r):
    """``np.asarray(r, dtype=float)`` without the call when ``r`` already is a float64 ndarray."""
    return r if type(r) is np.ndarray and r.dtype is _F64 else np.asarray(r, dtype=float)


def _self_dot(r):
    """``r·r`` of a float64 ``r`` (the Armijo test's), as ``float(r.dot(r))`` gives it.

    A contiguous flat ``r``: BLAS ``ddot`` through f2py, the kernel ``ndarray.dot`` calls
    (numpy's 1-D product is ``cblas_ddot``; bit for bit the same on 6 100 random vectors of
    1-10 001 entries, every length's remainder), without numpy's dispatch (~1 300 instead of
    ~3 800 instructions at n = 21) and without its "overflow encountered in dot" warning when
    the squares overflow (r·r is then inf, which the callers read as non-finite).  A strided
    ``r`` (BLAS with a stride sums in another order than on a copy), an empty one (f2py refuses
    it) or another shape: numpy's product, its overflow warning silenced (not the hot path).
    """
    if r.ndim == 1 and r.size and r.flags.c_contiguous:
        return _FDOT(r, r)
    with np.errstate(over="ignore", invalid="ignore"):
        return float(r.dot(r))


def _linear_solve(J, r):
    """``J⁻¹ r``; raises ``LinAlgError`` for an exactly singular ``J``.

    Dense: LAPACK ``getrf``/``getrs`` directly (the small systems of HB, n ~ 100, are dominated by
    wrapper overhead: no finiteness scan, no warning filters; a non-finite ``J`` yields a
    non-finite step, which the caller reports as SINGULAR).
    """
    if type(J) is not np.ndarray and scipy.sparse.issparse(J):  # (issparse costs ~1 µs: ndarray first)
        return scipy.sparse.linalg.spsolve(J.tocsc(), r)
    # (Factoring the column-major view J.T and solving transposed would skip the wrapper's
    # transposing copy, ~25 % of getrf at n = 101, but pivots on Jᵀ round differently; measured:
    # it moved a 2-DOF Jenkins chain's multipliers vs their finite-difference monodromy from
    # 2e-8 to 5e-7 and changed stiff tanh sweeps' iteration counts, so J is factored as given.)
    lu, piv, info = _GETRF(J)
    if info != 0:
        raise np.linalg.LinAlgError("singular Jacobian")
    dx, info = _GETRS(lu, piv, r)
    if info != 0:  # pragma: no cover - only for malformed arguments
        raise np.linalg.LinAlgError(f"getrs failed (info={info})")
    return dx


#: :func:`_linear_solve` for the other solvers (the continuation's bordered systems).
linear_solve = _linear_solve
#: :func:`_self_dot` (``v·v`` by BLAS, numpy's product bit for bit) for the drivers' norms.
self_dot = _self_dot
#: ``a·b`` of two flat, contiguous, non-empty float64 vectors by BLAS ``ddot`` (a float): the
#: product ``a.dot(b)`` computes, bit for bit (as :func:`_self_dot`; 40 000 random pairs of
#: 1-2 001 entries), ~1 900 instead of ~4 000 instructions a call.  A strided vector is copied
#: by f2py first (numpy's strided product may sum in another order): callers pass their own
#: fresh vectors only.
ddot = _FDOT


# --- globalisation / linear-solver choice (issue 11, high Nh): recycled LU, Krylov, Woodbury --
#: From this many unknowns ``Newton(linear_solver='auto')`` solves dense steps by GMRES on a
#: recycled LU: measured on exact friction (docs/benchmarks.md, section 5) no gain at n = 401,
#: 1.5-2x on cold solves at n = 1001 and 2001.
KRYLOV_MIN_UNKNOWNS = 800
#: From this many unknowns ``'auto'`` takes the Woodbury step when the caller gives
#: ``jac_change`` (docs/benchmarks.md, section 5, *Low-rank Newton steps*).
LOWRANK_MIN_UNKNOWNS = 200


def _lowrank_step(jac, jac_change, ws):
    """The ``x, r -> J(x)⁻¹r`` of ``'lowrank'``: Woodbury on ``ws`` while ``jac_change`` knows the change."""

    def step(x, r):
        ref = ws.ref
        if ref is not None:
            n = x.size
            change = jac_change(x, ref, max_rank=max(n // 4 - ws.rank, 0))
            if change is not None:
                dx = ws.solve_updated(change[0], change[1], r, ref=x)
                if dx is not None:
                    return dx
        J = jac(x)
        if scipy.sparse.issparse(J):
            ws.ref = None
            return _linear_solve(J, r)
        ws.factor(J, ref=x)
        return ws.solve_factored(r)

    return step


def _step_solver(opt, n, workspace, jac, jac_change=None):
    """The ``x, r -> J(x)⁻¹r`` of one solve: the recycled LU of ``workspace`` or Woodbury; ``None``
    for a fresh LAPACK LU a step (:func:`_linear_solve`, which :func:`newton` runs inline)."""
    kind = opt.linear_solver
    if kind == "auto":
        if jac_change is not None and n >= LOWRANK_MIN_UNKNOWNS:
            kind = "lowrank"
        else:
            kind = "krylov" if n >= KRYLOV_MIN_UNKNOWNS else "lu"
    if kind == "lowrank" and jac_change is None:
        kind = "lu"
    if kind == "lu":
        return None  # newton's loop solves J(x) dx = r by LAPACK itself (_linear_solve inline)
    ws = workspace if workspace is not None else RecycledLU()
    if kind == "lowrank":
        return _lowrank_step(jac, jac_change, ws)

    def solve(x, r):
        J = jac(x)
        return _linear_solve(J, r) if scipy.sparse.issparse(J) else ws.solve(J, r)

    return solve
# --- end of the linear-solver choice --------------------------------------------------------


# --- globalisation (issue 11, high Nh): how deep the Armijo line search may halve ------------
#: Halvings of ``Newton(max_backtracks='auto')`` below :data:`DEEP_LINE_SEARCH_UNKNOWNS` unknowns.
BACKTRACKS = 8
#: ... and from there.  Measured on exact friction at Nh = 1000 (2001 unknowns, docs/benchmarks.md
#: section 5): the creeping phase of the semi-smooth Newton accepts steps of 2⁻¹⁰ … 2⁻¹⁹; with 8
#: halvings every such step failed into an uphill full step (residual ×10-15, tens of steps
#: lost): 49 -> 34 and 143 -> 64 Newton steps on two warm points.  At Nh = 200 and 500 the
#: search never needs more than 8 halvings there (identical iterates).
DEEP_BACKTRACKS = 30
#: From this many unknowns a residual evaluation (FFTs and a sparse linear part) costs a few
#: percent of a Newton step (a dense O(n²) assembly and an O(n³) factorisation or Krylov solve).
DEEP_LINE_SEARCH_UNKNOWNS = 800
# --- end of the line-search depth -------------------------------------------------------------


def _backtrack(fun, x, dx, r2, x_new, r_new, r2_new, max_backtracks):
    """Armijo halving of the step ``dx`` from ``x`` once the full step has failed the test:
    ``(accepted, step, x, r, r·r, n_fev)``.

    ``r2`` is ``r·r`` at ``x``; ``x_new``, ``r_new``, ``r2_new`` the full step, its residual and
    ``r_new·r_new`` (already evaluated and tested by the caller).  When no step is accepted the
    full step is returned with ``step = 1``, for the caller to take or refuse (``accept_uphill``).
    """
    step = 1.0
    k = 0
    while k < max_backtracks:
        step *= 0.5
        x_try = x - step * dx
        r_try = _as_float(fun(x_try))
        k += 1
        r2_try = _self_dot(r_try)
        if r2_try <= (1 - 1e-4 * step) * r2:
            return True, step, x_try, r_try, r2_try, k
    return False, 1.0, x_new, r_new, r2_new, k


# Stagnation (the test at the end of newton's step): a step below ``xtol·(1 + ‖x‖∞)`` that also
# left the iterate essentially in place; a solution at a tiny scale (|x| ~ 1e-45 at Ω ~ 1e22)
# moves by steps far below xtol yet of the size of the iterate itself, and is not stagnating.
# |fl(x_i − step·dx_i)| <= (|x_i| + sn)(1 + 2⁻⁵³) (step a power of 2): the bound newton carries
# stays >= ‖x‖∞, and fl(xtol·(1 + ·)) is monotone, so a step failing the test on the bound fails
# it on ‖x‖∞; only a step passing it pays the two exact norms.  At x0 the bound is ‖x‖₂ (one BLAS
# call where ‖x‖∞ takes two): its last-bit rounding below ‖x‖∞ is covered by the (1 + 1e-12) growth
# at the first step, and NaN and inf propagate as in ‖x‖∞.


def _prepare(fun, x0, jac, opt, workspace, jac_change, r0):
    """:func:`newton`'s set-up: ``(x, r, n_fev, linear_step, max_backtracks, plateau)``.

    ``x`` a private float64 copy of ``x0``; ``r = fun(x)`` (or ``r0``, checked) as float64;
    ``linear_step`` ``None`` for a fresh LU a step (newton's loop runs it inline: the choice of
    :func:`_step_solver` for small dense problems, without its call), else the solver of
    :func:`_step_solver`; the line search's halvings (:meth:`Newton.backtracks`); the stall test's
    plateau (``inf``: no stall test, :func:`_stalled`).
    """
    # a private copy of the start: a float64 array's own copy is np.array(x0, dtype=float, copy=True)
    x = x0.copy(order="K") if type(x0) is np.ndarray and x0.dtype is _F64 else np.array(x0, dtype=float, copy=True)
    n = x.size
    kind = opt.linear_solver
    linear_step = (None if kind == "lu" or (kind == "auto" and jac_change is None and n < KRYLOV_MIN_UNKNOWNS)
                   else _step_solver(opt, n, workspace, jac, jac_change))
    max_backtracks = opt.backtracks(n)
    r = fun(x) if r0 is None else r0
    if type(r) is not np.ndarray or r.dtype is not _F64:
        r = np.asarray(r, dtype=float)
    if r0 is not None and r.shape != x.shape:
        raise ArgumentError(f"`r0` must be fun(x0), of the shape of `x0` {x.shape}, got shape {r.shape}.")
    plateau = max(2 * STALL_WINDOW, opt.max_iter // 2) if opt.stall is True else math.inf
    return x, r, 1 if r0 is None else 0, linear_step, max_backtracks, plateau


def newton(fun, x0, *, jac, options=None, throw=False, callback=None, workspace=None, jac_change=None,
           r0=None):
    """Solve ``fun(x) = 0`` by damped Newton iteration.

    Parameters
    ----------
    fun : callable ``fun(x) -> ndarray, shape (n,)``
    x0 : array_like, shape (n,)
    jac : callable ``jac(x) -> ndarray or sparse matrix, shape (n, n)``
        Called after ``fun`` at the same ``x``, so an implementation may cache shared work.
    options : Newton, optional
    throw : bool
        Raise :class:`~hbcore.ConvergenceError` instead of returning an unconverged result.
    callback : callable ``callback(k, x, residual_norm)``, optional
    workspace : RecycledLU, optional
        Factorisation shared by consecutive solves (e.g. the points of a sweep) when
        ``options.linear_solver`` chooses the Krylov or the low-rank solve; default a fresh one
        per call.  Share one only between solves of the same ``fun``/``jac``/``jac_change``
        family: the low-rank solve updates the factorisation it holds by the changes
        ``jac_change`` reports (a sweep keeps one per level).
    jac_change : callable ``jac_change(x, x_ref, *, max_rank) -> (U, V) or None``, optional
        ``J(x) − J(x_ref) = U @ V`` (``U`` (n, r), ``V`` (r, n), ``r <= max_rank``), where
        ``x_ref`` is the last iterate passed to ``jac`` or ``jac_change``; None when unknown.
        Called after ``fun`` at the same ``x``, instead of ``jac``, by the ``'lowrank'`` solve.
    r0 : array_like, shape (n,), optional
        ``fun(x0)``, when the caller has evaluated it already (e.g. to choose among several
        starts): the iterates are the same, ``fun`` is not called at ``x0`` and ``n_fev`` does
        not count that evaluation.  ``jac`` (or ``jac_change``) is then called at ``x0`` first.

    Returns
    -------
    NewtonResult
    """
    opt = options if options is not None else _DEFAULT_OPTIONS
    x, r, n_fev, linear_step, max_backtracks, plateau = _prepare(fun, x0, jac, opt, workspace, jac_change, r0)
    n_jev = 0
    ftol, xtol, max_iter, line_search = opt.ftol, opt.xtol, opt.max_iter, opt.line_search
    # r·r of the current iterate (the Armijo test's) computed first: its finiteness gives ‖r‖∞ by
    # one BLAS call (_norm_finite, here and below inline: a finite r·r proves r finite, and the
    # entry idamax picks has the largest modulus)
    r2 = _self_dot(r) if line_search else None
    rn = abs(r.item(_IDAMAX(r))) if line_search and r2 <= _FLOAT_MAX and r.ndim == 1 and r.size else _max_abs(r)
    # An upper bound of ‖x‖∞ (at x0 ‖x‖₂ by one BLAS call: the comment above _prepare)
    x_bound = math.sqrt(_FDOT(x, x)) if x.ndim == 1 and x.size else _max_abs(x)
    norms = [rn]
    steps = []
    n_iter = 0
    while True:
        if rn <= ftol:  # (a NaN fails it and is reported below)
            status = _CONVERGED
            break
        if not math.isfinite(rn):
            status = NewtonStatus.NONFINITE
            break
        if n_iter >= max_iter:
            status = NewtonStatus.MAX_ITER
            break
        n_jev += 1  # the Jacobian at x, assembled or as a low-rank change of an earlier one
        try:
            if linear_step is None:  # _linear_solve(jac(x), r) without its frame
                J = jac(x)
                if type(J) is not np.ndarray:
                    dx = _linear_solve(J, r)
                else:
                    lu, piv, info = _GETRF(J)
                    if info != 0:
                        status = NewtonStatus.SINGULAR
                        break
                    dx, info = _GETRS(lu, piv, r)
                    if info != 0:  # pragma: no cover - only for malformed arguments
                        raise np.linalg.LinAlgError(f"getrs failed (info={info})")
            else:
                dx = linear_step(x, r)
        except (np.linalg.LinAlgError, ValueError, RuntimeError):
            status = NewtonStatus.SINGULAR
            break
        # ‖dx‖∞ (_inf_norm inline): NaN for a non-finite step, so one pass checks finiteness too
        if dx.ndim == 1 and dx.dtype is _F64 and dx.size and _FDOT(dx, dx) <= _FLOAT_MAX:
            dx_norm = abs(dx.item(_IDAMAX(dx)))
        else:
            dx_norm = _max_abs(dx)
            if not math.isfinite(dx_norm):
                status = NewtonStatus.SINGULAR
                break
        n_iter += 1
        step = 1.0
        # x − dx (and x − step·dx below) is bit for bit x + (−dx): no negated copy of dx
        x_new = x - dx
        r_new = fun(x_new)
        if type(r_new) is not np.ndarray or r_new.dtype is not _F64:
            r_new = np.asarray(r_new, dtype=float)
        n_fev += 1
        if line_search:
            r2_new = _self_dot(r_new)
            # a non-finite residual fails the comparison (NaN) or exceeds any bound (inf)
            if r2_new <= (1 - 1e-4) * r2:  # the full step's Armijo test (the usual case) here
                r2 = r2_new
            else:
                accepted, step, x_new, r_new, r2, k = _backtrack(fun, x, dx, r2, x_new, r_new, r2_new,
                                                                 max_backtracks)
                n_fev += k
                # Non-smooth laws: an uphill full step often leaves a kink region the halving
                # cannot see past; take it (already evaluated) and go on, if accept_uphill.
                if not accepted and not opt.accept_uphill:
                    status = NewtonStatus.LINE_SEARCH
                    break
        x_prev, x, r = x, x_new, r_new
        # with the line search r2 is r·r of the accepted iterate (full step, halving or uphill)
        rn = abs(r.item(_IDAMAX(r))) if line_search and r2 <= _FLOAT_MAX and r.ndim == 1 and r.size else _max_abs(r)
        sn = step * dx_norm
        steps.append(sn)
        norms.append(rn)
        if callback is not None:
            callback(n_iter, x, rn)
        if n_iter >= plateau and rn > ftol and _stalled(norms, n_iter, opt):
            status = NewtonStatus.STALLED
            break
        # stagnation (the comment above _prepare): the bound first, the exact norms when it passes
        x_bound = (x_bound + sn) * (1.0 + 1e-12) + 1e-300
        if sn <= xtol * (1.0 + x_bound) and rn > ftol:
            xn = x_bound = _max_abs(x)
            if sn <= xtol * (1.0 + xn) and sn <= 0.5 * max(xn, _max_abs(x_prev)):
                status = NewtonStatus.STAGNATED
                break
    # (positional: a keyword call of a class builds a dict of its arguments first)
    result = NewtonResult(x, status is _CONVERGED, status, _MESSAGE[status], n_iter, n_fev, n_jev, np.asarray(norms),
                          np.asarray(steps))
    if logger.isEnabledFor(logging.DEBUG):  # (status.name, an enum property, only when it is logged)
        logger.debug("newton: %s after %d steps, |R| = %.3e", status.name, n_iter, rn)
    if throw and not result.success:
        raise ConvergenceError(f"Newton did not converge: {result.message} (|R| = {rn:.3e})", result)
    return result
