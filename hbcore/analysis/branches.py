"""Layer: analysis.  Response branches with stability and bifurcations.

:func:`continue_response` turns a :class:`~hbcore.System` and a continuation parameter into the
generic problem protocol of :mod:`hbcore.continuation` (``residual``, ``jacobian``, ``dlam`` of
``R(a, λ) = 0``), runs pseudo-arclength continuation (or the sweep that switches to arclength only
at folds), and records per point the rms, the Floquet multipliers and the stability.  Changes
of stability are found by three test functions of the multipliers whose zeros are exactly the
codimension-one bifurcations of periodic orbits (no fold-vs-pitchfork guesswork from a stability
flag):

* ``Π (μ_j − 1) = det(Φ − I)``: a real multiplier crosses ``+1`` — a ``'fold'`` when the curve
  also turns back in λ (the continuation's own fold test fires in the same interval), else a
  ``'branch_point'`` (pitchfork or transcritical);
* ``Π (μ_j + 1) = det(Φ + I)``: a real multiplier crosses ``−1`` — ``'period_doubling'``;
* ``Π_{i<j} (μ_i μ_j − 1)``: a complex pair crosses the unit circle — ``'neimark_sacker'``
  (``μ μ̄ = |μ|²``; also for one DOF, where the product is ``μ₁μ₂ − 1 = det Φ − 1``).  Zeros with
  a real reciprocal pair (neutral saddles) are dropped, and so are zeros across which the count
  of multipliers outside the unit circle does not change (a conservative system has
  ``det Φ = 1`` identically, so the product is rounding noise there).

The zeros are located by the continuation (Brent's method on the arclength), so a special point
lies inside its bracketing interval by construction.  User ``test_functions`` (name ->
``f(x, λ, tangent, J)``, the protocol of :func:`hbcore.continuation`) are located alongside and
reported as special points of their own name.  Branch points are also located, with or without
stability, as the zeros of the bordered determinant ``det [J, R_λ; tᵀ, 0]``, which vanishes at
branch points and not at folds (:mod:`hbcore.analysis.branchpoint`).  :func:`switch_branch`
starts the period-doubled branch (basis index ``2ν``) from a period-doubling point and the
crossing branch from a branch point.

The problem itself (``R(a, λ)`` of the system in the continued parameter, and the stability
record and test functions) is :mod:`hbcore.family`.  Parameters that can be continued: ``'omega'`` (default), any named parameter of the
nonlinearities (``Nonlinearity.params``; ``∂R/∂p`` from the symbolic ``∂f/∂p``), ``'forcing_scale'``
(every forcing amplitude times λ), ``'damping_scale'`` (the damping matrix times λ), or a callable
family ``λ -> System`` (``∂R/∂λ`` by central differences).
"""

import logging
import time
import warnings

import numpy as np

from .. import _validate
from .._threads import single_threaded_blas
from .branchpoint import BorderedTest, branch_point_start, is_zero, period_doubled_start
from .response_branch import ResponseBranch
from .response import resample_coefficients
from .sweep import PointSolver
from ..continuation import PseudoArclength, continuation, sweep_or_continue, Continuation, ContinuationStatus
from ..continuation.march import Work
from ..continuation.options import ARCLENGTH_DEFAULT
from ..errors import ArgumentError, ArgumentTypeError, ConvergenceError, StabilityWarning
from ..fourier import FourierBasis
from ..newton import Newton, newton as _newton
from ..curves import per_dof
from ..orbit.family import ResponseFamily, StabilityTests
from ..results import ResponseSpecialPoint, Solution
from ..stability import approximation_note, check_local, get_stability_method
from ..system import System

__all__ = ["ResponseBranch", "ResponseSpecialPoint", "continue_response", "switch_branch"]

logger = logging.getLogger(__name__)

#: Names of the internal stability test functions (reserved for user ``test_functions``).
_RESERVED_TESTS = ("fold", "_mult_plus_one", "_mult_minus_one", "_mult_unit_pair", "_bordered")


# ------------ What a branch needs to rebuild its computation (the family itself: hbcore.family)


class _Context:
    """What :func:`switch_branch` and the branch invariants need to rebuild the computation."""

    def __init__(self, system, family, stability, options, newton, parameter, omega, mode, test_functions=None,
                 branch_points=None):
        self.test_functions = dict(test_functions or {})
        # the bordered-determinant test runs when asked, and by default with stability
        self.branch_points = stability is not None if branch_points is None else bool(branch_points)
        self.system = system
        self.family = family
        self.stability = stability
        self.options = options
        self.newton = newton
        self.parameter = parameter
        self.omega_fixed = omega
        self.mode = mode
        # non-empty when the method's multipliers are only approximate here (Hill on a slider)
        self.stability_note = approximation_note(system, stability)

    def problem_at(self, lam):
        return self.family.problem_at(lam)


# ------------------------------------------------------------------------------------ Drivers


def _span(span):
    arr = _validate.finite_array("span", span, ndim=1)
    if arr.size < 2:
        raise ValueError(f"`span` must be (start, stop) or a monotone array of values, got {span!r}.")
    if arr[0] == arr[-1]:
        raise ValueError(f"`span` must have different start and stop, got {span!r}.")
    return arr


def stability_method(stability):
    """The stability method a ``stability=`` keyword asks for, or ``None`` for none.

    ``True`` means ``'hill'`` and ``False``/``None`` none (every entry point alike); a name or a
    :class:`~hbcore.StabilityMethod` is looked up by :func:`hbcore.stability.get_stability_method`.
    """
    if stability is True:
        stability = "hill"
    if stability is False or stability is None:
        return None
    return get_stability_method(stability)


def continue_response(system, span, basis=None, *, parameter="omega", omega=None, x0=None,
                      stability=None, mode="arclength", arclength=None, newton=None, n_grid=101,
                      max_points=500, callback=None, test_functions=None, start=None, throw=False,
                      branch_points=None, options=None):
    """Follow the periodic response of ``system`` in one parameter, folds included.

    Parameters
    ----------
    system : System
    span : (float, float) or array_like, shape (k,)
        Start and stop of the parameter; the branch starts at ``span[0]``, moves towards
        ``span[-1]`` and stops where it leaves ``[min(span), max(span)]``.  With ``mode='auto'``
        an array is the sweep grid (two values: ``n_grid`` equidistant values).
    basis : FourierBasis, optional
        Default ``FourierBasis(10)``.
    parameter : str or callable
        ``'omega'``; a parameter name of the nonlinearities; ``'forcing_scale'``;
        ``'damping_scale'``; or a callable ``λ -> System`` (``∂R/∂λ`` by central differences).
    omega : float, optional
        The fixed excitation frequency, required unless ``parameter == 'omega'``.
    x0 : array_like, shape (n_dof, n_coef) or (n_dof·n_coef,), or Solution, optional
        Start guess at ``span[0]`` (or ``start``); default the linear response.  A Solution on
        another basis is resampled.  The start is corrected at fixed λ by Newton with the
        ``newton`` options, then (if that fails) by the retry ladder of
        :func:`hbcore.frequency_response` (restart, regularisation homotopy).
    stability : None, bool, 'hill', 'monodromy' or a StabilityMethod
        Compute multipliers at every point and locate bifurcations (module docstring).
        ``True`` means ``'hill'``, ``False`` none (as :func:`hbcore.steady_states`).
    mode : {'arclength', 'auto'}
        Pseudo-arclength throughout, or :func:`~hbcore.sweep_or_continue` (a warm-started sweep
        that switches to arclength only near folds; its docstring states the rule).
    arclength : PseudoArclength, optional
        Step control of the arclength part.
    newton : Newton, optional
        Options of the start correction and of the sweep steps (default ``Newton()``).
    n_grid : int
        Sweep values when ``mode='auto'`` and ``span`` has two entries.
    max_points : int
    callback : callable ``callback(index, x, lam) -> bool or None``, optional
    test_functions : dict of str to callable ``f(x, lam, tangent, J) -> float``, optional
        User test functions of the generic continuation API (:func:`hbcore.continuation`): ``x``
        the flat coefficients (n_dof·n_coef,), ``lam`` the parameter, ``tangent`` (n_dof·n_coef + 1,),
        ``J`` the Jacobian of the residual divided by the forcing scale.  Every sign change is
        located and reported as a :class:`ResponseSpecialPoint` of that name (``multiplier`` is the
        one closest to the unit circle when stability is on).  Reserved names: ``'fold'`` and
        the internal ``'_mult_*'`` and ``'_bordered'`` tests.
    start : float, optional
        Start the branch at λ = ``start`` inside the span and follow it in both directions to
        the ends of the span (pseudo-arclength; an array ``span`` is then the grid of exact
        points).  Default: start at ``span[0]``.
    throw : bool
        Raise :class:`~hbcore.ConvergenceError` (with the branch as ``.result``) on failure.
    branch_points : bool, optional
        Locate branch points by the sign changes of the bordered determinant
        ``det [J, R_λ; tᵀ, 0]`` (:mod:`hbcore.analysis.branchpoint`: zero at a branch point,
        not at a fold), reported as ``'branch_point'`` (with the critical multiplier when
        stability is on).  Default: with stability.  A multiplier crossing ``+1`` away from
        a fold and from such a zero is still reported as ``'branch_point'``.
    options : PseudoArclength, optional
        The old spelling of ``arclength`` (DeprecationWarning).

    Returns
    -------
    ResponseBranch
        An empty branch with status ``'failed'`` when the start cannot be corrected.

    Examples
    --------
    >>> import hbcore
    >>> duffing = hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: 0.18}},
    ...                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    >>> br = hbcore.continue_response(duffing, (0.5, 2.5), hbcore.FourierBasis(5), stability="hill")
    >>> [p.kind for p in br.special_points]
    ['fold', 'fold']
    """
    t0 = time.perf_counter()
    if not isinstance(system, System):
        raise TypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
    span = _span(span)
    _validate.one_of("mode", mode, {"arclength", "auto"})
    if basis is None:
        basis = FourierBasis(10)
    if not isinstance(basis, FourierBasis):
        raise TypeError(f"`basis` must be an hbcore.FourierBasis or None, got {type(basis).__name__}.")
    if not (isinstance(parameter, str) or callable(parameter)):  # before `omega`, whose need it decides
        raise TypeError(f"`parameter` must be a name or a callable λ -> System, got {parameter!r}.")
    if parameter != "omega":
        if omega is None:
            raise ValueError(f"`omega` (the fixed excitation frequency) is required when `parameter`={parameter!r}.")
        omega = _validate.frequency("omega", omega)
    elif np.any(span <= 0):
        raise ValueError(f"`span` of `parameter`='omega' must be > 0, got {span!r}.")
    throw = _validate.flag("throw", throw)
    if branch_points is not None:
        branch_points = _validate.flag("branch_points", branch_points)
    callback = _validate.optional_callable("callback", callback, "callback(index, x, lam) -> bool or None")
    method = stability_method(stability)
    if method is not None and getattr(method, "local", True):  # fail before the continuation
        check_local(system, method.name or type(method).__name__)
    options = _validate.renamed("arclength", arclength, "options", options)
    options = ARCLENGTH_DEFAULT if options is None else _validate.options("arclength", options, PseudoArclength)
    newton = _validate.options("newton", newton, Newton)
    test_functions = _user_tests(test_functions)
    family = ResponseFamily(system, basis, parameter, omega)
    if start is not None:
        start = _validate.finite_float("start", start)
        if not span.min() <= start <= span.max():
            raise ValueError(f"`start` must lie in [min(span), max(span)] = [{span.min()}, {span.max()}], got {start}.")
    lam0 = float(span[0]) if start is None else start
    if x0 is None:
        x0 = family.problem_at(lam0).linear_solution(family.omega(lam0))
        if family.kind == "forcing_scale":
            x0 = x0 * lam0
    elif isinstance(x0, Solution):
        x0 = resample_coefficients(x0.coefficients, x0.basis, family.basis)
    x0 = _validate.finite_array("x0", x0).ravel()
    if x0.size != family.base.n_unknowns:
        raise ValueError(f"`x0` must have {family.base.n_unknowns} entries, got {x0.size}.")
    context = _Context(system, family, method, options, newton, parameter, omega, mode, test_functions, branch_points)
    x_start, message, work = _correct_start(family, x0, lam0, newton)
    if x_start is None:
        out = _empty(context, message, time.perf_counter() - t0)
        if throw:
            raise ConvergenceError(f"continue_response failed: {message}", out)
        logger.warning("continue_response: %s", message)
        return out
    return _run(context, x_start, span, mode=mode, n_grid=n_grid, max_points=max_points, callback=callback,
                throw=throw, t0=t0, both_from=start, start_work=work)


def _correct_start(family, x0, lam0, newton):
    """Correct the start at fixed λ: Newton with the caller's options, then the sweep's retry ladder.

    Returns ``(x, '', work)`` or ``(None, message, work)``, ``work`` the
    :class:`~hbcore.continuation.march.Work` it spent.  The ladder (:class:`~hbcore.sweep.PointSolver`:
    restart, regularisation homotopy) applies where the family's residual at λ is that of one
    HB problem (Ω and element parameters), which is where stiff regularised laws need it.
    """
    work = Work()
    res = work.add(_newton(lambda x: family.residual(x, lam0), x0, jac=lambda x: family.jacobian(x, lam0),
                           options=newton))
    if res.success:
        return res.x, "", work
    if family.kind in ("omega", "element", "family"):
        ladder, w, _ = PointSolver(family.problem_at(lam0), newton).point(family.omega(lam0), [x0])
        work.add(w)
        if ladder.success:
            return ladder.x, "", work
    return None, (f"Newton failed to correct the start point at fixed λ = {lam0:.6g} ({res.message}); "
                  "pass a converged `x0` (e.g. an hbcore.solve Solution) or `newton=hbcore.Newton(max_iter=...)`."), work


def _empty(context, message, elapsed):
    family = context.family
    n_dof, nc = family.base.n_dof, family.base.n_coef
    empty = np.zeros(0)
    return ResponseBranch(
        parameter=family.name, values=empty, omega=empty, coefficients=np.zeros((0, n_dof, nc)),
        basis=family.basis, rms=empty, rms_ac=empty, stable=None, multipliers=None, special_points=(),
        newton_iterations=np.zeros(0, dtype=int), n_fev=np.zeros(0, dtype=int), n_jev=np.zeros(0, dtype=int),
        step_kind=np.zeros(0, dtype="<U9"), status="failed",
        message=message, success=False, time=elapsed, context=context, on_grid=np.zeros(0, dtype=bool),
    )


def _user_tests(test_functions):
    if test_functions is None:
        return {}
    if not isinstance(test_functions, dict):
        raise TypeError(f"`test_functions` must be a dict name -> f(x, lam, tangent, J), got {type(test_functions).__name__}.")
    for name, f in test_functions.items():
        if not isinstance(name, str) or name in _RESERVED_TESTS:
            raise ValueError(f"`test_functions` keys must be strings other than {list(_RESERVED_TESTS)}, got {name!r}.")
        if not callable(f):
            raise TypeError(f"`test_functions[{name!r}]` must be callable, got {f!r}.")
    return dict(test_functions)


def _run(context, x0, span, *, mode, n_grid, max_points, callback, throw, t0, start=None, both_from=None,
         start_work=None):
    if context.stability_note:  # say so before the run, once; the branch's message repeats it
        warnings.warn(context.stability_note, StabilityWarning, stacklevel=3)
    # Every Newton step and eigenproblem below is a small dense LU/eig: single-threaded BLAS
    # (docs/contributing.md: small dense linear algebra runs single-threaded).
    with single_threaded_blas():
        return _run_inner(context, x0, span, mode=mode, n_grid=n_grid, max_points=max_points,
                          callback=callback, throw=throw, t0=t0, start=start, both_from=both_from,
                          start_work=start_work)


def _run_inner(context, x0, span, *, mode, n_grid, max_points, callback, throw, t0, start=None, both_from=None,
               start_work=None):
    family, method = context.family, context.stability
    tests = dict(context.test_functions) or None
    record = None
    stab = None
    if method is not None:
        stab = StabilityTests(family, method)
        tests = dict(stab.functions(), **(tests or {}))
        record = stab.record
    if context.branch_points:
        tests = dict(tests or {}, _bordered=BorderedTest(family))
    lo, hi = float(span.min()), float(span.max())
    if start is not None:
        cont = Continuation(family, start["x"], start["lam"], arclength=context.options, lam_bounds=(lo, hi),
                            max_points=max_points, callback=callback, test_functions=tests, record=record,
                            tangent=start["tangent"], correct_start=False)
        while cont.status == ContinuationStatus.RUNNING:
            cont.step()
        br = cont.branch()
    elif both_from is not None:
        grid = span if span.size > 2 else None
        br = continuation(family, x0, both_from, arclength=context.options, direction="both", lam_bounds=(lo, hi),
                          max_points=max_points, callback=callback, test_functions=tests, record=record,
                          lam_grid=grid)
    elif mode == "auto":
        lams = span if span.size > 2 else np.linspace(span[0], span[-1], _validate.positive_int("n_grid", n_grid, minimum=2))
        br = sweep_or_continue(family, x0, lams, newton=context.newton, arclength=context.options,
                               max_points=max_points, callback=callback, test_functions=tests, record=record)
    else:
        direction = 1 if span[-1] > span[0] else -1
        br = continuation(family, x0, float(span[0]), arclength=context.options, direction=direction,
                          lam_bounds=(lo, hi), max_points=max_points, callback=callback,
                          test_functions=tests, record=record)
    out = _to_response(context, br, stab, time.perf_counter() - t0, start_work)
    if throw and not out.success:
        raise ConvergenceError(f"continue_response failed: {out.message}", out)
    return out


def _to_response(context, br, stab, elapsed, start_work=None):
    family, method = context.family, context.stability
    basis = family.basis
    m = br.n_points
    n_dof, nc = family.base.n_dof, family.base.n_coef
    coefs = br.x.reshape(m, n_dof, nc)
    omega = br.lam.copy() if family.kind == "omega" else np.full(m, family.omega_fixed)
    rms = per_dof(basis.rms(coefs, include_mean=True))
    rms_ac = per_dof(basis.rms(coefs, include_mean=False))
    mult = stable = None
    if method is not None and m:
        mult = np.asarray(br.record["multipliers"], dtype=complex)
        stable = np.array([method.is_stable(mu) for mu in mult], dtype=bool)
    n_uns = None if mult is None else np.array([method.n_unstable(mu) for mu in mult], dtype=int)
    specials = _special_points(br, family, stab, stable, coefs, n_uns)
    for arr in (coefs, omega, rms, rms_ac) + ((mult, stable) if mult is not None else ()):
        arr.setflags(write=False)
    fields = from_branch(br, start_work)
    if context.stability_note and mult is not None:
        fields["message"] = f"{fields['message']}; {context.stability_note}"
    return ResponseBranch(
        parameter=family.name, omega=omega, coefficients=coefs, basis=basis, rms=rms,
        rms_ac=rms_ac, stable=stable, multipliers=mult, special_points=specials,
        stability_method=None if method is None else (method.name or type(method).__name__),
        time=elapsed, context=context, **fields,
    )


def from_branch(br, start_work=None):
    """The fields a :class:`ResponseBranch` takes from its generic continuation ``br`` as they are:
    ``values``, its counters, status and message, ``branch`` itself (forced responses here, limit
    cycles in :mod:`hbcore.limitcycle`); ``start_work`` (a :class:`~hbcore.continuation.march.Work`,
    the start's correction before the continuation) is counted on the first point."""
    n_fev, n_jev = br.n_fev, br.n_jev
    if start_work is not None and br.n_points:
        n_fev, n_jev = n_fev.copy(), n_jev.copy()
        n_fev[0] += start_work.n_fev
        n_jev[0] += start_work.n_jev
        n_fev.setflags(write=False)
        n_jev.setflags(write=False)
    return dict(values=br.lam, newton_iterations=br.newton_iterations, step_kind=br.step_kind,
                status=str(br.status), message=br.message, success=bool(br.success), n_fev=n_fev,
                n_jev=n_jev, n_steps=br.n_steps, n_failed_steps=br.n_failed_steps, branch=br,
                on_grid=br.on_grid)


def _special_points(br, family, stab, stable, coefs, n_unstable=None):
    n_dof, nc = family.base.n_dof, family.base.n_coef
    fold_idx = {p.index for p in br.special_points if p.kind == "fold"}
    # zeros of the bordered determinant (branch points); a sign change at a kink of J is a jump
    bordered = [p for p in br.special_points if p.kind == "_bordered" and p.located
                and is_zero(p.data.get("value"), p.data.get("values"))]
    bordered_idx = {p.index for p in bordered}
    # with the bordered test on, a Π(μ−1) sign change at a corner is J's jump there, no branch point
    corner_idx = {p.index for p in br.special_points if p.kind == "corner"} if "_bordered" in br.test_values else set()
    out = []
    for p in br.special_points:
        kind = p.kind
        mu = None
        if kind == "_bordered":
            if not any(p is q for q in bordered):
                logger.info("bordered test: a sign change at λ = %.6g without a zero (a kink of J) dropped", p.lam)
                continue
            kind = "branch_point"
        if stab is not None and p.located:
            res = stab.result(p.x, p.lam)
            mu_all = res.multipliers
        if kind == "_mult_plus_one":
            # Merge with the continuation's fold, or with a located branch point, in the same
            # (or an adjacent) interval; drop it at a corner.
            if (fold_idx | bordered_idx | corner_idx) & {p.index - 1, p.index, p.index + 1}:
                continue
            kind = "branch_point"
        elif kind == "_mult_minus_one":
            kind = "period_doubling"
        elif kind == "_mult_unit_pair":
            if not p.located:
                continue
            cand = mu_all[np.abs(mu_all.imag) > 1e-6 * np.abs(mu_all)]
            if cand.size == 0 or np.min(np.abs(np.abs(cand) - 1.0)) > 1e-3:
                continue  # a neutral saddle (μ_i μ_j = 1 with real μ), not a bifurcation
            if n_unstable is not None and p.index + 1 < n_unstable.size \
                    and n_unstable[p.index] == n_unstable[p.index + 1]:
                continue  # no pair crossed: rounding noise of a product that is ≈ 0 throughout
            kind = "neimark_sacker"
        if stab is not None and p.located:
            target = {"fold": 1.0, "branch_point": 1.0, "period_doubling": -1.0}.get(kind)
            if target is not None:
                mu = complex(mu_all[np.argmin(np.abs(mu_all - target))])
            else:
                mu = complex(mu_all[np.argmin(np.abs(np.abs(mu_all) - 1.0))])
        change = None
        if stable is not None and p.index + 1 < stable.size:
            change = bool(stable[p.index] != stable[p.index + 1])
        out.append(ResponseSpecialPoint(
            kind=kind, index=int(p.index), value=float(p.lam), omega=family.omega(p.lam),
            coefficients=np.asarray(p.x, dtype=float).reshape(n_dof, nc).copy(), multiplier=mu,
            stability_change=change, located=p.located, raw=p,
        ))
    out.sort(key=lambda s: (s.index, s.value))
    return tuple(out)


def switch_branch(branch, point, span=None, *, n_harmonics=None, perturbation=1e-2, stability="same",
                  arclength=None, max_points=500, callback=None, throw=False, options=None):
    """Start the new branch at a period-doubling point or at a branch point.

    At a ``'period_doubling'`` point: the period-doubled branch (basis index ``2ν``).  The
    critical Hill mode ``e^{sτ}p(τ)`` with ``s ≈ iΩ/(2ν)`` is a ``2T``-periodic real
    perturbation ``δ`` on the doubled basis; on that basis the old solution is still a solution
    (it has only even harmonics) and the Jacobian is singular along ``δ`` (a pitchfork).  The first
    point of the new branch solves ``R(a, λ) = 0`` with ``⟨δ, a − a*⟩ = perturbation`` (λ free),
    which excludes the old branch; the continuation then proceeds along ``+δ``.

    At a ``'branch_point'`` (a zero of the bordered determinant, e.g. the symmetry-breaking
    pitchfork of a symmetric system): the crossing branch on the same basis, along the tangent
    ``t₂`` the algebraic branching equation gives in the two-dimensional null space of
    ``[J, R_λ]`` (:mod:`hbcore.analysis.branchpoint`); the first point solves ``R = 0`` on
    ``⟨t₂, z − z*⟩ = perturbation``.

    Parameters
    ----------
    branch : ResponseBranch
    point : ResponseSpecialPoint
        Of kind ``'period_doubling'`` or ``'branch_point'`` (located).
    span : (float, float), optional
        Parameter bounds of the new branch; default those of ``branch``.
    n_harmonics : int, optional
        ``Nh`` of the doubled basis; default that of ``branch`` (period doubling only).
    perturbation : float
        Distance (unit-norm direction) of the first point from ``point``, non-zero; its sign
        chooses the side at a branch point.
    stability : 'same', None or a method
    arclength, max_points, callback, throw
        As for :func:`continue_response` (``options``: the old spelling of ``arclength``).

    Returns
    -------
    ResponseBranch
        On the basis ``FourierBasis(n_harmonics, 2ν)`` (period doubling) or the branch's own.
    """
    t0 = time.perf_counter()
    if not isinstance(branch, ResponseBranch) or branch.context is None:
        raise ArgumentTypeError(f"`branch` must be a ResponseBranch of hbcore.continue_response, got {branch!r}.")
    if not isinstance(point, ResponseSpecialPoint) or point.kind not in ("period_doubling", "branch_point"):
        raise ArgumentError(f"`point` must be a ResponseSpecialPoint of kind 'period_doubling' or 'branch_point', "
                            f"got {point!r}.")
    perturbation = _validate.finite_float("perturbation", perturbation)
    if perturbation == 0.0:
        raise ArgumentError("`perturbation` must be non-zero, got 0.0.")
    ctx = branch.context
    fam = ctx.family
    if point.kind == "branch_point":
        if n_harmonics is not None:
            raise ArgumentError(f"`n_harmonics` applies to period doubling only (a branch point's new branch is on "
                                f"the branch's basis), got {n_harmonics!r}.")
        if not point.located:
            raise ArgumentError(f"`point` must be a located branch point (the location failed: {point!r}).")
        i = min(point.index, branch.n_points - 2)
        t_old = branch.branch.tangent[i] + branch.branch.tangent[i + 1]
        x, lam, tangent, _ = branch_point_start(fam, np.append(point.coefficients.ravel(), point.value), t_old,
                                                perturbation, ctx.newton)
        fam2 = fam
    else:
        nh = fam.basis.n_harmonics if n_harmonics is None else _validate.positive_int("n_harmonics", n_harmonics)
        fam2, x, lam, tangent = period_doubled_start(fam, ctx.system, point, nh, perturbation, ctx.newton)
    if span is None:
        span = (float(np.min(branch.values)), float(np.max(branch.values)))
    span = _span(span)
    method = ctx.stability if isinstance(stability, str) and stability == "same" else stability_method(stability)
    options = _validate.renamed("arclength", arclength, "options", options)
    if options is not None:
        options = _validate.options("arclength", options, PseudoArclength)
    ctx2 = _Context(ctx.system, fam2, method, options if options is not None else ctx.options, ctx.newton,
                    ctx.parameter, ctx.omega_fixed, "arclength", ctx.test_functions, ctx.branch_points)
    start = {"x": x, "lam": lam, "tangent": tangent}
    return _run(ctx2, x, span, mode="arclength", n_grid=2, max_points=max_points, callback=callback,
                throw=throw, t0=t0, start=start)
