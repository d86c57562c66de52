"""Layer: analysis.  The facade users call: ``solve`` one frequency, ``frequency_response`` over many.

It wires the stages together: ``System`` + ``FourierBasis`` -> :class:`~hbcore.residual.HBProblem`
-> :func:`~hbcore.newton.newton` -> :mod:`hbcore.results`.  The point solver (warm start,
secant predictor, a ladder of retries) and the sweep that follows the curve through folds live
in :mod:`hbcore.sweep`; all branches with their stability: :func:`hbcore.steady_states`.
"""

import dataclasses
import logging
import time

import numpy as np

from .. import _memory, _validate
from .._threads import single_threaded_blas
from ..errors import ArgumentError, ArgumentTypeError, ConvergenceError, DeclarationError
from ..fourier import FourierBasis
from ..orbit.harmonic import HBProblem
from ..results import Solution, iterate
from ..continuation.march import Work
from .sweep import PointSolver, check_sweep_options, default_newton, newton_at, sweep, to_solution
from ..system import System

__all__ = ["solve", "frequency_response", "resample_coefficients", "sweep_problem"]

logger = logging.getLogger(__name__)

#: Default harmonic count: the knee of the run-time/error front of benchmarks/bench_pareto.py on
#: the paper's stick-slip cases (exact friction: worst-case θ_rms error 7% -> 5%, median 8e-3 ->
#: 2e-3 from Nh = 10 to 20 for +20% time per point; docs/benchmarks.md).
DEFAULT_N_HARMONICS = 20


def _basis(basis):
    if basis is None:
        return FourierBasis(DEFAULT_N_HARMONICS)
    if not isinstance(basis, FourierBasis):
        raise ArgumentTypeError(f"`basis` must be an hbcore.FourierBasis or None, got {type(basis).__name__}.")
    return basis


def _check_system(system):
    if not isinstance(system, System):
        raise ArgumentTypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")


def resample_coefficients(coefficients, source, target):
    """Map coefficients from basis ``source`` to ``target`` (truncate or zero-pad harmonics).

    Both bases must have the same sub-harmonic index, or ``target``'s must be a multiple of
    ``source``'s (a response of period ``2πν/Ω`` is also ``2πmν/Ω``-periodic).
    """
    c = np.atleast_2d(np.asarray(coefficients, dtype=float))
    if target.subharmonic % source.subharmonic:
        raise ArgumentError(
            f"cannot map a ν={source.subharmonic} solution onto a ν={target.subharmonic} basis."
        )
    m = target.subharmonic // source.subharmonic
    out = np.zeros((c.shape[0], target.n_coef))
    out[:, 0] = c[:, 0]
    n_src = source.n_freq
    for k in range(1, n_src + 1):
        kt = k * m
        if kt <= target.n_freq:
            out[:, 2 * kt - 1] = c[:, 2 * k - 1]
            out[:, 2 * kt] = c[:, 2 * k]
    return out


def _make_problem(system, basis, condense):
    if condense:
        from ..orbit.condensed import CondensedProblem

        return CondensedProblem(system, basis)
    return HBProblem(system, basis)


#: From this many harmonics a cold start (no ``x0``) first solves on a basis with a quarter of them
#: (recursively) and starts from that solution, zero-padded: at Nh = 200 the exact-friction cold
#: point drops from 17-36 Newton steps to a few (docs/benchmarks.md, "Cold starts").
COARSE_START_HARMONICS = 64


def _start(problem, omega, x0, options):
    """``(start, work)``: the start vector and the work spent to find it (a
    :class:`~hbcore.continuation.march.Work`).

    Without ``x0`` on a basis of at least :data:`COARSE_START_HARMONICS` harmonics, the solution
    on ``Nh/4`` harmonics (itself started the same way) zero-padded; else :func:`_initial`.
    """
    b = problem.basis
    if _coarse_start(problem, x0):
        try:
            coarse = type(problem)(problem.system, b.with_harmonics(b.n_harmonics // 4))
        except DeclarationError:  # e.g. a forcing harmonic above the coarse basis
            coarse = None
        if coarse is not None:
            x, work = _start(coarse, omega, None, options)
            res = work.add(newton_at(coarse, omega, x, options))
            if res.success:
                A = resample_coefficients(coarse.unpack(res.x), coarse.basis, problem.basis)
                return A.ravel(), work
    return _initial(problem, omega, x0), Work()


def _coarse_start(problem, x0):
    """Does :func:`_start` begin from the Nh/4 solution (else from ``x0`` or the linear response)?"""
    return x0 is None and problem.basis.n_harmonics >= COARSE_START_HARMONICS and type(problem) in _coarse_types()


def _coarse_types():
    from ..orbit.condensed import CondensedProblem  # lazy: condensation imports the assembly stage

    return (HBProblem, CondensedProblem)


def _initial(problem, omega, x0):
    if x0 is None:
        return problem.linear_solution(omega)
    if isinstance(x0, Solution):
        x0 = resample_coefficients(iterate(x0), x0.basis, problem.basis)
    arr = _validate.finite_array("x0", x0)
    if hasattr(problem, "reduce") and arr.size == problem.system.n_dof * problem.n_coef:
        # full coefficients given to a condensed problem: keep the nonlinear coordinates
        return np.asarray(problem.reduce(arr.reshape(problem.system.n_dof, problem.n_coef)), dtype=float).ravel()
    if arr.size != problem.n_unknowns:
        raise ArgumentError(
            f"`x0` must have {problem.n_unknowns} entries (n_dof={problem.n_dof} × n_coef={problem.n_coef}), got shape {arr.shape}."
        )
    return arr.ravel()


def _stuck_or(sol, problem, omega, t0):
    """A fully stuck orbit (a continuum: singular HB Jacobian) as its defined member, else ``sol``."""
    from ..orbit import STUCK_MESSAGE, STUCK_STATUS, stuck_solution

    found = stuck_solution(problem, omega)
    if found is None:
        return sol
    coef, resid = found
    norms = np.append(sol.residual_norms, resid)
    return Solution(omega=sol.omega, coefficients=coef, basis=sol.basis, success=True, status=STUCK_STATUS,
                    message=STUCK_MESSAGE, n_iter=sol.n_iter, n_fev=sol.n_fev, n_jev=sol.n_jev,
                    residual_norms=norms, time=time.perf_counter() - t0, problem=problem)


#: First forcing fraction of :func:`_forcing_homotopy`: small enough that the linear response
#: scaled by it is a converging start (the nonlinear forces are O(s³) of a cubic law there).
FORCING_HOMOTOPY_START = 0.02
#: Continuation steps the forcing ramp may take (the ramp spans s in [0.02, 1] in steps of at most
#: 0.2 in the scaled norm: a few folds fit; a law that makes the corrector crawl gives up).
_RAMP_POINTS = 100


class _ForcingProblem:
    """``R(x, Ω) + (1 − s)·P`` scaled, over ``λ = s``: the forcing ``P`` ramped in (the continuation
    protocol; :func:`_forcing_homotopy`)."""

    def __init__(self, problem, omega):
        self.problem, self.omega = problem, omega
        self.scale = problem.residual_scale
        self.P = np.asarray(problem.forcing, dtype=float).ravel() / self.scale

    def residual(self, x, s):
        return self.problem.residual(x, self.omega) / self.scale + (1.0 - s) * self.P

    def jacobian(self, x, s):
        return self.problem.jacobian(x, self.omega) / self.scale

    def dlam(self, x, s):
        return -self.P


def _forcing_homotopy(problem, omega, options, coarse=None):
    """A cold point by continuation in the forcing: ``(NewtonResult or None, work)`` (a
    :class:`~hbcore.continuation.march.Work`: Newton steps, residual and Jacobian evaluations).

    ``coarse``: the same problem on fewer harmonics (a multilevel sweep's coarse level, or
    Nh/4 from :data:`MULTILEVEL_HARMONICS` harmonics in :func:`solve`): the ramp runs there and
    only the last Newton solve on ``problem``, from the padded coarse state (exact friction at
    Nh = 1000: the ramp on the fine basis cost 70 s of dense steps, on Nh = 250 about 1 s).

    The forcing scaled by :data:`FORCING_HOMOTOPY_START` is solved from the scaled linear
    response, then followed by pseudo-arclength continuation in the scale ``s`` (through its
    folds) to ``s = 1``, where a last Newton solve polishes it.  The state reached is the one
    connected to the small-forcing (linear) response: the one a slow ramp-up of the load finds.
    ``None`` when the problem has no plain forcing vector (a condensed problem) or the path fails.
    """
    from ..continuation import Continuation, ContinuationStatus, PseudoArclength

    n_total = Work()
    if type(problem) is not HBProblem:  # a condensed problem's forcing enters through its reduction
        return None, n_total
    if coarse is not None:
        res_c, n_total = _forcing_homotopy(coarse, omega, options)
        if res_c is None or not res_c.success:
            return None, n_total
        A = resample_coefficients(coarse.unpack(res_c.x), coarse.basis, problem.basis)
        return n_total.add(newton_at(problem, omega, A.ravel(), options)), n_total
    P = problem.forcing
    if not np.any(P):
        return None, n_total
    fp = _ForcingProblem(problem, omega)
    s0 = FORCING_HOMOTOPY_START
    lin = problem.linear_solution(omega)
    first = n_total.add(newton_at(_Shifted(fp, s0), omega, s0 * lin, options))
    if not first.success:
        return None, n_total
    amp = max(float(np.max(np.abs(lin))), 1e-12)
    cont_opts = PseudoArclength(ds=0.05, ds_min=1e-6, ds_max=0.2, theta=1.0, x_scale=amp, max_halvings=10,
                                newton=dataclasses.replace(options, max_iter=min(options.max_iter, 12)))
    try:
        cont = Continuation(fp, first.x, s0, arclength=cont_opts, direction=1, lam_bounds=(0.0, 1.0),
                            max_points=_RAMP_POINTS, correct_start=False)
    except (ValueError, np.linalg.LinAlgError):
        return None, n_total
    while cont.status == ContinuationStatus.RUNNING:
        cont.step()
    br = n_total.add_branch(cont.branch())
    if br.n_points < 2 or abs(br.lam[-1] - 1.0) > 1e-10:
        return None, n_total
    res = n_total.add(newton_at(problem, omega, br.x[-1], options))
    return res, n_total


class _Shifted:
    """The problem at forcing fraction ``s`` (``residual_scale`` 1: the residual is scaled already)."""

    residual_scale = 1.0

    def __init__(self, fp, s):
        self.fp, self.s = fp, s

    def residual(self, x, omega):
        return self.fp.residual(x, self.s)

    def jacobian(self, x, omega):
        return self.fp.jacobian(x, self.s)


def solve(system, omega, basis=None, *, x0=None, newton=None, condense=False, throw=False):
    """Periodic steady state of ``system`` at one excitation frequency by harmonic balance.

    Parameters
    ----------
    system : System
    omega : float
        Excitation frequency ``Ω > 0``.
    basis : FourierBasis, optional
        Default ``FourierBasis(DEFAULT_N_HARMONICS)`` (20).
    x0 : array_like, shape (n_dof, n_coef), or Solution, optional
        Start; default the linear response (from :data:`COARSE_START_HARMONICS` harmonics on, the
        solution on a quarter of the harmonics, whose Newton steps ``n_iter`` includes).  A
        Solution on another basis is resampled (an unconverged one: its ``last_iterate``).
        Without ``x0`` the cold start climbs the ladder of a sweep's first point (direct Newton,
        the laws' regularisation homotopy, the retry ladder) and, should that fail, ramps the
        forcing in from 2 % by continuation in its amplitude (through folds) to the full load:
        the state connected to the small-forcing response (all its Newton steps in ``n_iter``).
    newton : Newton, optional
        Solver options; the residual is measured relative to the forcing amplitude.
    condense : bool
        Solve on the nonlinear coordinates only (:class:`~hbcore.CondensedProblem`: the linear
        DOFs eliminated per harmonic) and recover all DOFs; pays off for large linear parts.
    throw : bool
        Raise :class:`~hbcore.ConvergenceError` when the solve fails.

    Returns
    -------
    Solution
        Check ``success``: an unconverged result is returned as such, with its status,
        message and residual history.

    Examples
    --------
    >>> import hbcore
    >>> sys = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 1.0}})
    >>> sol = hbcore.solve(sys, 1.0, hbcore.FourierBasis(3))
    >>> round(sol.amplitudes[1], 12)
    10.0
    """
    _check_system(system)
    omega = _validate.frequency("omega", omega)
    basis = _basis(basis)
    opts = default_newton(newton)
    condense = _validate.flag("condense", condense)
    throw = _validate.flag("throw", throw)
    t0 = time.perf_counter()
    with single_threaded_blas():
        problem = _make_problem(system, basis, condense)
        start, n_start = _start(problem, omega, x0, opts)
        solver = PointSolver(problem, opts)
        # the cold linear start is solved as a sweep's first point (hbcore.sweep, "Cold start")
        if x0 is None and not _coarse_start(problem, x0):
            res, work, _ = solver.cold(omega, start)
        else:
            res, work, _ = solver.point(omega, [start])
        if x0 is None and not res.success and res.status.name != "SINGULAR":
            # the last rung of a cold start: the forcing ramped in by continuation (a softening
            # spring's linear start falls beyond its escape amplitude; the ramp stays on the state)
            ramp, w = _forcing_homotopy(problem, omega, opts, _coarse_problem(problem, "auto"))
            work.add(w)
            if ramp is not None and ramp.success:
                res = ramp
        work.add(n_start)
    sol = to_solution(problem, omega, res, work, time.perf_counter() - t0)
    if res.status.name == "SINGULAR":
        sol = _stuck_or(sol, problem, omega, t0)
    if throw and not sol.success:
        raise ConvergenceError(f"harmonic balance did not converge at Ω={omega}: {sol.message}", sol)
    return sol


#: From this many harmonics ``frequency_response(multilevel='auto')`` runs the multilevel predictor
#: on a quarter of the harmonics: measured 0.84-1.02x at Nh = 100, 1.1-1.3x at 200, 2.1-2.8x at 500
#: on the exact-friction windows of benchmarks/bench_core.py --high (docs/benchmarks.md, section 5).
MULTILEVEL_HARMONICS = 128


def _coarse_problem(problem, multilevel):
    """The coarse problem of the multilevel predictor, or ``None`` (see :func:`frequency_response`)."""
    nh = problem.basis.n_harmonics
    if multilevel == "auto":
        n_coarse = nh // 4 if nh >= MULTILEVEL_HARMONICS else None
    elif multilevel is True:
        n_coarse = max(nh // 4, 1)
    elif multilevel is False or multilevel is None:
        n_coarse = None
    elif isinstance(multilevel, (int, np.integer)) and 1 <= multilevel < nh:
        n_coarse = int(multilevel)
    else:
        raise ArgumentError(f"`multilevel` must be 'auto', True, False or a harmonic count 1 <= n < {nh} "
                            f"(the basis has {nh}), got {multilevel!r}.")
    if n_coarse is None or type(problem) not in _coarse_types():
        return None
    try:
        with single_threaded_blas():
            return type(problem)(problem.system, problem.basis.with_harmonics(n_coarse))
    except DeclarationError as exc:  # e.g. a forcing harmonic above the coarse basis
        if multilevel == "auto":
            logger.debug("frequency_response: no multilevel predictor (%s)", exc)
            return None
        raise ArgumentError(f"`multilevel` = {multilevel!r}: the coarse problem on {n_coarse} harmonics "
                            f"cannot be built: {exc}") from exc


def frequency_response(system, omegas, basis=None, *, x0=None, newton=None, predictor="secant",
                       folds="follow", multilevel="auto", condense=False, throw=False, progress=False,
                       callback=None):
    """Frequency response by a warm-started sweep over ``omegas`` that follows the curve through folds.

    One state per frequency, the one a quasi-static sweep in the order of ``omegas`` settles on:
    on a folded curve it stays on its branch up to the fold, then lands on the part of the curve
    that exists beyond it (the hysteresis jump); the folds passed are located and reported in
    ``special_points``.  Every branch with its stability: :func:`hbcore.steady_states`.

    Parameters
    ----------
    system : System
    omegas : array_like, shape (m,)
        Frequencies, in the order they are swept (increasing, decreasing or any order; the
        warm start follows it).
    basis : FourierBasis, optional
    x0 : array_like or Solution, optional
        Start of the first point (default as in :func:`solve`).
    newton : Newton, optional
    predictor : {'secant', 'none'}
        Secant extrapolation from the last two converged points, or the last point as is.
    folds : {'follow', 'ignore'}
        ``'follow'``: a point that fails, or converges farther from its prediction than the
        prediction moved (a suspected jump), is reached by pseudo-arclength continuation from
        the last converged point through the folds on the way (:mod:`hbcore.sweep`).
        ``'ignore'``: the plain sweep with its retry ladder only.
    multilevel : {'auto', True, False} or int
        Multilevel predictor (:mod:`hbcore.sweep`): every point is also solved on a coarse basis
        (``True``: a quarter of the harmonics; an int: that many), and the fine Newton starts
        from the previous fine solution plus the change of the coarse one.  ``'auto'`` (default):
        on from :data:`MULTILEVEL_HARMONICS` (128) harmonics, where it saves fine steps and time
        (exact friction, the 8 windows of docs/benchmarks.md: at Nh = 200 fine steps 5.2 -> 3.6
        a point, 1.1-1.3x faster; at Nh = 500 12.9 -> 5.2, 2.1-2.8x); off below (neutral to
        slightly slower at Nh = 100: 0.84-1.02x).  The coarse Newton steps are counted in ``iterations`` and,
        separately, in ``coarse_iterations``.
    condense : bool
        Sweep the condensed problem (nonlinear coordinates only), see :func:`solve`.
    throw : bool
        Raise :class:`~hbcore.ConvergenceError` if any point fails.
    progress : bool, None or callable
        A progress bar on stderr (``None``: only on a terminal), or ``progress(done, total)``.
    callback : callable ``callback(i, solution)``, optional

    Returns
    -------
    FrequencyResponse
        Points that did not converge are NaN in ``coefficients`` (so in every measure), their
        last iterates are in ``raw_coefficients``; one summary warning names them and the fix.

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> duffing = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
    ...                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    >>> fr = hbcore.frequency_response(duffing, np.linspace(0.5, 2.5, 81), hbcore.FourierBasis(9))
    >>> bool(fr.success), [round(p.value, 4) for p in fr.folds]
    (True, [1.8178, 1.1276])
    """
    _check_system(system)
    omegas = _validate.frequencies("omegas", omegas)
    check_sweep_options(predictor, folds)
    basis = _basis(basis)
    opts = default_newton(newton)
    condense = _validate.flag("condense", condense)
    throw = _validate.flag("throw", throw)
    progress = _validate.progress("progress", progress)
    callback = _validate.optional_callable("callback", callback, "callback(i, solution)")
    with single_threaded_blas():
        problem = _make_problem(system, basis, condense)
    fr = sweep_problem(problem, omegas, x0=x0, options=opts, predictor=predictor, folds=folds,
                       multilevel=multilevel, progress=progress, callback=callback)
    if throw and not fr.success:
        raise ConvergenceError(f"frequency_response: {fr.message}", fr)
    return fr


def sweep_problem_for(system, basis):
    """The problem :func:`frequency_response` sweeps (``condense=False``): ``system`` and ``basis``
    checked as there, built with single-threaded BLAS; for :func:`sweep_problem`."""
    _check_system(system)
    basis = _basis(basis)
    with single_threaded_blas():
        return _make_problem(system, basis, False)


def sweep_problem(problem, omegas, *, x0, options, predictor, folds, multilevel, progress, callback,
                  substeps=True):
    """:func:`frequency_response` on a problem built already (the caller's arguments validated).

    A caller that sweeps one system on one basis several times (:func:`hbcore.steady_states`:
    up and down) builds its problem once: a sweep leaves nothing behind in the problem but its
    evaluation caches, which hold values, not state (the same sweep gives the same points on a
    fresh problem and on a used one, bit for bit).  ``substeps``: the retry ladder's sub-steps
    between the last converged frequency and the point (:class:`~hbcore.analysis.sweep.PointSolver`);
    ``False`` sends a point the warm starts cannot reach to the fold crossing at once.
    """
    opts = options
    # the curve keeps every point's coefficients (converged and raw) and its measures
    _memory.require(omegas.size * (2 * problem.n_dof * problem.n_coef + 8 * problem.n_dof + 16) * 8.0,
                    f"`omegas` of {omegas.size} frequencies on {problem.n_dof} DOFs × {problem.n_coef} coefficients",
                    "sweep fewer frequencies at a time (a map of rows, or several sweeps).")
    coarse = _coarse_problem(problem, multilevel)
    cold = []  # (Ω, the work of its coarse start) of every cold start the sweep asked for

    def x0_guess(om):
        x, n = _start(problem, om, x0, opts)
        cold.append((om, n))
        return x

    # a cold linear start is solved by the regularisation homotopy (hbcore.sweep, "Cold start");
    # a start the caller gave, or the padded coarse solution, is used as it is
    fr = sweep(problem, omegas, x0_guess=x0_guess, options=opts,
               predictor=predictor, folds=folds, progress=progress, callback=callback, coarse=coarse,
               cold_homotopy=x0 is None and not _coarse_start(problem, x0), ramp=_forcing_homotopy,
               substeps=substeps)
    for om, w in cold:  # the coarse-start work belongs to the point it started
        i = np.flatnonzero(omegas == om)[0]
        fr.iterations[i] += w.n_iter
        fr.n_fev[i] += w.n_fev
        fr.n_jev[i] += w.n_jev
    return fr
