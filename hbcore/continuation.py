"""Stage 7 of the data flow: generic pseudo-arclength continuation of ``R(x, λ) = 0``.

Input: a *problem* (residual, Jacobian and parameter derivative) and a start point; output: a
:class:`Branch` (struct-of-arrays, plus special points such as folds).  The module knows nothing
about harmonic balance; it imports only :mod:`hbcore.newton`, :mod:`hbcore._validate` and
:mod:`hbcore.errors`.

Problem protocol
----------------
Any object with three methods (duck-typed; plain functions can be wrapped in
:class:`ContinuationProblem`)::

    residual(x, lam) -> ndarray, shape (n,)          R(x, λ)
    jacobian(x, lam) -> ndarray or sparse, (n, n)    ∂R/∂x
    dlam(x, lam)     -> ndarray, shape (n,)          ∂R/∂λ

``x`` is a float ndarray of shape ``(n,)`` and ``lam`` a float.  The continuation calls
``jacobian`` (then ``dlam``) right after ``residual`` at the same point whenever it needs both,
so an implementation may cache the work shared by the three.  A sparse ``jacobian`` is accepted
(the bordered systems are then assembled with :func:`scipy.sparse.bmat`).

The maths in one place
----------------------
Write ``z = (x, λ)`` with ``n + 1`` components and use the scaled inner product

    ⟨a, b⟩_W = Σᵢ aᵢ bᵢ / sᵢ² + θ² a_λ b_λ,     ‖a‖_W = √⟨a, a⟩_W,

where ``s = x_scale`` (per component) and ``θ = theta`` are options of :class:`PseudoArclength`.
Scaling makes the arclength measure comparable between variables of very different size (a
λ that moves by 1e-3 while ``x`` moves by 1 needs ``θ ≈ 1e3``).

*Tangent.*  The tangent ``t`` of the curve at ``z`` spans the null space of ``[J, R_λ]``.  It is
the solution of the bordered system

    [ J          R_λ ] τ = [ 0 ]
    [ (W t_prev)ᵀ    ]     [ 1 ],          t = τ / ‖τ‖_W,

with ``t_prev`` the previous tangent (at the start: the λ unit vector times ``direction``).  The
last row fixes ``⟨t_prev, τ⟩_W = 1 > 0``, so the orientation is inherited automatically: no sign
flips at folds, and ``⟨t_prev, t⟩_W = 1/‖τ‖_W`` is the cosine of the turning angle.  The bordered
matrix stays regular at simple folds (where ``J`` alone is singular).

*Predictor–corrector.*  From the accepted point ``z_k`` with tangent ``t_k`` the predictor is
``z_pred = z_k + ds·t_k``; the corrector solves the extended system

    R(x, λ) = 0,      ⟨t_k, z − z_pred⟩_W = 0

(the hyperplane through the prediction, orthogonal to the tangent; equivalently
``⟨t_k, z − z_k⟩_W = ds``) with the generic :func:`hbcore.newton.newton`: the arclength equation
is composed onto the residual, Newton itself is not modified.

*Step control.*  A corrected point is accepted when Newton converged, the turning angle is at most
``max_angle`` and the correction ``‖z − z_pred‖_W`` is at most ``ds`` (guards against jumping to
another branch).  After acceptance ``ds ← clip(ds · clip(target_iterations / max(n_iter, 1),
shrink, grow), ds_min, ds_max)``: fewer Newton iterations than the target lengthen the step,
more shorten it.  A rejected step is retried with ``ds ← shrink · ds`` (halving by default), at
most ``max_halvings`` times and never below ``ds_min``; then the continuation stops with status
``'failed'`` (never a silent success).

*Special points.*  A test function ``g`` is evaluated at every accepted point; a sign change
between consecutive points brackets a zero.  Folds use ``g = t_λ`` (the λ-component of the
tangent: it vanishes where the curve turns back in λ).  The zero is located by Brent's method
(:func:`scipy.optimize.brentq`) on the arclength parameter ``σ`` of the step: each evaluation
corrects the point on the hyperplane ``⟨t_k, z − z_k⟩_W = σ`` (the same extended Newton system),
computes its tangent and evaluates ``g``.  This needs no second derivatives of ``R`` and works
the same for user test functions; at a fold λ is quadratic in ``σ``, so the located λ is
accurate to roughly the corrector tolerance.  The same routine inserts exact points where the
branch crosses requested λ values (``lam_grid``) and where it leaves ``lam_bounds``.
"""

import enum
import logging
import math
import types
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse
import scipy.sparse.linalg

from . import _validate
from .errors import ConvergenceError
from .newton import Newton, newton

__all__ = [
    "Branch",
    "Continuation",
    "ContinuationProblem",
    "ContinuationStatus",
    "PseudoArclength",
    "SpecialPoint",
    "continuation",
    "sweep_or_continue",
]

logger = logging.getLogger(__name__)

_PROTOCOL = ("residual", "jacobian", "dlam")


class ContinuationStatus(str, enum.Enum):
    """State of a continuation; compares equal to its string value (``status == 'failed'``)."""

    RUNNING = "running"
    FINISHED = "finished"
    FAILED = "failed"

    def __str__(self):
        return self.value


# ----------------------------------------------------------------------------------------------
# problem adapter and options
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContinuationProblem:
    """Adapter that turns three plain callables into a continuation problem.

    Parameters
    ----------
    residual : callable ``residual(x, lam) -> ndarray, shape (n,)``
    jacobian : callable ``jacobian(x, lam) -> ndarray or sparse matrix, shape (n, n)``
        ``∂R/∂x``.
    dlam : callable ``dlam(x, lam) -> ndarray, shape (n,)``
        ``∂R/∂λ``.
    """

    residual: object
    jacobian: object
    dlam: object

    def __post_init__(self):
        for name in _PROTOCOL:
            if not callable(getattr(self, name)):
                raise TypeError(f"`{name}` must be callable, got {getattr(self, name)!r}.")


@dataclass(frozen=True)
class PseudoArclength:
    """Options of pseudo-arclength continuation (frozen: use ``dataclasses.replace``).

    Parameters
    ----------
    ds : float
        Initial step length (in the scaled norm ``‖·‖_W``, see the module docstring).
    ds_min, ds_max : float
        Bounds of the step length; ``0 < ds_min <= ds <= ds_max``.
    grow : float
        Largest factor by which an accepted step may lengthen the next one (``>= 1``).
    shrink : float
        Smallest adaptation factor after an accepted step, and the factor applied after a
        rejected step (``0 < shrink < 1``; 0.5 halves the step).
    target_iterations : int
        Newton iterations aimed at per corrector solve: the next step is scaled by
        ``target_iterations / n_iter`` clipped to ``[shrink, grow]``.
    max_halvings : int
        Rejected attempts (each followed by ``ds ← shrink·ds``) allowed in one step before the
        continuation fails.
    theta : float
        Weight of λ in the arclength norm (``> 0``).
    x_scale : float or array_like, shape (n,)
        Typical size of each component of ``x``; the norm divides ``x`` by it (``> 0``).
    max_angle : float
        Largest turning angle (radians, in ``(0, π/2]``) between consecutive tangents; a step
        that turns more is rejected and retried shorter.
    newton : Newton
        Options of the corrector (and of the start-point correction and of the location of
        special points).
    """

    ds: float = 0.05
    ds_min: float = 1e-8
    ds_max: float = 0.5
    grow: float = 2.0
    shrink: float = 0.5
    target_iterations: int = 3
    max_halvings: int = 20
    theta: float = 1.0
    x_scale: object = 1.0
    max_angle: float = 0.5
    newton: Newton = Newton(max_iter=10)

    def __post_init__(self):
        ds_min = _validate.finite_float("ds_min", self.ds_min, minimum=0.0, strict_minimum=True)
        ds = _validate.finite_float("ds", self.ds, minimum=0.0, strict_minimum=True)
        ds_max = _validate.finite_float("ds_max", self.ds_max, minimum=0.0, strict_minimum=True)
        if not ds_min <= ds <= ds_max:
            raise ValueError(
                "`ds_min` <= `ds` <= `ds_max` is required, got "
                f"ds_min={ds_min!r}, ds={ds!r}, ds_max={ds_max!r}."
            )
        _validate.finite_float("grow", self.grow, minimum=1.0)
        shrink = _validate.finite_float("shrink", self.shrink, minimum=0.0, strict_minimum=True)
        if shrink >= 1.0:
            raise ValueError(f"`shrink` must be < 1, got {shrink!r}.")
        _validate.positive_int("target_iterations", self.target_iterations)
        _validate.positive_int("max_halvings", self.max_halvings, minimum=0)
        _validate.finite_float("theta", self.theta, minimum=0.0, strict_minimum=True)
        _validate.finite_float(
            "max_angle", self.max_angle, minimum=0.0, maximum=math.pi / 2, strict_minimum=True
        )
        if not isinstance(self.newton, Newton):
            raise TypeError(f"`newton` must be a hbcore.Newton options object, got {self.newton!r}.")
        scale = _validate.finite_array("x_scale", self.x_scale)
        if scale.ndim > 1 or scale.size == 0 or np.any(scale <= 0):
            raise ValueError(
                f"`x_scale` must be a positive number or a 1-D array of positive numbers, got {self.x_scale!r}."
            )
        # Store a hashable, immutable value (tuples compare cleanly in the dataclass __eq__).
        object.__setattr__(self, "x_scale", float(scale) if scale.ndim == 0 else tuple(map(float, scale)))

    def weights(self, n):
        """Diagonal of the metric ``W``: ``(1/x_scale², θ²)``, shape ``(n + 1,)``."""
        scale = np.asarray(self.x_scale, dtype=float)
        if scale.ndim == 0:
            scale = np.full(n, float(scale))
        if scale.shape != (n,):
            raise ValueError(
                f"`x_scale` has {scale.size} entries but the problem has n = {n} unknowns."
            )
        return np.append(1.0 / scale**2, self.theta**2)


# ----------------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SpecialPoint:
    """A located zero of a test function on a branch.

    Attributes
    ----------
    kind : str
        ``'fold'`` or the name of a user test function.
    index : int
        Index of the branch point just before the special point; the special point lies between
        points ``index`` and ``index + 1`` (also ``data['bracket']``).
    lam : float
    x : ndarray, shape (n,)
    data : mapping
        ``bracket`` (the two indices), ``located`` (False when the location solve failed: then
        ``x`` and ``lam`` are a linear interpolation, not a solution), ``tangent`` (shape
        ``(n + 1,)``), ``value`` (the test function at the located point), ``values`` (the
        test function at the two bracketing points).
    """

    kind: str
    index: int
    lam: float
    x: np.ndarray
    data: object = field(default_factory=dict)

    @property
    def located(self):
        return bool(self.data.get("located", False))

    def __repr__(self):
        return (
            f"SpecialPoint(kind={self.kind!r}, index={self.index}, lam={self.lam:.12g}, "
            f"located={self.located})"
        )


@dataclass(frozen=True, eq=False)
class Branch:
    """A computed solution branch as a struct of arrays (``m`` points, ``n`` unknowns).

    Attributes
    ----------
    lam : ndarray, shape (m,)
    x : ndarray, shape (m, n)
    tangent : ndarray, shape (m, n + 1)
        Unit tangents (in the scaled norm) oriented along the branch.
    norm : ndarray, shape (m,)
        ``‖x‖₂`` per point.
    newton_iterations : ndarray of int, shape (m,)
        Newton iterations that produced each point.
    ds : ndarray, shape (m,)
        Arclength-parameter distance ``⟨t, z_k − z_{k−1}⟩_W`` to the previous point (0 for
        the first); for regular steps this is the step length used.
    on_grid : ndarray of bool, shape (m,)
        Points that lie exactly on a requested λ value (``lam_grid`` or the ``lams`` of
        :func:`sweep_or_continue`).
    step_kind : ndarray of str, shape (m,)
        How each point was obtained: ``'start'``, ``'arclength'`` (predictor–corrector step),
        ``'natural'`` (fixed-λ sweep step) or ``'located'`` (inserted at a grid value or bound).
    special_points : tuple of SpecialPoint
        Ordered along the branch.
    status : ContinuationStatus
    message : str
    n_steps, n_failed_steps : int
        Accepted steps and rejected attempts.
    n_fev, n_jev : int
        Calls of ``problem.residual`` and ``problem.jacobian``.
    record : mapping of str to ndarray, shape (m, ...)
        Per-point values returned by the ``record(x, lam)`` callable.
    test_values : mapping of str to ndarray, shape (m,)
        User test functions evaluated at every point.
    """

    lam: np.ndarray
    x: np.ndarray
    tangent: np.ndarray
    norm: np.ndarray
    newton_iterations: np.ndarray
    ds: np.ndarray
    on_grid: np.ndarray
    step_kind: np.ndarray
    special_points: tuple
    status: ContinuationStatus
    message: str
    n_steps: int = 0
    n_failed_steps: int = 0
    n_fev: int = 0
    n_jev: int = 0
    record: object = field(default_factory=lambda: types.MappingProxyType({}))
    test_values: object = field(default_factory=lambda: types.MappingProxyType({}))

    @property
    def success(self):
        """``True`` only when the continuation finished normally (not ``'failed'``)."""
        return self.status == ContinuationStatus.FINISHED

    @property
    def folds(self):
        """The special points of kind ``'fold'``."""
        return tuple(p for p in self.special_points if p.kind == "fold")

    @property
    def n_points(self):
        return int(self.lam.shape[0])

    def __len__(self):
        return self.n_points

    def plot(self, ax=None, *, measure="norm", **options):
        """Plot ``measure`` (``'norm'``, a ``record`` key or ``f(branch)``) against λ, special points marked."""
        from .plot import plot_response

        return plot_response(self, ax, measure=measure, **options)

    @property
    def arclength(self):
        """Cumulative Euclidean chord length of ``(x, λ)`` along the branch, shape ``(m,)``."""
        z = np.column_stack([self.x, self.lam])
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(z, axis=0), axis=1))])

    def __repr__(self):
        m = self.n_points
        n = self.x.shape[1] if self.x.ndim == 2 else 0
        span = f"[{self.lam.min():.6g}, {self.lam.max():.6g}]" if m else "[]"
        kinds = {}
        for p in self.special_points:
            kinds.setdefault(p.kind, []).append(f"{p.lam:.6g}")
        sp = "; ".join(f"{k} ×{len(v)} at λ = {', '.join(v)}" for k, v in kinds.items()) or "none"
        return (
            f"Branch(n_points={m}, n={n}, lam in {span}, status={self.status.value!r}, "
            f"success={self.success})\n"
            f"  special points: {sp}\n"
            f"  work: {self.n_steps} steps ({self.n_failed_steps} rejected), "
            f"{self.n_fev} residual / {self.n_jev} Jacobian evaluations\n"
            f"  {self.message}"
        )


# ----------------------------------------------------------------------------------------------
# linear algebra helpers
# ----------------------------------------------------------------------------------------------


def _bordered(J, column, row):
    """``[[J, column], [row]]`` as a dense array or (if ``J`` is sparse) a CSC matrix."""
    if scipy.sparse.issparse(J):
        col = scipy.sparse.csc_matrix(column.reshape(-1, 1))
        last = scipy.sparse.csc_matrix(row.reshape(1, -1))
        return scipy.sparse.vstack([scipy.sparse.hstack([J, col]), last], format="csc")
    J = np.asarray(J, dtype=float)
    return np.vstack([np.column_stack([J, column]), row])


def _solve(A, b):
    if scipy.sparse.issparse(A):
        return scipy.sparse.linalg.spsolve(A.tocsc(), b)
    with warnings.catch_warnings():
        # near-singular bordered systems are handled by the caller (SVD fall-back, guards)
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        return scipy.linalg.solve(A, b, check_finite=False)


class _LocateError(Exception):
    """A correction inside the location of a special point failed."""


@dataclass
class _Point:
    z: np.ndarray
    t: np.ndarray
    values: dict
    n_iter: int

    @property
    def lam(self):
        return float(self.z[-1])


# ----------------------------------------------------------------------------------------------
# the stepper
# ----------------------------------------------------------------------------------------------


class Continuation:
    """Pseudo-arclength continuation that advances one predictor–corrector step per ``step()``.

    Parameters
    ----------
    problem : object
        Provides ``residual(x, lam)``, ``jacobian(x, lam)`` and ``dlam(x, lam)`` (module
        docstring), e.g. a :class:`ContinuationProblem`.
    x0 : array_like, shape (n,)
        Start guess; corrected at fixed ``lam0`` by Newton unless ``correct_start=False``.
    lam0 : float
    options : PseudoArclength, optional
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
        Options of the fixed-λ start correction (default: ``options.newton``).

    Attributes
    ----------
    status : ContinuationStatus
        ``'running'``, ``'finished'`` or ``'failed'``.
    message : str
    x, lam, tangent, ds
        Current point, its tangent and the next step length.
    """

    def __init__(
        self,
        problem,
        x0,
        lam0,
        *,
        options=None,
        direction=+1,
        lam_bounds=(-np.inf, np.inf),
        max_points=500,
        callback=None,
        test_functions=None,
        record=None,
        lam_grid=None,
        tangent=None,
        correct_start=True,
        start_newton=None,
    ):
        _check_problem(problem)
        self._problem = problem
        self._start_newton = self._options_newton(start_newton)
        self._options = options if options is not None else PseudoArclength()
        if not isinstance(self._options, PseudoArclength):
            raise TypeError(f"`options` must be a PseudoArclength, got {self._options!r}.")
        x0 = _validate.finite_array("x0", x0, ndim=1)
        lam0 = _validate.finite_float("lam0", lam0)
        self._n = n = x0.shape[0]
        self._w = self._options.weights(n)
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ValueError(f"`direction` must be +1 or -1, got {direction!r}.")
        self._direction = int(direction)
        lo, hi = _lam_bounds(lam_bounds)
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
        self._arrays = {k: [] for k in ("z", "t", "n_iter", "ds", "on_grid", "kind")}
        self._values = {name: [] for name in self._tests}
        self._records = []
        self._special = []
        self._current = None
        if self._start_newton is None:
            self._start_newton = self._options.newton

        n_iter = 0
        if correct_start:
            res = newton(
                lambda x: self._R(x, lam0),
                x0,
                jac=lambda x: self._J(x, lam0),
                options=self._start_newton,
            )
            if not res.success:
                self._fail(f"Newton failed to correct the start point at fixed λ = {lam0:.6g}: {res.message}")
                return
            x0, n_iter = res.x, res.n_iter
        z0 = np.append(x0, lam0)
        if tangent is None:
            t_ref = np.zeros(n + 1)
            t_ref[n] = self._direction
        else:
            t_ref = _validate.finite_array("tangent", tangent, shape=(n + 1,))
        try:
            point = self._evaluate(z0, t_ref, n_iter)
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
        r = np.asarray(self._problem.residual(x, lam), dtype=float)
        if r.shape != (self._n,):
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

    # -- geometry -----------------------------------------------------------------------------

    def _inner(self, a, b):
        return float(np.dot(self._w * a, b))

    def _tangent(self, J, r_lam, t_ref):
        """Unit tangent from the bordered system, oriented so that ``⟨t_ref, t⟩_W > 0``."""
        n = self._n
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        tau = None
        try:
            tau = _solve(_bordered(J, r_lam, self._w * t_ref), rhs)
        except (np.linalg.LinAlgError, ValueError, RuntimeError):
            tau = None
        if tau is None or not np.all(np.isfinite(tau)) or not np.any(tau):
            # Border orthogonal to the tangent (or a singular point): fall back to the null
            # vector of [J, R_λ] and orient it by t_ref, else by the largest component.
            Jd = J.toarray() if scipy.sparse.issparse(J) else J
            tau = scipy.linalg.svd(np.column_stack([Jd, r_lam]))[2][-1]
            sign = self._inner(t_ref, tau)
            if abs(sign) < 1e-12 * math.sqrt(self._inner(tau, tau)):
                sign = tau[np.argmax(np.abs(tau))] * self._direction
            tau = tau if sign > 0 else -tau
        norm = math.sqrt(self._inner(tau, tau))
        if not np.isfinite(norm) or norm == 0.0:
            raise np.linalg.LinAlgError("the bordered tangent system is singular")
        return tau / norm

    def _evaluate(self, z, t_ref, n_iter):
        x, lam = z[: self._n], float(z[self._n])
        J = self._J(x, lam)
        t = self._tangent(J, self._dlam(x, lam), t_ref)
        values = {"fold": float(t[self._n])}
        for name, f in self._tests.items():
            values[name] = float(f(x, lam, t, J))
        return _Point(np.array(z, dtype=float), t, values, n_iter)

    def _correct(self, z_base, t_base, sigma, guess):
        """Newton on ``[R(x, λ); ⟨t_base, z − z_base⟩_W − σ] = 0`` (the composed constraint)."""
        n = self._n
        row = self._w * t_base

        def fun(z):
            return np.append(self._R(z[:n], z[n]), np.dot(row, z - z_base) - sigma)

        def jac(z):
            J = self._J(z[:n], z[n])
            return _bordered(J, self._dlam(z[:n], z[n]), row)

        return newton(fun, guess, jac=jac, options=self._options.newton)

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
        if self.status == ContinuationStatus.RUNNING:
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
        a["ds"].append(ds)
        a["on_grid"].append(on_grid)
        a["kind"].append(kind)
        for name in self._tests:
            self._values[name].append(point.values[name])
        x, lam = point.z[: self._n], point.lam
        if self._record is not None:
            self._records.append(dict(self._record(x.copy(), lam)))
        if self._callback is not None and self._callback(len(a["z"]) - 1, x.copy(), lam) is True:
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
        if self.status != ContinuationStatus.RUNNING:
            raise RuntimeError(f"Attempt to step a continuation whose status is {self.status.value!r}.")
        opt = self._options
        a = self._current
        ds = self._ds
        reason = ""
        cos_max = math.cos(opt.max_angle)
        for attempt in range(opt.max_halvings + 1):
            z_pred = a.z + ds * a.t
            res = self._correct(a.z, a.t, ds, z_pred)
            if res.success:
                try:
                    b = self._evaluate(res.x, a.t, res.n_iter)
                except np.linalg.LinAlgError as exc:
                    reason = f"no tangent at the corrected point ({exc})"
                else:
                    cos = self._inner(a.t, b.t)
                    dist = math.sqrt(self._inner(res.x - z_pred, res.x - z_pred))
                    if cos < cos_max:
                        reason = f"turning angle {math.degrees(math.acos(min(cos, 1.0))):.1f}° > `max_angle`"
                    elif dist > ds:
                        reason = f"correction {dist:.3g} larger than the step {ds:.3g}"
                    else:
                        break
            else:
                reason = res.message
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
        logger.debug("step %d: λ = %.8g, ds = %.3g, %d Newton iterations", self.n_steps, b.lam, ds, res.n_iter)
        base = self.n_points - 1
        self._accept(b, "arclength", ds)
        if self.status == ContinuationStatus.RUNNING and self._closes_loop(base):
            self.finish("The branch closed on itself (it returned to the start point).")
        return self.status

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
        if self.status != ContinuationStatus.RUNNING:
            raise RuntimeError(f"Attempt to step a continuation whose status is {self.status.value!r}.")
        if predictor is None:
            predictor = self.predict(lam_target)
        a = self._current
        n = self._n
        res = newton(
            lambda x: self._R(x, lam_target),
            predictor,
            jac=lambda x: self._J(x, lam_target),
            options=self._start_newton,
        )
        ok, reason = False, res.message
        if res.success:
            z_b = np.append(res.x, lam_target)
            z_pred = np.append(predictor, lam_target)
            try:
                b = self._evaluate(z_b, a.t, res.n_iter)
            except np.linalg.LinAlgError as exc:
                reason = str(exc)
            else:
                sigma = self._inner(a.t, z_b - a.z)
                step = math.sqrt(self._inner(z_pred - a.z, z_pred - a.z))
                dist = math.sqrt(self._inner(z_b - z_pred, z_b - z_pred))
                if self._inner(a.t, b.t) < math.cos(self._options.max_angle):
                    reason = "turning angle > `max_angle`"
                elif b.t[n] * a.t[n] <= 0 or sigma <= 0:
                    reason = "the tangent turned back in λ"
                elif dist > step:
                    reason = f"correction {dist:.3g} larger than the step {step:.3g}"
                else:
                    ok = True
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
        frac = self._inner(z0 - za, u) / uu
        if not 0.0 <= frac <= 1.0:
            return False
        gap = z0 - (za + frac * u)
        return math.sqrt(self._inner(gap, gap)) <= 0.25 * math.sqrt(uu) and self._inner(self._start.t, self._current.t) > 0

    # -- events between two accepted points ---------------------------------------------------

    def _accept(self, b, kind, sigma_b):
        """Append the step ``current → b``: locate special points, grid crossings and bounds."""
        a = self._current
        n = self._n
        cache = {0.0: a, sigma_b: b}
        za, zb = a.z, b.z

        def at(sigma):
            if sigma in cache:
                return cache[sigma]
            guess = za + (sigma / sigma_b) * (zb - za)
            res = self._correct(za, a.t, sigma, guess)
            if not res.success:
                raise _LocateError(res.message)
            p = self._evaluate(res.x, a.t, res.n_iter)
            cache[sigma] = p
            return p

        def root(fun, s0, s1):
            xtol = max(1e-13 * abs(s1 - s0), 1e-300)
            return scipy.optimize.brentq(lambda s: fun(at(s)), s0, s1, xtol=xtol, maxiter=200)

        # 1. sign changes of the test functions (folds first).
        events = []
        for name in ["fold", *self._tests]:
            ga, gb = a.values[name], b.values[name]
            if ga == 0.0 or np.sign(ga) == np.sign(gb) or not np.isfinite(ga * gb):
                continue
            try:
                s = root(lambda p: p.values[name], 0.0, sigma_b)
                events.append((s, name, at(s), True))
            except (_LocateError, RuntimeError, ValueError) as exc:
                s = sigma_b * ga / (ga - gb)
                logger.warning("could not locate %r between λ = %.6g and %.6g: %s", name, a.lam, b.lam, exc)
                events.append((s, name, None, False))
        events.sort(key=lambda e: e[0])

        # 2. pieces monotone in λ: split the step at located folds.
        cuts = [0.0] + [e[0] for e in events if e[1] == "fold" and e[3] and 0.0 < e[0] < sigma_b] + [sigma_b]
        pieces = list(zip(cuts[:-1], cuts[1:]))

        # 3. leaving lam_bounds: the first piece whose end is outside the interval.
        end, end_kind = b, kind
        s_end = sigma_b
        lo, hi = self._bounds
        hit = None
        for s0, s1 in pieces:
            lam1 = at(s1).lam
            bound = hi if lam1 > hi else lo if lam1 < lo else None
            if bound is not None:
                hit = (s0, s1, bound)
                break
        if hit is not None:
            s0, s1, bound = hit
            try:
                s_end = root(lambda p: p.lam - bound, s0, s1)
                end = self._polish(at(s_end), bound, a.t)
                end_kind = "located"
            except (_LocateError, RuntimeError, ValueError) as exc:
                logger.warning("could not locate the bound λ = %.6g: %s; keeping the overshooting point", bound, exc)
                s_end = sigma_b
            pieces = [(p0, min(p1, s_end)) for p0, p1 in pieces if p0 < s_end]
            events = [e for e in events if e[0] <= s_end]

        # 4. crossings of requested λ values, half-open pieces (start excluded, end included
        #    except at the end point of the step, which is flagged directly).
        inserts = []
        if self._grid.size:
            for s0, s1 in pieces:
                l0, l1 = at(s0).lam, (end.lam if s1 == s_end else at(s1).lam)
                lo_, hi_ = min(l0, l1), max(l0, l1)
                mask = (self._grid > lo_) & (self._grid < hi_)
                if s1 != s_end:
                    mask |= self._grid == l1
                vals = self._grid[mask]
                vals = vals if l1 >= l0 else vals[::-1]
                for value in vals:
                    if s1 == s_end and self._is_grid(end.lam) and abs(value - end.lam) <= 1e-13 * (1 + abs(value)):
                        continue
                    try:
                        s = root(lambda p: p.lam - value, s0, s1)
                        inserts.append((s, self._polish(at(s), value, a.t)))
                    except (_LocateError, RuntimeError, ValueError) as exc:
                        logger.warning("could not insert the grid point λ = %.6g: %s", value, exc)
        inserts.sort(key=lambda e: e[0])
        # A grid value that (numerically) touches a fold is crossed twice within rounding; keep
        # one point of such a pair.
        kept = []
        for s, p in inserts:
            if kept and p.lam == kept[-1][1].lam and s - kept[-1][0] <= 1e-4 * sigma_b:
                continue
            kept.append((s, p))
        inserts = kept

        # 5. append in arclength order and record the special points.
        base = self.n_points - 1
        for s, name, p, located in events:
            k = sum(1 for si, _ in inserts if si < s)
            idx = base + k
            if located:
                x, lam, t, value = p.z[:n].copy(), p.lam, p.t.copy(), p.values[name]
            else:
                z = za + (s / sigma_b) * (zb - za)
                x, lam, t, value = z[:n], float(z[n]), None, None
            data = types.MappingProxyType(
                {
                    "bracket": (idx, idx + 1),
                    "located": located,
                    "tangent": t,
                    "value": value,
                    "values": (a.values[name], b.values[name]),
                }
            )
            self._special.append(SpecialPoint(name, idx, float(lam), x, data))
            logger.info("%s between points %d and %d at λ = %.10g", name, idx, idx + 1, lam)
        s_prev = 0.0
        for s, p in inserts:
            self._append(p, "located", ds=s - s_prev, on_grid=True)
            s_prev = s
        self._append(end, end_kind, ds=s_end - s_prev, on_grid=self._is_grid(end.lam))
        self._current = end
        if hit is not None:
            side = "`lam_bounds[1]`" if hit[2] == hi else "`lam_bounds[0]`"
            self.finish(f"Reached the bound {side} = {hit[2]:.6g}.")
        self._check_max_points()

    def _polish(self, p, lam_value, t_ref):
        """Re-correct a located point at exactly ``λ = lam_value`` (fixed-λ Newton)."""
        n = self._n
        res = newton(
            lambda x: self._R(x, lam_value),
            p.z[:n],
            jac=lambda x: self._J(x, lam_value),
            options=self._options.newton,
        )
        if not res.success:
            return p
        return self._evaluate(np.append(res.x, lam_value), t_ref, p.n_iter + res.n_iter)

    # -- result -------------------------------------------------------------------------------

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
            ds=np.array(a["ds"], dtype=float),
            on_grid=np.array(a["on_grid"], dtype=bool),
            step_kind=np.array(a["kind"], dtype="<U9"),
        )
        values = {k: np.array(v, dtype=float) for k, v in self._values.items()}
        for arr in [*arrays.values(), *record.values(), *values.values()]:
            arr.setflags(write=False)
        return Branch(
            **arrays,
            special_points=_confirm_folds(arrays["lam"], arrays["x"], self._special),
            status=self.status,
            message=self.message,
            n_steps=self.n_steps,
            n_failed_steps=self.n_failed_steps,
            n_fev=self.n_fev,
            n_jev=self.n_jev,
            record=types.MappingProxyType(record),
            test_values=types.MappingProxyType(values),
        )

    def __repr__(self):
        return (
            f"Continuation(status={self.status.value!r}, n_points={self.n_points}, "
            f"lam={self._current.lam if self.n_points else float('nan'):.6g}, ds={self._ds:.3g})"
        )

    @staticmethod
    def _options_newton(value):
        if value is not None and not isinstance(value, Newton):
            raise TypeError(f"`start_newton` must be a hbcore.Newton options object, got {value!r}.")
        return value


def _check_problem(problem):
    for name in _PROTOCOL:
        if not callable(getattr(problem, name, None)):
            raise TypeError(
                "`problem` must provide callables residual(x, lam), jacobian(x, lam) and "
                f"dlam(x, lam); {type(problem).__name__} has no callable `{name}`. "
                "Wrap plain functions in ContinuationProblem(residual, jacobian, dlam)."
            )


def _lam_bounds(lam_bounds):
    try:
        lo, hi = lam_bounds
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise TypeError(f"`lam_bounds` must be a pair (lo, hi) of numbers, got {lam_bounds!r}.") from None
    if np.isnan(lo) or np.isnan(hi) or not lo < hi:
        raise ValueError(f"`lam_bounds` must satisfy lo < hi, got {lam_bounds!r}.")
    return lo, hi


# ----------------------------------------------------------------------------------------------
# drivers
# ----------------------------------------------------------------------------------------------


def continuation(
    problem,
    x0,
    lam0,
    *,
    options=None,
    direction=+1,
    lam_bounds=(-np.inf, np.inf),
    max_points=500,
    callback=None,
    test_functions=None,
    record=None,
    lam_grid=None,
    throw=False,
):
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
    options : PseudoArclength, optional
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
    kwargs = dict(
        options=options,
        lam_bounds=lam_bounds,
        max_points=max_points,
        callback=callback,
        test_functions=test_functions,
        record=record,
        lam_grid=lam_grid,
    )
    if isinstance(direction, str):
        if direction != "both":
            raise ValueError(f"`direction` must be +1, -1 or 'both', got {direction!r}.")
        lo, hi = _lam_bounds(lam_bounds)
        if float(lam0) in (lo, hi):  # at a bound only one direction leads into the interval
            return continuation(problem, x0, lam0, direction=1 if float(lam0) == lo else -1, throw=throw, **kwargs)
        back = Continuation(problem, x0, lam0, direction=-1, **kwargs)
        _run(back)
        if back.n_points == 0:
            branch = back.branch()
        else:
            fwd = Continuation(problem, back.start_x, lam0, direction=+1, correct_start=False, **kwargs)
            _run(fwd)
            branch = _join(back.branch(), fwd.branch())
    else:
        cont = Continuation(problem, x0, lam0, direction=direction, **kwargs)
        _run(cont)
        branch = cont.branch()
    if not branch.success:
        logger.warning("continuation failed: %s", branch.message)
    if throw and not branch.success:
        raise ConvergenceError(f"Continuation failed: {branch.message}", branch)
    return branch


def _run(cont):
    while cont.status == ContinuationStatus.RUNNING:
        cont.step()


def _join(back, fwd):
    """Join the ``direction=-1`` and ``+1`` halves that share their first point."""
    m = back.n_points
    rev = slice(None, None, -1)
    ds_back = np.concatenate([[0.0], back.ds[1:][::-1]])  # reversed: distance to the new predecessor
    joined = {}
    for name in ("lam", "x", "norm", "newton_iterations", "on_grid", "step_kind"):
        joined[name] = np.concatenate([getattr(back, name)[rev], getattr(fwd, name)[1:]])
    joined["tangent"] = np.concatenate([-back.tangent[rev], fwd.tangent[1:]])
    joined["ds"] = np.concatenate([ds_back, fwd.ds[1:]])
    specials = []
    for p in reversed(back.special_points):
        i = m - 2 - p.index
        data = dict(p.data, bracket=(i, i + 1))
        if data.get("tangent") is not None:
            data["tangent"] = -data["tangent"]
        specials.append(SpecialPoint(p.kind, i, p.lam, p.x, types.MappingProxyType(data)))
    for p in fwd.special_points:
        i = p.index + m - 1
        specials.append(SpecialPoint(p.kind, i, p.lam, p.x, types.MappingProxyType(dict(p.data, bracket=(i, i + 1)))))
    record = {k: np.concatenate([back.record[k][rev], fwd.record[k][1:]]) for k in back.record}
    values = {k: np.concatenate([back.test_values[k][rev], fwd.test_values[k][1:]]) for k in back.test_values}
    for arr in [*joined.values(), *record.values(), *values.values()]:
        arr.setflags(write=False)
    failed = ContinuationStatus.FAILED in (back.status, fwd.status)
    return Branch(
        **joined,
        special_points=tuple(specials),
        status=ContinuationStatus.FAILED if failed else ContinuationStatus.FINISHED,
        message=f"direction -1: {back.message} direction +1: {fwd.message}",
        n_steps=back.n_steps + fwd.n_steps,
        n_failed_steps=back.n_failed_steps + fwd.n_failed_steps,
        n_fev=back.n_fev + fwd.n_fev,
        n_jev=back.n_jev + fwd.n_jev,
        record=types.MappingProxyType(record),
        test_values=types.MappingProxyType(values),
    )


def sweep_or_continue(
    problem,
    x0,
    lams,
    *,
    newton=Newton(),
    arclength=PseudoArclength(),
    fold_threshold=0.25,
    max_points=None,
    callback=None,
    test_functions=None,
    record=None,
    throw=False,
):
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
    if not isinstance(newton, Newton):
        raise TypeError(f"`newton` must be a hbcore.Newton options object, got {newton!r}.")
    if not isinstance(arclength, PseudoArclength):
        raise TypeError(f"`arclength` must be a PseudoArclength, got {arclength!r}.")
    fold_threshold = _validate.finite_float("fold_threshold", fold_threshold, minimum=0.0)
    if fold_threshold >= 1.0:
        raise ValueError(f"`fold_threshold` must be < 1, got {fold_threshold}.")
    sign = 1 if steps[0] > 0 else -1
    if max_points is None:
        max_points = 20 * lams.size + 100
    x0 = _validate.finite_array("x0", x0, ndim=1)

    cont = Continuation(
        problem,
        x0,
        float(lams[0]),
        options=arclength,
        direction=sign,
        lam_bounds=(float(lams.min()), float(lams.max())),
        max_points=max_points,
        callback=callback,
        test_functions=test_functions,
        record=record,
        lam_grid=lams,
        start_newton=newton,
    )
    theta, n = arclength.theta, x0.shape[0]
    i = 0  # index of the last grid value reached by the sweep
    mode = "sweep"
    while cont.status == ContinuationStatus.RUNNING:
        if mode == "sweep":
            if i == lams.size - 1:
                cont.finish("Reached the end of `lams`.")
                break
            target = float(lams[i + 1])
            if theta * abs(cont.tangent[n]) < fold_threshold:
                mode, reason = "arclength", "fold ahead"
            else:
                ok = cont.natural_step(target)
                if not ok:
                    mid = 0.5 * (cont.lam + target)
                    ok = cont.natural_step(mid)
                    ok = ok and cont.status == ContinuationStatus.RUNNING and cont.natural_step(target)
                if ok:
                    i += 1
                    continue
                mode, reason = "arclength", "Newton failed"
            if cont.status != ContinuationStatus.RUNNING:
                break
            logger.info("sweep: switching to arclength at λ = %.6g (%s)", cont.lam, reason)
            entry_lam, entry_target, entry_folds = cont.lam, target, len(cont.special_points)
        else:
            cont.step()
            if cont.status != ContinuationStatus.RUNNING:
                break
            t_lam = theta * cont.tangent[n] * sign
            folds = sum(1 for p in cont.special_points[entry_folds:] if p.kind == "fold")
            progressed = folds > 0 or (cont.lam - entry_target) * sign >= 0
            if t_lam >= fold_threshold and progressed:
                ahead = np.nonzero((lams - cont.lam) * sign > 1e-13 * (1 + abs(cont.lam)))[0]
                if ahead.size == 0:
                    cont.finish("Reached the end of `lams`.")
                    break
                i = int(ahead[0]) - 1
                mode = "sweep"
                logger.info("sweep: back to the natural sweep at λ = %.6g (from λ = %.6g)", cont.lam, entry_lam)
    branch = cont.branch()
    if not branch.success:
        logger.warning("sweep_or_continue failed: %s", branch.message)
    if throw and not branch.success:
        raise ConvergenceError(f"sweep_or_continue failed: {branch.message}", branch)
    return branch


def _confirm_folds(lam, x, specials):
    """Keep the folds where the branch really turns back in λ (non-smooth laws), one per turn.

    The fold test function ``t_λ`` comes from the tangent, i.e. from ``J`` at one point.  For a
    piecewise-smooth residual (an exact gap ``k·max(x − g, 0)``, friction) ``J`` jumps whenever
    an AFT sample crosses a kink, and near a fold, where ``t_λ`` is small, such a jump flips its
    sign without the curve turning: sign changes come in close pairs (the exact gap reported ~30
    folds where the curve has one).  The robust evidence of a fold is the branch itself: λ has
    a local extremum at point ``i`` when the secants ``λ_i − λ_{i−1}`` and ``λ_{i+1} − λ_i``
    have opposite signs.  Each such turn keeps the located ``t_λ`` zero of the steps next to
    it that lies furthest in the turning direction; a turn with none is reported at the branch
    point itself (``data['located_by'] = 'branch extremum'``).  ``t_λ`` zeros not next to a turn
    are dropped.  For smooth laws every genuine fold is next to its turn, so nothing changes.
    Other test functions pass through.
    """
    lam = np.asarray(lam, dtype=float)
    folds = [p for p in specials if p.kind == "fold"]
    if not folds or lam.size < 3:
        return tuple(specials)
    d = np.diff(lam)
    tol = 1e-13 * (1.0 + np.abs(lam[:-1]))
    sign = np.where(d > tol, 1, np.where(d < -tol, -1, 0))
    # carry the last non-zero secant direction over flat steps (repeated grid values)
    last = 0
    for k in range(sign.size):
        if sign[k] == 0:
            sign[k] = last
        else:
            last = sign[k]
    turns = [i for i in range(1, sign.size) if sign[i - 1] and sign[i] and sign[i - 1] != sign[i]]
    kept = []
    used = set()
    for i in turns:
        up = sign[i - 1] > 0  # a maximum of λ at point i
        near = [p for p in folds if p.index in (i - 1, i) and id(p) not in used]
        if near:
            best = max(near, key=lambda p: p.lam if up else -p.lam)
            used.add(id(best))
            kept.append(best)
        else:
            kept.append(SpecialPoint("fold", i, float(lam[i]), np.array(x[i], dtype=float), types.MappingProxyType(
                {"bracket": (i, i + 1), "located": True, "tangent": None, "value": None, "values": None,
                 "located_by": "branch extremum"})))
    # the last step: a turn there cannot be seen yet (no point after it); keep its fold
    kept += [p for p in folds if p.index >= lam.size - 2 and id(p) not in used and p not in kept]
    dropped = len(folds) - sum(1 for p in kept if p.data.get("located_by") != "branch extremum")
    if dropped:
        logger.info("folds: %d sign change(s) of t_λ without a turn of the branch in λ dropped", dropped)
    others = [p for p in specials if p.kind != "fold"]
    return tuple(sorted(others + kept, key=lambda p: p.index))
