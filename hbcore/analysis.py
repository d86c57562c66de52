"""The facade users call: ``solve`` one frequency, ``frequency_response`` over many.

It wires the stages together: ``System`` + ``FourierBasis`` -> :class:`~hbcore.residual.HBProblem`
-> :func:`~hbcore.newton.newton` -> :mod:`hbcore.results`.  The sweep needs no continuation:
friction and other damping-like laws do not fold the curve (Section 3 of the paper), so it
marches Ω with a warm start and a secant predictor, and retries a failed point before it reports
it as failed (never as an answer):

1. secant prediction from the last two converged points (or the last point alone);
2. restart from the last converged solution without the predictor;
3. sub-steps: the interval to the last converged frequency is split into 2, then 4 pieces;
4. regularisation homotopy: the elements' regularisation (``Element.homotopy``) is enlarged
   100× and 10× and brought back, each stage warm-starting the next.

Curves that do fold need :mod:`hbcore.continuation`.
"""

import logging
import time

import numpy as np

from . import _validate
from ._progress import ProgressBar
from ._threads import single_threaded_blas
from .errors import ArgumentError, ArgumentTypeError, ConvergenceError
from .fourier import FourierBasis
from .newton import Newton, newton as _newton
from .residual import HBProblem
from .results import FrequencyResponse, Solution
from .system import System

__all__ = ["solve", "frequency_response", "resample_coefficients"]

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
        from .condensation import CondensedProblem

        return CondensedProblem(system, basis)
    return HBProblem(system, basis)


def _full(problem, x, omega):
    """Coefficients on all DOFs, shape (n_dof, n_coef), from the solver's unknowns."""
    if hasattr(problem, "recover"):
        return problem.recover(x, omega)
    return problem.unpack(x).copy()


def _initial(problem, omega, x0):
    if x0 is None:
        return problem.linear_solution(omega)
    if isinstance(x0, Solution):
        x0 = resample_coefficients(x0.coefficients, x0.basis, problem.basis)
    arr = _validate.finite_array("x0", x0)
    if hasattr(problem, "reduce") and arr.size == problem.system.n_dof * problem.n_coef:
        # full coefficients given to a condensed problem: keep the nonlinear coordinates
        return np.asarray(problem.reduce(arr.reshape(problem.system.n_dof, problem.n_coef)), dtype=float).ravel()
    if arr.size != problem.n_unknowns:
        raise ArgumentError(
            f"`x0` must have {problem.n_unknowns} entries (n_dof={problem.n_dof} × n_coef={problem.n_coef}), got shape {arr.shape}."
        )
    return arr.ravel()


def _newton_at(problem, omega, x0, options):
    scale = problem.residual_scale

    def fun(a):
        return problem.residual(a, omega) / scale

    def jac(a):
        return problem.jacobian(a, omega) / scale

    return _newton(fun, x0, jac=jac, options=options)


class _Solver:
    """Point solver with the fall-back ladder of the module docstring (shared by solve and sweeps)."""

    def __init__(self, problem, options):
        self.problem = problem
        self.options = options
        self._homotopy = {}

    def _homotopy_problem(self, factor):
        if factor not in self._homotopy:
            new = [e.homotopy(factor) for e in self.problem.elements]
            if all(n is None for n in new):
                self._homotopy[factor] = None
            else:
                els = [n if n is not None else e for n, e in zip(new, self.problem.elements)]
                self._homotopy[factor] = self.problem.with_elements(els)
        return self._homotopy[factor]

    def point(self, omega, guesses, fallback_omega=None, fallback_x=None):
        """Solve at ``omega`` trying ``guesses`` then the ladder; returns (NewtonResult, n_iter, retries)."""
        total = 0
        best = None
        tries = 0
        for g in guesses:
            res = _newton_at(self.problem, omega, g, self.options)
            total += res.n_iter
            if res.success:
                return res, total, tries
            best = res if best is None or res.residual_norm < best.residual_norm else best
            tries += 1
        if fallback_x is not None and fallback_omega is not None and fallback_omega != omega:
            for n_sub in (2, 4):
                x = fallback_x
                ok = True
                for om in np.linspace(fallback_omega, omega, n_sub + 1)[1:]:
                    res = _newton_at(self.problem, om, x, self.options)
                    total += res.n_iter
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
                res = _newton_at(hp, omega, x, self.options)
                total += res.n_iter
                if res.success:
                    x = res.x
            res = _newton_at(self.problem, omega, x, self.options)
            total += res.n_iter
            tries += 1
            if res.success:
                return res, total, tries
            best = res if res.residual_norm < best.residual_norm else best
        return best, total, tries


def _to_solution(problem, omega, res, n_iter, elapsed):
    return Solution(
        omega=float(omega),
        coefficients=_full(problem, res.x, omega),
        basis=problem.basis,
        success=bool(res.success),
        status=res.status.name,
        message=res.message,
        n_iter=int(n_iter),
        n_fev=res.n_fev,
        n_jev=res.n_jev,
        residual_norms=res.residual_norms,
        time=elapsed,
        problem=problem,
    )


def _stuck_or(sol, problem, omega, t0):
    """A fully stuck orbit (a continuum: singular HB Jacobian) as its defined member, else ``sol``."""
    from .orbit import STUCK_MESSAGE, STUCK_STATUS, stuck_solution

    found = stuck_solution(problem, omega)
    if found is None:
        return sol
    coef, resid = found
    norms = np.append(sol.residual_norms, resid)
    return Solution(omega=sol.omega, coefficients=coef, basis=sol.basis, success=True, status=STUCK_STATUS,
                    message=STUCK_MESSAGE, n_iter=sol.n_iter, n_fev=sol.n_fev, n_jev=sol.n_jev,
                    residual_norms=norms, time=time.perf_counter() - t0, problem=problem)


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
        Start; default the linear response.  A Solution on another basis is resampled.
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
    opts = newton if newton is not None else Newton()
    if not isinstance(opts, Newton):
        raise ArgumentTypeError(f"`newton` must be an hbcore.Newton options object, got {type(opts).__name__}.")
    t0 = time.perf_counter()
    with single_threaded_blas():
        problem = _make_problem(system, basis, condense)
        start = _initial(problem, omega, x0)
        solver = _Solver(problem, opts)
        res, n_iter, _ = solver.point(omega, [start])
    sol = _to_solution(problem, omega, res, n_iter, time.perf_counter() - t0)
    if res.status.name == "SINGULAR":
        sol = _stuck_or(sol, problem, omega, t0)
    if throw and not sol.success:
        raise ConvergenceError(f"harmonic balance did not converge at Ω={omega}: {sol.message}", sol)
    return sol


def frequency_response(system, omegas, basis=None, *, x0=None, newton=None, predictor="secant",
                       condense=False, throw=False, progress=False, callback=None):
    """Frequency response by a warm-started sweep over ``omegas`` (no continuation).

    Parameters
    ----------
    system : System
    omegas : array_like, shape (m,)
        Frequencies, in the order they are swept (increasing, decreasing or any order; the
        warm start follows it).
    basis : FourierBasis, optional
    x0 : array_like or Solution, optional
        Start of the first point.
    newton : Newton, optional
    predictor : {'secant', 'none'}
        Secant extrapolation from the last two converged points, or the last point as is.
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
    """
    _check_system(system)
    omegas = _validate.frequencies("omegas", omegas)
    _validate.one_of("predictor", predictor, {"secant", "none"})
    basis = _basis(basis)
    opts = newton if newton is not None else Newton()
    with single_threaded_blas():
        problem = _make_problem(system, basis, condense)
    solver = _Solver(problem, opts)
    m = omegas.size
    coefs = np.zeros((m, system.n_dof, problem.n_coef))
    conv = np.zeros(m, dtype=bool)
    iters = np.zeros(m, dtype=int)
    resid = np.zeros(m)
    times = np.zeros(m)
    retries = np.zeros(m, dtype=int)
    status = []
    history = []  # (omega, x) of converged points
    with ProgressBar(m, progress, label="frequency_response") as bar, single_threaded_blas():
        for i, om in enumerate(omegas):
            t0 = time.perf_counter()
            guesses = []
            if not history:
                guesses.append(_initial(problem, om, x0))
            else:
                w1, x1 = history[-1]
                if predictor == "secant" and len(history) >= 2:
                    w0, xa = history[-2]
                    if w1 != w0:
                        guesses.append(x1 + (x1 - xa) * (om - w1) / (w1 - w0))
                guesses.append(x1)
            fb_om, fb_x = history[-1] if history else (None, None)
            res, n_it, n_retry = solver.point(om, guesses, fb_om, fb_x)
            times[i] = time.perf_counter() - t0
            coefs[i] = _full(problem, res.x, om)
            conv[i] = res.success
            iters[i] = n_it
            resid[i] = res.residual_norm
            retries[i] = n_retry
            status.append(res.status.name)
            if res.success:
                history.append((om, res.x.copy()))
                history = history[-2:]
            else:
                logger.warning("frequency_response: no convergence at Ω=%g (%s)", om, res.status.name)
            if callback is not None:
                callback(i, _to_solution(problem, om, res, n_it, times[i]))
            bar.update()
    n_fail = int(m - conv.sum())
    message = "all points converged" if n_fail == 0 else f"{n_fail} of {m} points did not converge (see `converged`, `status`)"
    fr = FrequencyResponse(
        omega=omegas.copy(), coefficients=coefs, basis=problem.basis, converged=conv, iterations=iters,
        residual=resid, times=times, retries=retries, status=tuple(status), message=message, problem=problem,
    )
    if throw and n_fail:
        raise ConvergenceError(f"frequency_response: {message}", fr)
    return fr
