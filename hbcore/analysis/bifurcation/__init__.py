"""Layer: analysis.  Bifurcation curves: a special point followed in a second parameter.

:func:`bifurcation_curve` takes a special point of a branch (a fold, a period doubling, a
Neimark–Sacker point, a Hopf point of an equilibrium) computed at ``λ = lam0`` and follows it in
λ: an orbit problem (harmonic balance with Ω among the unknowns, or the static equations of an
equilibrium) plus **one defining condition**, continued in λ by the generic pseudo-arclength
:class:`~hbcore.continuation.Continuation` (which knows nothing about harmonic balance).  The
result is a :class:`BifurcationCurve`, a :class:`~hbcore.Curve` of points in the (λ, Ω) plane
with the orbit of each (``solution(i)``) and the codimension-2 points located on it.

The conditions, one file each: :mod:`.fold` (``∂R/∂a`` singular; cusps), :mod:`.period_doubling`
(the odd-harmonic block of the doubled basis singular; fold–flip points), :mod:`.neimark_sacker`
(Hill's pencil singular at an imaginary exponent; strong resonances), :mod:`.branch_point` (the
extended system with the left null vector), :mod:`.cycle_fold` (folds of limit cycles: the
phase-fixed cycle Jacobian singular), :mod:`.hopf` (``A − iωI``
of an equilibrium singular; Bogdanov–Takens and fold–Hopf points).

Extension contract: a new defining condition is one class in one file of this package, a
:class:`~hbcore.analysis.bifurcation.condition.DefiningCondition` subclass decorated with
:func:`~hbcore.analysis.bifurcation.condition.register`, plus its import below.  The
driver routes a start of kind ``start.kind`` (or ``kind=``) to the class registered for it
(:mod:`hbcore.analysis.bifurcation.condition` gives the contract; :mod:`.fold` is the example).
"""

import dataclasses
import logging
import math
import time

import numpy as np

from ... import _validate
from ..._threads import single_threaded_blas
from ...continuation import Continuation, ContinuationStatus, PseudoArclength
from ...continuation.branch import join_halves
from ...curves import per_dof
from ...errors import ArgumentError, ArgumentTypeError
from ...newton import Newton, newton as _newton
from ...orbit.exact import refine as exact_orbit
from ...fourier import FourierBasis
from ...results import ResponseSpecialPoint
from ...system import System
from ..equilibria import HopfPoint, parameter_family
from .condition import CONDITIONS, DefiningCondition, OutsideDomain, Setup, register
from .curve import BifurcationCurve
from . import branch_point, cycle_fold, fold, hopf, neimark_sacker, peak, period_doubling  # noqa: F401  (each registers its condition)

__all__ = ["BifurcationCurve", "CONDITIONS", "DefiningCondition", "Setup", "bifurcation_curve", "register"]

logger = logging.getLogger(__name__)

#: Largest residual ‖R‖∞ (scaled as the orbit problem scales it) of a start point at ``lam0``.
START_RESIDUAL = 1e-6
#: Largest move of Ω (relative to 1 + |Ω|) of the start when corrected onto the condition.
START_MOVE = 1e-3


def _family(family):
    """``(λ -> System, name, current value or None, pair or None)`` of the ``family`` argument."""
    if isinstance(family, tuple) and len(family) == 2 and isinstance(family[0], System) and isinstance(family[1], str):
        system, name = family
        if name == "forcing_scale":  # every forcing amplitude times λ (as continue_response's parameter)
            return (lambda lam: _scaled_forcing(system, lam)), name, 1.0, family
        try:
            systems = parameter_family(system, name)
        except ValueError as exc:
            raise ArgumentError(f"`family`: {exc} (or 'forcing_scale')") from None
        values = [e.params[name] for e in system.nonlinearities if name in getattr(e, "params", {})]
        return systems, name, float(values[0]), family
    if callable(family) and not isinstance(family, (str, System)):
        return family, "family", None, None
    raise ArgumentTypeError(f"`family` must be a callable λ -> System or a (System, 'law_parameter') pair, "
                            f"got {family!r}.")


def _scaled_forcing(system, lam):
    f = system.forcing
    return system.replace(forcing={"sin": {k: lam * v for k, v in f["sin"].items()},
                                   "cos": {k: lam * v for k, v in f["cos"].items()}, "const": lam * f["const"]})


def _start_kind(start, kind):
    if isinstance(start, tuple) and len(start) == 2 and isinstance(start[1], ResponseSpecialPoint):
        start = start[1]  # a SteadyStates special point: (branch index, point)
    if kind is None:
        kind = "hopf" if isinstance(start, HopfPoint) else getattr(start, "kind", None)
        if kind == "corner":  # a turn at a kink: refused as a fold with the reason (_corner)
            kind = "fold"
    if kind not in CONDITIONS:
        raise ArgumentError(f"`start` must be a special point of a kind {sorted(CONDITIONS)} (a ResponseSpecialPoint "
                            f"of a branch, a HopfPoint of find_hopf), got {kind!r} ({type(start).__name__}).")
    if (kind == "hopf") != isinstance(start, HopfPoint):  # an equilibrium's point, or an orbit's
        raise ArgumentError(f"`start` of a {kind!r} curve must be " + (
            f"a HopfPoint of find_hopf, got a {type(start).__name__}." if kind == "hopf" else
            "a special point of a periodic branch (a HopfPoint starts a 'hopf' curve only), got a HopfPoint."))
    return start, kind


def _corner(start):
    """Why ``start`` is a corner of a non-smooth branch rather than a fold ('' when it is not)."""
    if getattr(start, "kind", None) == "corner":
        return "the start is a corner of a non-smooth branch (a contact or slip onset)"
    raw = getattr(start, "raw", None)
    data = getattr(raw, "data", None) or {}
    if data.get("located_by") == "branch extremum":
        return ("the start is a turn of the branch at a kink of the non-smooth law (no zero of the tangent's "
                "λ-component was located there: ∂R/∂a is not singular, the 'fold' is a corner)")
    return ""


def _basis(start, basis):
    coef = getattr(start, "coefficients", None)
    if basis is None:
        if coef is None:
            return FourierBasis(1)
        return FourierBasis((np.shape(coef)[-1] - 1) // 2)
    if not isinstance(basis, FourierBasis):
        raise ArgumentTypeError(f"`basis` must be an hbcore.FourierBasis or None, got {type(basis).__name__}.")
    if coef is not None and np.shape(coef)[-1] != basis.n_coef:
        raise ArgumentError(f"`basis` has {basis.n_coef} coefficients a DOF but `start` has {np.shape(coef)[-1]}: "
                            "pass the basis of the start's branch.")
    return basis


def _span(span, systems, lam0, current):
    arr = _validate.finite_array("span", span, ndim=1)
    if arr.size != 2 or arr[0] == arr[1]:
        raise ArgumentError(f"`span` must be (start, stop) with start != stop, got {span!r}.")
    lo, hi = float(arr.min()), float(arr.max())
    lam0 = (current if current is not None else float(arr[0])) if lam0 is None else _validate.finite_float("lam0", lam0)
    if not lo <= lam0 <= hi:
        raise ArgumentError(f"`lam0` = {lam0!r} (λ of the start) must lie in `span` = [{lo}, {hi}].")
    for lam in (lo, hi):
        try:
            sysl = systems(lam)
        except Exception as exc:  # noqa: BLE001 - the family's own refusal, reported with the value
            raise ArgumentError(f"`span` leaves the domain of `family`: family({lam!r}) raised "
                                f"{type(exc).__name__}: {exc}") from None
        if not isinstance(sysl, System):
            raise ArgumentTypeError(f"`family` must return an hbcore.System, got {type(sysl).__name__} at λ = {lam!r}.")
    return lo, hi, lam0


def bifurcation_curve(family, start, span, *, lam0=None, basis=None, kind=None, parameter=None, arclength=None,
                      newton=None, max_points=200, grid=None, refine=False, callback=None):
    """Follow a bifurcation of a periodic orbit (or a Hopf point of an equilibrium) in λ.

    Parameters
    ----------
    family : callable or (System, str)
        ``λ -> System`` (as :func:`hbcore.continue_limit_cycle` takes), or a system and the name
        of one of its law parameters or ``'forcing_scale'`` (every forcing amplitude times λ);
        then ``lam0`` defaults to the parameter's value in it (1 for ``'forcing_scale'``) and
        ``∂R/∂λ`` is analytic (:class:`~hbcore.orbit.family.ResponseFamily`), a callable's a
        central difference.
    start : ResponseSpecialPoint, (int, ResponseSpecialPoint) or HopfPoint
        A special point of a :class:`~hbcore.ResponseBranch` in Ω (``'fold'``, ...), of a
        :class:`~hbcore.SteadyStates` (an item of its ``special_points``), or a Hopf point from
        :func:`hbcore.find_hopf`, computed for ``family(lam0)``.
    span : (float, float)
        The range of λ; the curve is followed from ``lam0`` both ways to its ends.
    lam0 : float, optional
        λ of the start (default: the law parameter's value of a pair ``family``, else ``span[0]``).
    basis : FourierBasis, optional
        The start branch's basis (default ``FourierBasis(Nh)`` from the start's coefficients).
    kind : str, optional
        The defining condition (default the start's ``kind``; one of :data:`CONDITIONS`).
    parameter : str or callable, optional
        The start branch's own parameter where it is not Ω (a Hopf point's, as given to
        :func:`~hbcore.find_hopf`; a CycleBranch's, as given to :func:`~hbcore.continue_limit_cycle`:
        with it a ``'fold'`` start is a fold of limit cycles): a law parameter name or
        ``(system, μ) -> System``.
    arclength : PseudoArclength, optional
        Step control of the continuation in λ.
    newton : Newton, optional
        Options of the start correction (default ``Newton(ftol=1e-12, max_iter=30)``).
    max_points : int
        Points per direction.
    grid : array_like, optional
        λ values at which exact points are inserted wherever the curve crosses them (``on_grid``).
    refine : bool
        Refine each point's orbit on the exact law (:func:`hbcore.refine`): ``curve.refined``,
        and ``curve.extra['exact_multiplier']``, the distance of the exact orbit's multiplier
        nearest the condition's (+1, −1) to it.
    callback : callable ``callback(index, z, lam) -> bool or None``, optional

    Returns
    -------
    BifurcationCurve
        Status ``FINISHED`` when both directions reached the ends of ``span`` (or stopped as
        asked: ``max_points``, ``callback``, the condition's own end such as a Neimark–Sacker
        curve's 1:1 resonance; ``message`` says which, per direction), ``FAILED`` when the curve
        could not go on (it keeps its points; ``message`` says where and why).  A step
        whose corrector asks for a value the family refuses (it raises a ValueError or an
        ArithmeticError for that λ, or for μ) is halved and retried; the curve ends at the edge
        of the family's domain only when the shortest step still meets the refusal (``FAILED``
        inside ``span``; ``FINISHED`` when the refused value lies beyond its end).

    Raises
    ------
    ArgumentError
        ``start`` is not a bifurcation of the asked kind (not a solution of ``family(lam0)``, or
        its correction onto the condition moved away), ``family`` does not depend on λ, ``span``
        leaves the family's domain or does not contain ``lam0``.
    """
    t0 = time.perf_counter()
    systems, name, current, pair = _family(family)
    asked = kind
    start, kind = _start_kind(start, kind)
    if asked is None and kind == "fold" and parameter is not None:
        kind = "cycle_fold"  # a fold of a CycleBranch: its own parameter is given
    lo, hi, lam0 = _span(span, systems, lam0, current)
    basis = _basis(start, basis)
    newton = _validate.options("newton", newton, Newton) if newton is not None else Newton(ftol=1e-12, max_iter=30)
    arclength = _validate.options("arclength", arclength, PseudoArclength)
    max_points = _validate.positive_int("max_points", max_points)
    callback = _validate.optional_callable("callback", callback, "callback(index, z, lam) -> bool or None")
    grid = None if grid is None else _validate.finite_array("grid", grid, ndim=1)
    refine = _validate.flag("refine", refine)
    if refine and kind == "hopf":
        raise ArgumentError("`refine=True` refines periodic orbits; a Hopf curve's points are equilibria.")
    setup = Setup(family=systems, lam0=lam0, start=start, basis=basis, parameter=parameter, newton=newton, pair=pair)
    condition = CONDITIONS[kind](setup)
    corner = _corner(start) if kind == "fold" else ""
    with single_threaded_blas():
        z0 = _correct_start(condition, lam0, newton, corner)
        br = _trace(condition, z0, lam0, (lo, hi), arclength, max_points, callback, grid)
    curve = _curve(condition, br, name, corner, time.perf_counter() - t0)
    return _refined(curve) if refine else curve


def _refined(curve):
    """``curve`` with the exact orbit of every point (:func:`hbcore.refine`) and, where the
    condition names its multiplier, the exact orbit's distance to it."""
    orbits = tuple(exact_orbit(curve.solution(i)) for i in range(len(curve)))
    extra = dict(curve.extra)
    target = curve.condition.multiplier
    if target is not None:
        dist = np.array([np.min(np.abs(np.asarray(o.multipliers) - target)) if o.multipliers is not None else np.nan
                         for o in orbits])
        dist.setflags(write=False)
        extra["exact_multiplier"] = dist
    return dataclasses.replace(curve, refined=orbits, extra=extra)


def _correct_start(condition, lam0, newton, corner):
    """The start on the condition at λ0 (Newton), after the checks that it is the asked kind."""
    problem, z0 = condition.problem, condition.z0
    n_orbit = getattr(problem, "problem", problem)
    r = np.asarray(n_orbit.residual(z0, lam0), dtype=float)
    if np.max(np.abs(r)) > START_RESIDUAL:
        raise ArgumentError(f"`start` is not a solution of family(`lam0` = {lam0!r}): residual {np.max(np.abs(r)):.3g} "
                            f"> {START_RESIDUAL:g}; pass the λ at which the start was computed.")
    d = np.asarray(problem.dlam(z0, lam0), dtype=float)  # the condition's too: a trivial orbit has R_λ = 0
    if not np.any(d):
        raise ArgumentError("`family` does not depend on λ: ∂R/∂λ = 0 at the start (family(λ) returns the same "
                            "system for every λ).")
    if corner:
        return None
    fun = (lambda z: problem.residual(z, lam0))
    jac = (lambda z: problem.jacobian(z, lam0))
    res = _newton(fun, z0, jac=jac, options=newton)
    (om0, mu0, _), (om1, mu1, _) = condition.read(z0, lam0), (condition.read(res.x, lam0) if res.success else
                                                              (math.nan, math.nan, None))
    # Ω and the start branch's own parameter μ (a Hopf point's, a cycle fold's) stay put
    moved = [f"{name} {a:.6g} -> {b:.6g}" for name, a, b in (("Ω", om0, om1), ("μ", mu0, mu1))
             if not abs(b - a) <= START_MOVE * (1.0 + abs(a))]
    if not res.success or moved:
        why = (f"is met only away from it ({'; '.join(moved)})" if res.success else
               f"could not be met near it ({res.message}; Ω {om0:.6g} -> {om1:.6g})")
        raise ArgumentError(f"`start` is not a {condition.kind} point of family(`lam0` = {lam0!r}): the {condition.kind} "
                            f"condition {why}.")
    condition.accepted(res.x, lam0)
    return res.x


class _Refused(np.linalg.LinAlgError):
    """A Jacobian or ``∂/∂λ`` the family's refusal left undefined: to the stepper, a failed
    attempt (the step is halved and retried, as after a singular corrector)."""


class _Guarded:
    """The continuation problem with the family's refusals (:class:`OutsideDomain`) turned into
    failed evaluations: a NaN residual (Newton stops NONFINITE, or its line search backs off into
    the domain) and a :class:`_Refused` Jacobian, so that a step whose corrector leaves the
    family's domain is halved and retried by the continuation's own step control instead of
    ending the curve.  ``refusal`` is the latest refusal (the driver resets it each step)."""

    def __init__(self, problem):
        self.problem = problem
        self.refusal = None

    def residual(self, z, lam):
        try:
            return self.problem.residual(z, lam)
        except OutsideDomain as exc:
            self.refusal = exc
            return np.full(np.size(z), np.nan)

    def _derivative(self, name, z, lam):
        try:
            return getattr(self.problem, name)(z, lam)
        except OutsideDomain as exc:
            self.refusal = exc
            raise _Refused(str(exc)) from exc

    def jacobian(self, z, lam):
        return self._derivative("jacobian", z, lam)

    def dlam(self, z, lam):
        return self._derivative("dlam", z, lam)


def _trace(condition, z0, lam0, bounds, arclength, max_points, callback, grid):
    """Both directions from ``z0`` (as far as ``bounds`` allow), joined into one Branch."""
    if z0 is None:
        return None

    ended = []

    def cb(i, z, lam):
        condition.accepted(z, lam)
        reason = condition.stop(z, lam) if i else ""
        if reason:
            ended.append(reason)
            return True
        return callback(i, z, lam) if callback is not None else None

    tests = condition.test_functions()
    problem = _Guarded(condition.problem)
    halves = []
    for d in (-1, +1):
        if (d < 0 and lam0 <= bounds[0]) or (d > 0 and lam0 >= bounds[1]):
            continue
        condition.accepted(z0, lam0)  # the borders of the start for each half
        cont = Continuation(problem, z0, lam0, arclength=arclength, direction=d, lam_bounds=bounds,
                            max_points=max_points, callback=cb, test_functions=tests, lam_grid=grid,
                            correct_start=False)
        failure = ""
        while cont.status == ContinuationStatus.RUNNING:
            problem.refusal = None  # a refusal counts when the step that met it failed
            try:
                cont.step()
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                # the problem broke down: the curve ends here with the points it has
                failure = (f"the continuation stopped at λ = {cont.lam:.6g}: {type(exc).__name__}: {exc}")
                break
        branch = cont.branch()
        if branch.status == ContinuationStatus.FAILED and "turning angle" in branch.message:
            failure = (f"{branch.message}: the curve turns by that angle however short the step, a corner of a "
                       "non-smooth law (the bifurcation meets a kink of the branch, e.g. a contact onset); it ends there")
        elif branch.status == ContinuationStatus.FAILED and not failure and problem.refusal is not None:
            branch = _domain_edge(branch, problem.refusal, bounds, d, cont.ds)
        if failure:
            branch = _failed(branch, failure)
        elif ended:  # the condition ended the curve (its message, not the callback's)
            branch = dataclasses.replace(branch, message=ended.pop())
        halves.append(branch)
    if len(halves) == 2:
        return join_halves(*halves)
    return halves[0]


def _domain_edge(branch, refusal, bounds, direction, ds):
    """``branch`` that ended because every step down to the shortest (``ds``) met the family's
    refusal: at the edge of its domain.  Inside ``span`` that edge ends the curve (FAILED, with its
    points); where the refused λ lies beyond the end of ``span``, the end of the span is the edge
    of the domain and the curve reached it to within its last step (FINISHED, the distance said)."""
    lam = float(branch.lam[-1])
    bound = bounds[1] if direction > 0 else bounds[0]
    met = (f"{refusal}; every step towards it, halved down to ds = {ds:.3g} (the step control's minimum), "
           f"met the refusal")
    if refusal.name == "λ" and (refusal.value - bound) * direction > 0:
        return dataclasses.replace(branch, status=ContinuationStatus.FINISHED, message=(
            f"Reached the end of `span` λ = {bound:.12g} to within {abs(lam - bound):.3g} (the last point, "
            f"λ = {lam:.12g}), where the family's domain ends: {met}."))
    return _failed(branch, f"the curve reached the edge of the family's domain at λ = {lam:.12g}: {met}.")


def _failed(branch, message):
    """``branch`` with status FAILED and ``message`` (a step raised)."""
    return dataclasses.replace(branch, status=ContinuationStatus.FAILED, message=message)


def _curve(condition, br, name, corner, elapsed):
    """The :class:`BifurcationCurve` of the generic branch ``br`` (``None``: the start was a corner)."""
    basis = condition.setup.basis
    if br is None:
        m, zs, lams = 0, np.zeros((0, condition.z0.size)), np.zeros(0)
    else:
        m, zs, lams = br.n_points, np.asarray(br.x), np.asarray(br.lam)
    read = [condition.read(z, lam) for z, lam in zip(zs, lams)]
    n_dof = np.shape(condition.read(condition.z0, condition.setup.lam0)[2])[0]
    coefs = np.array([r[2] for r in read], dtype=float).reshape(m, n_dof, basis.n_coef)
    omega = np.array([r[0] for r in read], dtype=float)
    mu = np.array([r[1] for r in read], dtype=float)
    rms = per_dof(basis.rms(coefs, include_mean=True)) if m else np.zeros(0)
    rms_ac = per_dof(basis.rms(coefs, include_mean=False)) if m else np.zeros(0)
    extras = [condition.extra(z, lam) for z, lam in zip(zs, lams)]
    extra = {k: np.array([e[k] for e in extras]) for k in (extras[0] if extras else {})}
    specials = []
    for p in (br.special_points if br is not None else ()):
        kind = condition.turning() if p.kind == "fold" else p.kind
        om, _, c = condition.read(np.asarray(p.x), p.lam)
        specials.append(ResponseSpecialPoint(kind=kind, index=int(p.index), value=float(p.lam), omega=float(om),
                                             coefficients=np.array(c, dtype=float), located=p.located, raw=p))
    for arr in (coefs, omega, mu, rms, rms_ac, *extra.values()):
        arr.setflags(write=False)
    if br is None:
        fields = dict(newton_iterations=np.zeros(0, dtype=int), n_fev=np.zeros(0, dtype=int),
                      n_jev=np.zeros(0, dtype=int), step_kind=np.zeros(0, dtype="<U9"),
                      on_grid=np.zeros(0, dtype=bool), status="failed", success=False,
                      message=f"no fold curve: {corner}; a corner has no defining condition to follow")
    else:
        message = br.message
        if any(p.kind == "corner" for p in br.special_points):
            message += ("; the curve crossed corners of the non-smooth law (special points 'corner': the condition "
                        "is not smooth there, the points next to them are folds of the discretised problem)")
        fields = dict(newton_iterations=br.newton_iterations, step_kind=br.step_kind, on_grid=br.on_grid,
                      status=str(br.status), success=bool(br.success), message=message, n_fev=br.n_fev,
                      n_jev=br.n_jev, n_steps=br.n_steps, n_failed_steps=br.n_failed_steps)
    return BifurcationCurve(kind=condition.kind, parameter=name, values=lams.copy(), omega=omega, mu=mu,
                            coefficients=coefs, basis=basis, rms=rms, rms_ac=rms_ac, special_points=tuple(specials),
                            extra=extra, time=elapsed, branch=br, condition=condition, **fields)
