"""Layer: analysis.  Accuracy control: a-posteriori truncation-error estimates and an adaptive harmonic count.

Estimate
--------
The truncation error of a harmonic-balance RMS is estimated from the same problem solved on
coarser bases.  With ``r_H`` the RMS at ``H`` harmonics and ``H/2``, ``H/4`` the coarser levels,

.. math::

    \\hat e_H = s \\cdot \\max\\big(|r_H - r_{H/2}|,\\; \\tfrac12 |r_{H/2} - r_{H/4}|\\big),

a Richardson estimate for an error that decays at least like ``1/H`` (``e_H ≈ |r_H − r_{H/2}|``
when ``e ∝ 1/H``), taken as an envelope over two level pairs because non-smooth laws (Coulomb
friction, stick-slip) converge algebraically *and* non-monotonically: one pair may agree by
accident while the error is still large.  ``s = 3`` is a safety factor.  Calibration against the
exact event-driven stick-slip oracle (constant loads 0.1/0.3/0.6 and PWM α = 0.8 at 0.6,
Ω = 0.3…1.8, exact DLFT friction, Nh = 25/50/100): the estimate is at least 0.57× and typically
2-5× the true error (``tests/test_accuracy.py`` asserts the bound on a subset; the numbers are
in ``docs/accuracy.md``).  Smooth laws converge exponentially and the estimate is then very
conservative.  The coarse solves cost about 1/4 + 1/16 of the fine one (LU cost ∝ H³) plus
their Newton steps, warm-started from the truncated fine solution.

Adaptive harmonic count
-----------------------
:func:`solve_adaptive` and :func:`adaptive_response` climb the ladder ``n_min, 2·n_min, …,
n_max`` per frequency point and stop at the first level whose estimate is below
``rtol·|rms|``: easy points (light friction, pure slip) stop at a few harmonics, stick-slip
points climb further.
"""

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .. import _validate
from .._threads import single_threaded_blas
from .response import frequency_response, resample_coefficients, solve
from ..fourier import FourierBasis
from ..newton import Newton
from ..orbit.harmonic import HBProblem
from ..results import FrequencyResponse, Solution, iterate, register_estimator
from ..errors import ArgumentTypeError
from ..status import Outcome
from ..continuation.march import March, PointRecord
from .sweep import PointSolver

__all__ = [
    "ErrorEstimate",
    "estimate_error",
    "estimate_errors",
    "AdaptiveSolution",
    "AdaptiveResponse",
    "solve_adaptive",
    "adaptive_response",
    "SAFETY",
]

logger = logging.getLogger(__name__)

#: Safety factor ``s`` of the estimate (module docstring).  3, not the first calibration's 2:
#: on a wider case set checked against exact orbits (``benchmarks/calibrate_refine_accuracy.py``)
#: ``s = 2`` fell to 0.49x the true error; ``s = 3`` keeps every ratio >= 0.73.
SAFETY = 3.0


def _envelope(r_fine, r_half, r_quarter, safety):
    """The estimate of the module docstring from the RMS at H, H/2 and H/4 (arrays allowed)."""
    d2 = np.abs(np.asarray(r_fine) - np.asarray(r_half))
    if r_quarter is None:
        return safety * d2
    d1 = np.abs(np.asarray(r_half) - np.asarray(r_quarter))
    return safety * np.maximum(d2, 0.5 * d1)


def _levels(n_harmonics):
    return [n for n in (n_harmonics // 2, n_harmonics // 4) if n >= 1]


@dataclass(frozen=True)
class ErrorEstimate(Outcome):
    """An a-posteriori estimate of the truncation error of ``rms``.

    Attributes
    ----------
    value : float or ndarray
        Estimated absolute error of ``rms`` (per point for a sweep).
    relative : float or ndarray
        ``value / |rms|``.
    rms : float or ndarray
        The RMS being assessed.
    levels : tuple of int
        Harmonic counts used, finest first.
    level_rms : tuple
        RMS at every level (floats, or arrays for a sweep).
    success : bool
        ``False`` when a coarse solve failed or the basis was too small (then ``value`` is
        ``inf`` where it could not be formed: never a silent small number).
    status : Status
        ``OK``, ``COARSE_FAILED`` or ``TOO_FEW_HARMONICS`` (:class:`~hbcore.Status`).
    message : str
    time : float
        Wall time of the coarse solves (s).
    """

    value: object
    relative: object
    rms: object
    levels: tuple
    level_rms: tuple = field(repr=False)
    success: bool = True
    # status (a PointStatus), message, time: Outcome


def estimate_error(solution, *, safety=SAFETY, newton=None):
    """Estimate the truncation error of ``solution.rms`` by re-solving at ``Nh/2`` and ``Nh/4``.

    Parameters
    ----------
    solution : Solution
        A converged 1-DOF or multi-DOF solution that carries its problem (as returned by
        :func:`hbcore.solve`).
    safety : float
        Safety factor ``s`` (default :data:`SAFETY`).
    newton : Newton, optional
        Options of the coarse solves.

    Returns
    -------
    ErrorEstimate
    """

    safety = _validate.finite_float("safety", safety, minimum=0.0, strict_minimum=True)
    if not isinstance(solution, Solution):
        raise ArgumentTypeError(f"`solution` must be an hbcore.Solution (estimate_errors takes a "
                                f"FrequencyResponse), got {type(solution).__name__}.")
    if getattr(solution, "problem", None) is None:
        raise ValueError("`solution` carries no problem (system); re-solve it with hbcore.solve.")
    t0 = time.perf_counter()
    basis = solution.basis
    system = solution.problem.system
    rms = np.asarray(solution.rms, dtype=float)
    if not solution.success:
        return ErrorEstimate(np.inf * np.ones_like(rms), np.inf * np.ones_like(rms), rms, (basis.n_harmonics,),
                             (rms,), False, status="COARSE_FAILED", message="the solution itself did not converge")
    levels = _levels(basis.n_harmonics)
    if not levels:
        return ErrorEstimate(np.inf * np.ones_like(rms), np.inf * np.ones_like(rms), rms, (basis.n_harmonics,),
                             (rms,), False, status="TOO_FEW_HARMONICS",
                             message="Nh = 1 has no coarser level to compare with; use Nh >= 2",
                             time=time.perf_counter() - t0)
    level_rms = [rms]
    x0 = solution
    ok = True
    for n in levels:
        sol = solve(system, solution.omega, basis.with_harmonics(n), x0=x0, newton=newton)
        if not sol.success:
            ok = False
            break
        level_rms.append(np.asarray(sol.rms, dtype=float))
        x0 = sol
    r_q = level_rms[2] if len(level_rms) > 2 else None
    if not ok or len(level_rms) < 2:
        val = np.inf * np.ones_like(rms)
        status, msg = "COARSE_FAILED", f"the coarse solve at Nh = {n} did not converge; no estimate"
    else:
        val = _envelope(rms, level_rms[1], r_q, safety)
        status, msg = "OK", "estimate from Nh, Nh/2" + (", Nh/4" if r_q is not None else "")
    rel = val / np.maximum(np.abs(rms), np.finfo(float).tiny)
    return ErrorEstimate(_scalar(val), _scalar(rel), _scalar(rms),
                         (basis.n_harmonics,) + tuple(levels[:len(level_rms) - 1]),
                         tuple(_scalar(r) for r in level_rms), status == "OK", status=status, message=msg,
                         time=time.perf_counter() - t0)


def estimate_errors(response, *, safety=SAFETY, newton=None):
    """Per-point truncation-error estimates of a :class:`~hbcore.FrequencyResponse`.

    Two extra sweeps at ``Nh/2`` and ``Nh/4`` over the same frequencies (each point started
    from the truncated fine solution).  Points whose coarse solve failed get ``inf``.

    Returns
    -------
    ErrorEstimate
        ``value``, ``relative`` and ``rms`` of shape (m,) (for ``n_dof > 1``: of the largest
        RMS over the DOFs).
    """

    safety = _validate.finite_float("safety", safety, minimum=0.0, strict_minimum=True)
    if not isinstance(response, FrequencyResponse):
        raise ArgumentTypeError(f"`response` must be an hbcore.FrequencyResponse (estimate_error takes a "
                                f"Solution), got {type(response).__name__}.")
    if getattr(response, "problem", None) is None:
        raise ValueError("`response` carries no problem (system); maps drop it, re-run the row with "
                         "hbcore.frequency_response to estimate its error.")
    t0 = time.perf_counter()
    basis = response.basis
    system = response.problem.system
    rms = np.asarray(response.rms, dtype=float)
    if rms.ndim > 1:  # several DOFs: assess the largest RMS of each point
        rms = np.max(np.abs(rms), axis=-1)
    levels = _levels(basis.n_harmonics)
    level_rms = [rms]
    ok = response.converged.copy()

    opts = newton if newton is not None else Newton()
    with single_threaded_blas():
        for n in levels:
            r = np.full_like(rms, np.nan)
            solver = PointSolver(HBProblem(system, basis.with_harmonics(n)), opts)
            for i in range(response.n_points):
                if not ok[i]:
                    continue
                res, _, _ = solver.point(response.omega[i], [_resampled(response, i, n)])
                ok[i] &= bool(res.success)
                r[i] = float(np.max(solver.problem.basis.rms(solver.problem.unpack(res.x))))
            level_rms.append(r)
    if not levels:
        val = np.full_like(rms, np.inf)
        status, msg = "TOO_FEW_HARMONICS", "Nh = 1 has no coarser level"
    else:
        val = _envelope(rms, level_rms[1], level_rms[2] if len(levels) > 1 else None, safety)
        val = np.where(ok, val, np.inf)
        n_bad = int((~ok).sum())
        status = "OK" if n_bad == 0 else "COARSE_FAILED"
        msg = "estimate from Nh, Nh/2, Nh/4" if n_bad == 0 else f"{n_bad} points have no estimate (inf)"
    rel = val / np.maximum(np.abs(rms), np.finfo(float).tiny)
    return ErrorEstimate(val, rel, rms, (basis.n_harmonics,) + tuple(levels), tuple(level_rms),
                         status == "OK", status=status, message=msg, time=time.perf_counter() - t0)


def _resampled(response, i, n):

    target = response.basis.with_harmonics(n)
    return resample_coefficients(response.coefficients[i], response.basis, target).ravel()


def _scalar(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 or x.shape == (1,) else x


# --------------------------------------------------------------------------------------------
# adaptive harmonic count
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AdaptiveSolution(Outcome):
    """Result of :func:`solve_adaptive`.

    Attributes
    ----------
    solution : Solution
        The solution at the finest level reached.
    estimate : float
        Estimated absolute RMS error of ``solution`` (``inf`` if fewer than two levels converged).
    n_harmonics : int
    ladder : tuple of int
        Levels solved.
    ladder_rms : tuple of float
    success : bool
        ``True`` when the estimate met the tolerance (and every level converged).
    status : str
        ``'CONVERGED'``, ``'TOLERANCE_NOT_MET'`` (``n_max`` reached) or ``'FAILED'`` (a solve failed).
    message : str
    time : float
    """

    solution: object
    estimate: float
    n_harmonics: int
    ladder: tuple
    ladder_rms: tuple
    success: bool
    # status (a PointStatus), message, time: Outcome

    @property
    def rms(self):
        return self.solution.rms


def _ladder(n_min, n_max):
    n_min = _validate.positive_int("n_min", n_min)
    n_max = _validate.positive_int("n_max", n_max)
    if n_max < n_min:
        raise ValueError(f"`n_max` must be >= `n_min` = {n_min}, got {n_max}.")
    out = [n_min]
    while out[-1] * 2 <= n_max:
        out.append(out[-1] * 2)
    if out[-1] != n_max:
        out.append(n_max)
    return out


def _check_adaptive(rtol, safety, subharmonic):
    _validate.finite_float("rtol", rtol, minimum=0.0, strict_minimum=True)
    _validate.finite_float("safety", safety, minimum=0.0, strict_minimum=True)
    _validate.positive_int("subharmonic", subharmonic)


def _estimate_ladder(rms_list, safety):
    # Three levels at least: two levels can agree by accident on a non-smooth law.
    if len(rms_list) < 3:
        return np.inf
    return float(np.max(_envelope(rms_list[-1], rms_list[-2], rms_list[-3], safety)))


def solve_adaptive(system, omega, *, rtol=1e-3, n_min=4, n_max=256, subharmonic=1, safety=SAFETY,
                   newton=None, x0=None):
    """Solve at the smallest harmonic count on ``n_min·2^k`` whose error estimate is below ``rtol``.

    Parameters
    ----------
    system : System
    omega : float
    rtol : float
        Target relative RMS error (estimate ``<= rtol·|rms|``).
    n_min, n_max : int
        Ladder ends; ``n_max`` is always the last level tried.
    subharmonic : int
    safety : float
    newton : Newton, optional
    x0 : Solution or array_like, optional
        Start of the first level.

    Returns
    -------
    AdaptiveSolution
    """

    _check_adaptive(rtol, safety, subharmonic)
    ladder = _ladder(n_min, n_max)
    t0 = time.perf_counter()
    rms_list, done = [], []
    sol = None
    start = x0
    status, msg = "TOLERANCE_NOT_MET", f"the estimate stayed above rtol = {rtol:g} up to n_max = {ladder[-1]}"
    est = np.inf
    for n in ladder:
        sol = solve(system, omega, FourierBasis(n, subharmonic), x0=start, newton=newton)
        if not sol.success:
            status, msg = "FAILED", f"no convergence at Nh = {n} ({sol.status})"
            break
        done.append(n)
        rms_list.append(float(np.max(np.abs(sol.rms))))
        start = sol
        est = _estimate_ladder(rms_list, safety)
        if est <= rtol * max(rms_list[-1], np.finfo(float).tiny):
            status, msg = "CONVERGED", f"estimate {est:.2e} <= rtol·rms at Nh = {n}"
            break
    return AdaptiveSolution(sol, est if status != "FAILED" else np.inf, sol.basis.n_harmonics, tuple(done),
                            tuple(rms_list), status == "CONVERGED", status=status, message=msg,
                            time=time.perf_counter() - t0)


#: An adaptive sweep is a :class:`~hbcore.FrequencyResponse`: every
#: point's solution, zero-padded into the largest basis the sweep used, is the same trigonometric
#: polynomial, so one struct of arrays holds them; the per-point ``n_harmonics`` and ``estimate``
#: are its optional fields.  The old name stays for ``isinstance`` and the docs.
AdaptiveResponse = FrequencyResponse


def adaptive_response(system, omegas, *, rtol=1e-3, n_min=4, n_max=256, subharmonic=1, safety=SAFETY,
                      newton=None, folds="follow"):
    """A warm-started sweep whose harmonic count is chosen per point (see :func:`solve_adaptive`).

    Every level keeps its own compiled problem and its own last converged point, so a level is
    warm-started from the previous frequency at the same level when there is one, else from the
    level below (resampled).  Points that meet the tolerance early never pay for the fine levels.

    The lowest level decides which state each frequency is on: with ``folds='follow'`` (default)
    it is :func:`hbcore.frequency_response` on ``n_min`` harmonics, which follows the curve
    through folds and lands where a quasi-static sweep lands after one (a hysteresis jump); at
    a jump the finer levels drop their warm starts (they lie on the part of the curve the sweep
    left) and start from the level below.  ``folds='ignore'``: every level is a plain
    warm-started sweep, which loses the curve past a fold (its points then fail).

    Returns
    -------
    FrequencyResponse
        (alias :data:`AdaptiveResponse`) on the largest basis the sweep used, every point's
        coefficients zero-padded into it (exact: the same trigonometric polynomial), with the
        per-point ``n_harmonics`` (the level each point stopped at), ``estimate`` (estimated
        absolute error of the largest rms over the DOFs; ``inf`` where a level failed) and
        ``solutions`` (each point's :class:`Solution` on its own basis).  ``converged`` is
        ``True`` where the tolerance was met; ``status`` per point is ``CONVERGED``,
        ``TOLERANCE_NOT_MET`` (an answer that missed ``rtol``: its numbers are kept) or
        ``FAILED`` (a level did not converge: NaN in every measure, the iterate in
        ``raw_coefficients``).
    """

    _check_adaptive(rtol, safety, subharmonic)
    omegas = _validate.frequencies("omegas", omegas)
    _validate.one_of("folds", folds, {"follow", "ignore"})  # the sweep's own check of the same argument
    policy = _LadderPolicy(system, _ladder(n_min, n_max), subharmonic, rtol, safety,
                           newton if newton is not None else Newton(), folds, omegas)
    records = March(omegas, policy, label="adaptive_response", single_threaded=True).run()
    return _adaptive_curve(system, omegas, records, policy)


class _LadderPolicy:
    """One point of an adaptive sweep (the march's policy): the harmonic-count ladder.

    Every level keeps its own compiled problem (``solvers``) and its own last converged point
    (``last``); with ``folds='follow'`` the lowest level is the fold-following sweep ``base``.
    """

    def __init__(self, system, ladder, subharmonic, rtol, safety, opts, folds, omegas):
        self.system, self.ladder, self.subharmonic = system, ladder, subharmonic
        self.rtol, self.safety, self.opts = rtol, safety, opts
        self.solvers, self.last = {}, {}
        self.base = None
        if folds == "follow":
            self.base = frequency_response(system, omegas, FourierBasis(ladder[0], subharmonic), newton=opts,
                                           multilevel=False)
            self.solvers[ladder[0]] = PointSolver(self.base.problem, opts)

    def _level(self, i, om, n, prev, rec):
        """Level ``n`` at ``om``: the point's Solution and the solver unknowns."""
        if n not in self.solvers:
            self.solvers[n] = PointSolver(HBProblem(self.system, FourierBasis(n, self.subharmonic)), self.opts)
        solver, base = self.solvers[n], self.base
        prob = solver.problem
        if base is not None and n == self.ladder[0]:  # the fold-following sweep's state
            if base.jumped[i]:
                self.last.clear()  # the finer levels' last states lie where the sweep left
            sol = dataclasses.replace(base.solution(i), coefficients=base.raw_coefficients[i].copy())
            rec.add_work(sol)  # base.solution(i): the sweep's counters of the point
            rec.retries += int(base.retries[i])
            return sol, sol.coefficients.ravel()
        res, work, n_retry = _ladder_point(solver, om, n, self.last, prev)
        rec.add_work(work)
        rec.retries += n_retry
        sol = Solution(omega=float(om), coefficients=prob.unpack(res.x).copy(), basis=prob.basis,
                       success=bool(res.success), status=res.status.name, message=res.message,
                       n_iter=work.n_iter, n_fev=work.n_fev, n_jev=work.n_jev, residual_norms=res.residual_norms,
                       problem=prob)
        return sol, res.x

    def solve(self, march, i, om):
        rec = PointRecord(value=om, x=None, success=False, status="TOLERANCE_NOT_MET")
        rms_list = []
        prev = None
        e = np.inf
        sol = None
        for n in self.ladder:
            sol, x = self._level(i, om, n, prev, rec)
            if not sol.success:
                rec.status = "FAILED"
                break
            self.last[n] = x.copy()
            prev = sol
            rms_list.append(float(np.max(np.abs(sol.rms))))
            e = _estimate_ladder(rms_list, self.safety)
            if e <= self.rtol * max(rms_list[-1], np.finfo(float).tiny):
                rec.status = "CONVERGED"
                break
        rec.success = rec.status == "CONVERGED"
        rec.data.update(sol=sol, estimate=e if rec.status != "FAILED" else np.inf)
        return rec


def _adaptive_curve(system, omegas, records, policy):
    """The adaptive sweep's FrequencyResponse from its march's records."""
    m, base, ladder = omegas.size, policy.base, policy.ladder
    sols = [r.data["sol"] for r in records]
    status = [r.status for r in records]
    times = np.array([r.time + (base.times[i] if base is not None else 0.0) for i, r in enumerate(records)],
                     dtype=float).reshape(m)
    resid = np.array([s.residual_norm for s in sols], dtype=float).reshape(m)
    nh = np.array([s.basis.n_harmonics for s in sols], dtype=int).reshape(m)
    est = np.array([r.data["estimate"] for r in records], dtype=float).reshape(m)
    conv = np.array([r.success for r in records], dtype=bool).reshape(m)
    iters = np.array([r.n_iter for r in records], dtype=int).reshape(m)
    n_fev = np.array([r.n_fev for r in records], dtype=int).reshape(m)
    n_jev = np.array([r.n_jev for r in records], dtype=int).reshape(m)
    retries = np.array([r.retries for r in records], dtype=int).reshape(m)
    # One basis for the whole sweep: the largest one used; zero-padding a point solved on a
    # smaller one is exact (the same trigonometric polynomial, the same rms by Parseval).
    top = policy.solvers[int(nh.max())].problem if m else HBProblem(system, FourierBasis(ladder[0], policy.subharmonic))
    raw = np.array([resample_coefficients(iterate(s), s.basis, top.basis) for s in sols]).reshape(
        m, top.n_dof, top.n_coef)
    answer = np.array([st != "FAILED" for st in status], dtype=bool)
    coefs = np.where(answer[:, None, None], raw, np.nan)  # a failed level's iterate is no answer: NaN
    for arr in (coefs, raw, conv, nh, est):
        arr.setflags(write=False)
    n_bad = int(m - conv.sum())
    msg = "every point met rtol" if n_bad == 0 else f"{n_bad} of {m} points did not meet rtol or failed (see `status`)"
    sweep = {}
    if base is not None:  # where the lowest level's sweep jumped, and the folds it passed (on its basis)
        sweep = dict(jumped=base.jumped, crossings=base.crossings, special_points=tuple(
            dataclasses.replace(p, coefficients=resample_coefficients(p.coefficients, base.basis, top.basis))
            for p in base.special_points))
        if base.folds:
            msg += "; folds at Ω = " + ", ".join(f"{p.value:.6g}" for p in base.folds) + f" (located at Nh = {ladder[0]})"
    return FrequencyResponse(
        omega=omegas.copy(), coefficients=coefs, basis=top.basis, converged=conv, iterations=iters, residual=resid,
        times=times, retries=retries, status=tuple(status), message=msg, problem=top, raw_coefficients=raw,
        n_harmonics=nh, estimate=est, solutions=tuple(sols), n_fev=n_fev, n_jev=n_jev, **sweep)


def _ladder_point(solver, omega, n, last, prev):
    """Level ``n`` at ``omega``: from the level's last point, else the level below (resampled)."""
    prob = solver.problem
    guesses = []
    if n in last:
        guesses.append(last[n])
    if prev is not None:
        guesses.append(resample_coefficients(prev.coefficients, prev.basis, prob.basis).ravel())
    if not guesses:
        guesses.append(prob.linear_solution(omega))
    return solver.point(omega, guesses)


register_estimator("solution", estimate_error)
register_estimator("response", estimate_errors)
