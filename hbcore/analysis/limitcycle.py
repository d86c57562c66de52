"""Layer: analysis.  Limit cycles of autonomous systems: harmonic balance with the frequency as an unknown.

For a system without harmonic forcing, ``M q'' + C q' + K q + Σ w f(wᵀq, wᵀq') = p₀``, a
periodic solution of unknown frequency ``ω`` solves the harmonic-balance equations
``R(a, ω) = 0`` of :class:`~hbcore.HBProblem` (n equations) in ``n + 1`` unknowns ``x = (a, ω)``.
Any time shift of a cycle is a cycle too, so one more equation fixes the phase.  The default
**phase condition** is

    a_{d,1}^{sin} = 0:     the sine coefficient of the first harmonic of DOF ``d`` vanishes,

i.e. the time origin is put where ``q_d``'s first harmonic peaks (``phase_dof = d``).  The
**integral phase condition** ``∫₀^{2π} ⟨q_ref'(ψ), q(ψ)⟩ dψ = 0`` (minimal distance to the time
shifts of a reference ``q_ref``) is ``(D a_ref)ᵀ a = 0`` on the coefficients
(:func:`integral_phase`); continuation may use either.  The square system is composed with
:func:`hbcore.constraints.extend`:

    [ R(a, ω) ]          ∂/∂(a, ω) = [ ∂R/∂a   ∂R/∂ω ]
    [ eᵀ a    ] = 0,                 [ eᵀ      0     ].

The equilibrium (``a`` with only a mean) solves ``R = 0`` for *every* ω, so Newton may converge
onto it from a poor guess; :func:`limit_cycle` reports that as status ``'EQUILIBRIUM'``, never as a
cycle.  A system that depends explicitly on time (harmonic forcing, a load ``q(φ)``) is forced:
it is solved by :func:`hbcore.solve` at a given Ω, and :func:`limit_cycle` refuses it.

Floquet multipliers of a cycle (:func:`cycle_stability`) include the trivial multiplier ``1``
(the perturbation along the orbit, ``q*'``); it is reported and left out of the verdict.
"""

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .. import _validate
from .._threads import single_threaded_blas
from .response import DEFAULT_N_HARMONICS, resample_coefficients
from .equilibria import HopfPoint, check_autonomous, find_hopf  # noqa: F401 (re-exported)
from .equilibria import critical_eigenvalue as _critical, equilibrium as _equilibrium  # noqa: F401
from .equilibria import linearisation as _linearisation, parameter_family as _family, static_forces as _static  # noqa: F401
from ..orbit.assembly import element_entries, sampled_forces
from ..orbit.constraints import LinearConstraint, UnknownFrequency, extend
from .branches import ResponseBranch, from_branch
from ..curves import per_dof
from ..errors import DeclarationError
from ..fourier import FourierBasis
from ..newton import Newton, newton as _newton
from ..orbit.family import SystemProblems
from ..orbit.harmonic import HBProblem
from ..results import ResponseSpecialPoint, Solution, iterate
from ..system import System

__all__ = [
    "CycleBranch",
    "CycleProblem",
    "CycleStability",
    "continue_limit_cycle",
    "cycle_stability",
    "find_hopf",
    "HopfPoint",
    "hopf_cycle",
    "integral_phase",
    "limit_cycle",
    "sine_phase",
]

logger = logging.getLogger(__name__)


def _shift_phase(A, theta):
    """Coefficients of ``q(ψ + nθ)`` per harmonic ``n``: the time shift by ``θ/ω``."""
    A = np.array(A, dtype=float, copy=True)
    H = (A.shape[-1] - 1) // 2
    n = np.arange(1, H + 1)
    c, s = np.cos(n * theta), np.sin(n * theta)
    sn, cn = A[..., 1::2].copy(), A[..., 2::2].copy()
    A[..., 1::2] = sn * c - cn * s
    A[..., 2::2] = sn * s + cn * c
    return A


class CycleProblem(UnknownFrequency):
    """``R(a, ω; λ)`` over ``x = (a, ω)``: n equations, n + 1 unknowns (constraints protocol).

    The harmonic-balance problem with its frequency among the unknowns,
    :class:`hbcore.orbit.constraints.UnknownFrequency`, for a parameter spelt as
    :func:`limit_cycle` takes it.

    Parameters
    ----------
    system : System
        The system (at the start value of λ when ``parameter`` is given).
    basis : FourierBasis
    parameter : None, str or callable, optional
        What λ is: nothing (``None``), a parameter name of the nonlinearities, or a callable
        ``λ -> System``.  ``∂R/∂λ`` is a central difference (step ``1e-6·max(1, |λ|)``).
    """

    def __init__(self, system, basis, parameter=None):
        systems = _family(system, parameter)
        base = HBProblem(system, basis)
        # the problems at λ built on the structure of the last one (SystemProblems)
        family = None if systems is None else SystemProblems(systems, base.basis, size=8, template=base)
        super().__init__(base, family)
        self.parameter = parameter

    #: The :class:`HBProblem` at λ (old spelling of :meth:`at`).
    problem_at = UnknownFrequency.at

    def __repr__(self):
        return f"<CycleProblem {self.system!r}, {self.n_unknowns} unknowns (a, ω)>"


def sine_phase(problem, dof=0):
    """The phase condition ``a_{dof,1}^{sin} = 0`` over ``x = (a, ω)`` of a :class:`CycleProblem`."""
    dof = _validate.positive_int("phase_dof", dof, minimum=0)
    if dof >= problem.n_dof:
        raise ValueError(f"`phase_dof` must be < n_dof = {problem.n_dof}, got {dof}.")
    row = np.zeros(problem.n_unknowns)
    row[dof * problem.n_coef + 1] = 1.0
    return LinearConstraint(row, name=f"phase: sin1 of dof {dof}")


def integral_phase(problem, reference):
    """The integral phase condition ``(D a_ref)ᵀ a = 0`` against coefficients ``reference``."""
    ref = np.asarray(reference, dtype=float).reshape(problem.n_dof, problem.n_coef)
    d = problem.basis.differentiate(ref)
    nrm = float(np.linalg.norm(d))
    if nrm == 0.0:
        raise ValueError("`reference` of the integral phase condition has no harmonic content.")
    return LinearConstraint(np.append(d.ravel() / nrm, 0.0), name="phase: integral")


def _initial(problem, system, x0, amplitude, dof):
    if x0 is None:
        A = np.zeros((problem.n_dof, problem.n_coef))
        const = system.forcing["const"]
        if np.any(const):
            A[:, 0] = np.linalg.lstsq(np.asarray(system.dense().stiffness), const, rcond=None)[0]
        A[dof, 2] = amplitude
        return A
    if isinstance(x0, Solution):
        return resample_coefficients(iterate(x0), x0.basis, problem.basis)
    arr = _validate.finite_array("x0", x0)
    if arr.size != problem.n_unknowns - 1:
        raise ValueError(
            f"`x0` must have {problem.n_unknowns - 1} entries (n_dof={problem.n_dof} × n_coef={problem.n_coef}), "
            f"got shape {arr.shape}."
        )
    return arr.reshape(problem.n_dof, problem.n_coef)


def _ac_size(A):
    return float(np.max(np.sqrt(0.5 * np.sum(np.asarray(A)[:, 1:] ** 2, axis=-1))))


def limit_cycle(system, omega, basis=None, *, x0=None, amplitude=None, phase_dof=0, newton=None,
                zero_tol=1e-6):
    """The limit cycle of an autonomous ``system`` near frequency ``omega``.

    Parameters
    ----------
    system : System
        Without harmonic forcing (``forcing=None``; a constant load is allowed) and with
        time-invariant laws (see the module docstring).
    omega : float
        Guess of the cycle's angular frequency (``> 0``).
    basis : FourierBasis, optional
        ``subharmonic`` must be 1 (the unknown ω is the fundamental).  Default ``Nh = 20``.
    x0 : Solution or array_like, shape (n_dof, n_coef), optional
        Start coefficients.  The start is shifted in time to satisfy the phase condition.
    amplitude : float, optional
        Start from ``amplitude·cos(ωτ)`` on ``phase_dof`` (plus the static deflection under a
        constant load).  Without ``amplitude`` and ``x0`` the start is found: where the
        equilibrium is an unstable focus, a short time integration from it along the focus'
        eigenvector settles onto the cycle (its last period and frequency are the start); then
        an amplitude ladder (:data:`AMPLITUDE_LADDER`) along the focus' direction at ``omega``.
        The first start that converges to a cycle is kept (``message`` names it; ``n_iter``
        counts every start's steps); if every start falls onto the equilibrium, status
        ``'EQUILIBRIUM'``.
    phase_dof : int
        DOF whose first-harmonic sine coefficient is fixed to zero (the phase condition).
    newton : Newton, optional
        Options of the corrector (default ``Newton(ftol=1e-12, max_iter=60)``).
    zero_tol : float
        A result whose largest AC rms is below this is the equilibrium, reported with status
        ``'EQUILIBRIUM'`` and ``success=False``.

    Returns
    -------
    Solution
        ``omega`` is the frequency found; ``status`` the Newton status name, or
        ``'EQUILIBRIUM'`` / ``'NEGATIVE_FREQUENCY'``; ``residual_norms`` the history of the
        extended system (equations and phase condition).

    Raises
    ------
    DeclarationError
        ``system`` is forced (harmonic forcing or time-varying laws).

    Examples
    --------
    >>> import hbcore
    >>> vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
    ...                     nonlinearities=[hbcore.Nonlinearity("x**2*v")])
    >>> sol = hbcore.limit_cycle(vdp, 1.0, hbcore.FourierBasis(25), amplitude=2.0)
    >>> round(sol.period, 6)
    6.663287
    """
    check_autonomous(system)
    omega = _validate.frequency("omega", omega)
    if amplitude is not None:
        amplitude = _validate.finite_float("amplitude", amplitude, minimum=0.0, strict_minimum=True)
    zero_tol = _validate.finite_float("zero_tol", zero_tol, minimum=0.0)
    basis = FourierBasis(DEFAULT_N_HARMONICS) if basis is None else basis
    if not isinstance(basis, FourierBasis):
        raise TypeError(f"`basis` must be an hbcore.FourierBasis or None, got {type(basis).__name__}.")
    if basis.subharmonic != 1:
        raise ValueError(
            f"`basis.subharmonic` must be 1 for a limit cycle (the unknown ω is its fundamental), got {basis.subharmonic}."
        )
    opts = Newton(ftol=1e-12, max_iter=60) if newton is None else newton
    if not isinstance(opts, Newton):
        raise TypeError(f"`newton` must be an hbcore.Newton, got {opts!r}.")
    t0 = time.perf_counter()
    cp = CycleProblem(system, basis)
    phase = sine_phase(cp, phase_dof)
    ext = extend(cp, phase)
    fun, jac = ext.at(None)
    if x0 is not None or amplitude is not None:
        A = _initial(cp, system, x0, 1.0 if amplitude is None else amplitude, phase_dof)
        s1, c1 = A[phase_dof, 1], A[phase_dof, 2]
        if np.hypot(s1, c1) == 0.0:
            raise ValueError(
                f"`x0` has no first harmonic on `phase_dof` = {phase_dof}: the phase condition needs one "
                "(choose another phase_dof)."
            )
        starts, auto = [(A, omega, "the given start")], False
    else:
        starts, auto = _automatic_starts(system, cp, omega, phase_dof, opts), True
    tried, work = [], [0, 0, 0]
    out = None
    for A, om0, label in starts:
        out = _cycle_from(fun, jac, cp, A, om0, opts, zero_tol, phase_dof)
        res = out[0]
        work = [work[0] + res.n_iter, work[1] + res.n_fev, work[2] + res.n_jev]
        tried.append(f"{label}: {out[1]}")
        if out[3]:
            break
    res, status, message, success, coef, om = out
    if auto and not success:
        if any(t.endswith(": EQUILIBRIUM") for t in tried):
            status = "EQUILIBRIUM"
            message = ("no limit cycle found: every start fell onto the equilibrium or failed (" + "; ".join(tried)
                       + "). The equilibrium may be the steady state; try an `amplitude`, an `x0`, another `omega`, or "
                       "a parameter where the equilibrium is unstable.")
        else:
            message = "no limit cycle found from the automatic starts (" + "; ".join(tried) + f"): {message}"
    elif auto:
        message = f"{message} (start: {tried[-1].rsplit(':', 1)[0]})"
    logger.debug("limit_cycle: %s, ω = %.12g, |R| = %.2e", status, om, res.residual_norm)
    if not success:  # the cycle's ω is an unknown: a failed solve did not earn it
        message += f" (the last iterate's ω = {om:.6g})"
    return Solution(
        omega=om if success else float("nan"),
        coefficients=coef,
        basis=cp.basis,
        success=bool(success),
        status=status,
        message=message,
        n_iter=work[0],
        n_fev=work[1],
        n_jev=work[2],
        residual_norms=res.residual_norms,
        time=time.perf_counter() - t0,
        problem=cp.base,
    )


#: Amplitudes of the automatic start's ladder (times the equilibrium's scale, at least 1), tried
#: in this order after the start from a time integration of the unstable focus.
AMPLITUDE_LADDER = (1.0, 2.0, 4.0, 0.5, 8.0)


def _automatic_starts(system, cp, omega, phase_dof, opts):
    """The starts of :func:`limit_cycle` without ``amplitude`` or ``x0``, lazily, best first:
    ``(A, ω, label)``.

    1. The equilibrium's linearisation: where it is an unstable focus, a short time integration
       from the equilibrium pushed along the focus' eigenvector settles onto the cycle it spirals
       out to (an attracting cycle); its last period, resampled, is the start (its frequency too).
    2. An amplitude ladder along the focus' displacement direction (else ``phase_dof``), at
       ``omega``: a cycle that integration cannot reach (an unstable one) or a system it cannot
       integrate.
    """
    n = cp.n_dof
    q_eq = np.zeros(n)
    const = system.forcing["const"]
    if np.any(const):
        q_eq = np.linalg.lstsq(np.asarray(system.dense().stiffness, dtype=float), const, rcond=None)[0]
    direction = np.zeros(n)
    direction[phase_dof] = 1.0
    focus = None
    try:
        eq = _equilibrium(system, q_eq, Newton(ftol=1e-12, max_iter=30))
        if eq.success:
            q_eq = eq.x
        lam, vec = np.linalg.eig(_linearisation(system, q_eq))
        unstable = np.flatnonzero(lam.real > 0)
        if unstable.size:  # a focus (or a node, as van der Pol's from μ = 2 on): integration leaves it
            k = unstable[np.argmax(np.abs(lam[unstable].imag) + 1e-3 * lam[unstable].real)]  # a focus first
            focus = (lam[k], vec[:, k])
            disp = vec[:n, k]
            if np.max(np.abs(disp)) > 0:
                direction = np.abs(disp) / float(np.max(np.abs(disp)))
    except (np.linalg.LinAlgError, ValueError, TypeError, AttributeError) as exc:  # laws _static cannot evaluate
        logger.debug("limit_cycle: no linearisation for the automatic start (%s)", exc)
    if focus is not None:
        start = _integrated_start(system, q_eq, focus, cp.basis, phase_dof, omega)
        if start is not None:
            yield start[0], start[1], f"integration from the unstable equilibrium (ω ≈ {start[1]:.4g})"
    scale = max(1.0, float(np.max(np.abs(q_eq))))
    for amp in AMPLITUDE_LADDER:
        A = np.zeros((n, cp.n_coef))
        A[:, 0] = q_eq
        A[:, 2] = amp * scale * direction
        yield A, omega, f"amplitude {amp * scale:g}"


def _integrated_start(system, q_eq, focus, basis, dof, omega, *, max_chunks=30):
    """The cycle an unstable focus spirals out to, by a short integration: ``(A, ω)`` or ``None``.

    From ``q_eq`` pushed along the focus' eigenvector (1e-3 of the equilibrium's scale), chunks
    of 10 linear periods are integrated (RK45, rtol 1e-7: Newton polishes the start) until two successive periods between
    upward crossings of ``q_dof = q_eq,dof`` agree to 1e-4 in length and in peak, or the state
    leaves any bound (no attracting cycle: ``None``).  The last period is resampled onto
    ``basis``; its length gives ω.
    """
    from scipy.integrate import solve_ivp

    from ..elements import SampleGrid

    s = system.dense()
    M = np.asarray(s.mass, dtype=float)
    K = np.asarray(s.stiffness, dtype=float)
    C = np.asarray(s.damping, dtype=float)
    p0 = system.forcing["const"]
    Minv = np.linalg.inv(M)
    n = M.shape[0]
    entries = element_entries(system.nonlinearities, n)  # the one element assembly
    grid = SampleGrid(np.zeros(1), 1.0)

    def rhs(t, y):
        q, v = y[:n], y[n:]
        f = K @ q + C @ v - p0 + sampled_forces(entries, q[:, None], v[:, None], grid, jac=False)[0][:, 0]
        return np.concatenate([v, -Minv @ f])

    lam, vec = focus
    scale = max(1.0, float(np.max(np.abs(q_eq))))
    y = np.concatenate([q_eq, np.zeros(n)]) + 1e-3 * scale * np.real(vec) / max(float(np.max(np.abs(vec))), 1e-300)
    # ten periods of the focus' rotation (of the guess ω for a node), and at least ten growth times
    w = abs(lam.imag) if abs(lam.imag) > 1e-3 * abs(lam) else omega
    chunk = 10 * max(2 * np.pi / w, 1.0 / lam.real)
    bound = 1e6 * scale

    def crossing(t, z):
        return z[dof] - q_eq[dof]

    crossing.direction = 1.0

    def escape(t, z):
        return bound - np.max(np.abs(z))

    escape.terminal = True
    t, times, chunks = 0.0, [], []

    def at(ts):  # the integrated states at sorted times ts, from the chunk that holds each
        out = np.empty((2 * n, ts.size))
        for t0, t1, f in chunks:
            sel = (ts >= t0) & (ts <= t1)
            if np.any(sel):
                out[:, sel] = f(ts[sel])
        return out

    def settled():
        if len(times) < 3:
            return False
        a, b, c = times[-3:]
        if abs((c - b) - (b - a)) > 1e-4 * (c - b):
            return False
        p1, p2 = (float(np.max(at(np.linspace(u, w, 64))[dof])) for u, w in ((a, b), (b, c)))
        return abs(p2 - p1) <= 1e-4 * max(abs(p2 - q_eq[dof]), 1e-300)

    try:
        for _ in range(max_chunks):
            sol = solve_ivp(rhs, (t, t + chunk), y, rtol=1e-7, atol=1e-9 * scale, events=(crossing, escape),
                            dense_output=True)
            if sol.status != 0 or sol.t_events[1].size:
                return None  # diverged: no attracting cycle to settle on
            times += list(sol.t_events[0])
            chunks.append((sol.t[0], sol.t[-1], sol.sol))
            t, y = sol.t[-1], sol.y[:, -1]
            if settled():
                break
        if len(times) < 3:
            return None  # decayed or never oscillated
        b, c = times[-2], times[-1]
        T = c - b
        m = max(256, 4 * basis.n_coef)
        x = at(b + np.arange(m) * T / m)[:n]
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, ArithmeticError):
        return None
    return FourierBasis(basis.n_harmonics, 1, m).to_frequency(x), 2 * np.pi / T


def _cycle_from(fun, jac, cp, A, omega, opts, zero_tol, phase_dof):
    """Newton on the phase-fixed cycle problem from coefficients ``A`` (shifted to the phase
    condition) and frequency ``omega``: ``(res, status, message, success, coef, ω)``."""
    A = np.asarray(A, dtype=float)
    s1, c1 = A[phase_dof, 1], A[phase_dof, 2]
    A = _shift_phase(A, np.arctan2(s1, c1))
    with single_threaded_blas():
        res = _newton(fun, np.append(A.ravel(), omega), jac=jac, options=opts)
    a, om = res.x[:-1], float(res.x[-1])
    coef = a.reshape(cp.n_dof, cp.n_coef)
    status, message, success = res.status.name, res.message, res.success
    size = _ac_size(coef)
    if size <= zero_tol:
        status, success = "EQUILIBRIUM", False
        message = (
            f"Newton reached the equilibrium (zero cycle: AC rms {size:.2e} <= zero_tol = {zero_tol:g}); "
            "no limit cycle was found from this start. Try a larger `amplitude`, another `omega`, or a "
            f"parameter where the equilibrium is unstable. (Newton: {res.message})"
        )
    elif success and om <= 0.0:
        status, success = "NEGATIVE_FREQUENCY", False
        message = f"Newton converged to ω = {om:.6g} <= 0; start from another `omega`."
    elif not success:
        message = f"No limit cycle found from this start: {res.message}"
    return res, status, message, success, coef, om


@dataclass(frozen=True)
class CycleStability:
    """Floquet multipliers of a limit cycle, the trivial one set apart.

    Attributes
    ----------
    multipliers : ndarray of complex, shape (2·n_dof,)
        All multipliers, as computed (largest modulus first).
    trivial : complex
        The multiplier nearest to 1: the perturbation along the orbit.
    trivial_error : float
        ``|trivial − 1|``, a check of the computation (small for a converged cycle).
    nontrivial : ndarray of complex, shape (2·n_dof − 1,)
    stable : bool
        Every non-trivial ``|μ| <= 1 + tol``.
    n_unstable : int
    floquet : FloquetResult
        The underlying result of :func:`hbcore.floquet`.
    success : bool
    message : str
    """

    multipliers: np.ndarray
    trivial: complex
    trivial_error: float
    nontrivial: np.ndarray
    stable: bool
    n_unstable: int
    floquet: object = field(repr=False)
    success: bool = True
    message: str = ""


def cycle_stability(solution, *, method="hill", tol=1e-6):
    """Floquet stability of a limit cycle from :func:`limit_cycle` (trivial multiplier excluded).

    Parameters
    ----------
    solution : Solution
        A converged limit cycle (its ``problem`` is used).
    method : str or StabilityMethod
        As in :func:`hbcore.floquet`.
    tol : float
        Unstable when a non-trivial ``|μ| > 1 + tol``.

    Returns
    -------
    CycleStability
    """
    from ..stability import floquet

    if not isinstance(solution, Solution) or solution.problem is None:
        raise TypeError("`solution` must be an hbcore.Solution from hbcore.limit_cycle (it carries its problem).")
    if not solution.success:
        raise ValueError(f"`solution` did not converge ({solution.status}); its multipliers mean nothing.")
    tol = _validate.finite_float("tol", tol, minimum=0.0)
    fl = floquet(solution.problem, solution.coefficients, solution.omega, method=method)
    mu = np.asarray(fl.multipliers, dtype=complex)
    k = int(np.argmin(np.abs(mu - 1.0)))
    rest = np.delete(mu, k)
    n_unst = int(np.sum(np.abs(rest) > 1.0 + tol))
    err = float(abs(mu[k] - 1.0))
    msg = f"trivial multiplier {mu[k]:.6g} (|μ−1| = {err:.1e}); {n_unst} unstable non-trivial multiplier(s)"
    return CycleStability(multipliers=mu, trivial=complex(mu[k]), trivial_error=err, nontrivial=rest,
                          stable=n_unst == 0, n_unstable=n_unst, floquet=fl, success=bool(fl.success),
                          message=msg)


#: A branch of limit cycles is a :class:`~hbcore.ResponseBranch`:
#: a response branch whose frequency is an unknown per point (``free_frequency`` is ``True``,
#: ``omega`` the cycle's frequency).  The old name stays for ``isinstance`` and the docs.
CycleBranch = ResponseBranch


def _cycle_branch(br, cp, parameter, elapsed):
    """The :class:`~hbcore.ResponseBranch` of a generic continuation over ``x = (a, ω)``."""
    x = np.asarray(br.x).reshape(br.n_points, -1)
    coefs = x[:, :-1].reshape(-1, cp.n_dof, cp.n_coef)
    omega = x[:, -1].copy()
    rms = per_dof(cp.basis.rms(coefs, include_mean=True))
    rms_ac = per_dof(cp.basis.rms(coefs, include_mean=False))
    specials = tuple(
        ResponseSpecialPoint(kind=p.kind, index=int(p.index), value=float(p.lam), omega=float(p.x[-1]),
                             coefficients=np.asarray(p.x[:-1], dtype=float).reshape(cp.n_dof, cp.n_coef),
                             located=p.located, raw=p)
        for p in br.special_points)
    for arr in (coefs, omega, rms, rms_ac):
        arr.setflags(write=False)
    name = parameter if isinstance(parameter, str) else "family"
    return ResponseBranch(
        parameter=name, omega=omega, coefficients=coefs, basis=cp.basis, rms=rms, rms_ac=rms_ac,
        stable=None, multipliers=None, special_points=specials, time=elapsed, free_frequency=True,
        **from_branch(br))


def hopf_cycle(system, hopf, parameter, *, amplitude, basis=None, phase_dof=None, newton=None):
    """The small cycle born at a Hopf point, at a given first-harmonic amplitude.

    Solves, for ``z = (a, ω, λ)``, the cycle equations, the phase condition and the amplitude
    condition ``a_{d,1}^{cos} = amplitude`` (composed with :func:`~hbcore.constraints.extend` on
    :func:`~hbcore.constraints.free_parameter`), from ``q* + amplitude·Re(v e^{iωτ})`` at the Hopf
    point: λ is found, not given, so the start works on either side of the bifurcation.

    Returns
    -------
    (float, Solution)
        λ of the cycle and the cycle.
    """
    from ..orbit.constraints import free_parameter

    if not isinstance(hopf, HopfPoint):
        raise TypeError(f"`hopf` must be a HopfPoint from find_hopf, got {type(hopf).__name__}.")
    amplitude = _validate.finite_float("amplitude", amplitude, minimum=0.0, strict_minimum=True)
    basis = FourierBasis(DEFAULT_N_HARMONICS) if basis is None else basis
    d = int(np.argmax(np.abs(hopf.eigenvector))) if phase_dof is None else phase_dof
    family = _family(system, parameter)
    cp = CycleProblem(family(hopf.lam), basis, parameter=family)
    A = np.zeros((cp.n_dof, cp.n_coef))
    A[:, 0] = hopf.equilibrium
    v = hopf.eigenvector / hopf.eigenvector[d]
    A[:, 2] = amplitude * v.real   # Re(v e^{iψ}) = Re v cos ψ − Im v sin ψ
    A[:, 1] = -amplitude * v.imag
    row = np.zeros(cp.n_unknowns + 1)
    row[d * cp.n_coef + 2] = 1.0
    amp = LinearConstraint(row, value=amplitude, name="amplitude")
    phase = sine_phase(cp, d)
    phase_z = LinearConstraint(np.append(phase.row, 0.0), name=phase.name)
    ext = extend(free_parameter(cp), phase_z, amp)
    fun, jac = ext.at(None)
    opts = Newton(ftol=1e-12, max_iter=60) if newton is None else newton
    res = _newton(fun, np.concatenate([A.ravel(), [hopf.omega, hopf.lam]]), jac=jac, options=opts)
    lam = float(res.x[-1])
    coef = res.x[:-2].reshape(cp.n_dof, cp.n_coef)
    sol = Solution(omega=float(res.x[-2]), coefficients=coef, basis=cp.basis, success=res.success,
                   status=res.status.name, message=res.message, n_iter=res.n_iter, n_fev=res.n_fev,
                   n_jev=res.n_jev, residual_norms=res.residual_norms, problem=cp.problem_at(lam))
    return lam, sol


def continue_limit_cycle(system, start, span, parameter, *, lam0=None, phase_dof=0, arclength=None,
                         max_points=200, direction=None, options=None):
    """Follow a limit cycle in ``parameter`` with :func:`hbcore.continuation`.

    The problem is ``extend(CycleProblem, sine_phase)`` over ``x = (a, ω)``; folds of the cycle
    branch are located by the continuation as usual.

    Parameters
    ----------
    system : System
        The system at ``lam0``.
    start : Solution
        A converged cycle of ``system`` (from :func:`limit_cycle` or :func:`hopf_cycle`).
    span : (float, float)
        The branch starts at ``lam0`` and stops where it leaves the interval spanned by ``span``
        (and ``lam0``); folds are passed.
    parameter : str or callable
        A parameter name of the nonlinearities or a callable ``λ -> System``.
    lam0 : float, optional
        Parameter value of ``start`` (default ``span[0]``).
    phase_dof : int
    arclength : PseudoArclength, optional
    max_points : int
    direction : {+1, -1}, optional
        Initial sign of ``dλ/ds``; default towards ``span[1]``.  From :func:`hopf_cycle` use
        ``sign(lam − hopf.lam)`` so that the amplitude grows first (a subcritical branch turns at
        its fold).
    options : PseudoArclength, optional
        The old spelling of ``arclength`` (DeprecationWarning).

    Returns
    -------
    ResponseBranch
        (alias :data:`CycleBranch`) with ``free_frequency`` ``True``: ``parameter`` the name of
        the continued parameter (``'family'`` for a callable), ``values`` (alias ``lam``) its
        value per point, ``omega`` the cycle's frequency, ``coefficients``, ``rms``,
        ``amplitudes``, ``period``; ``special_points`` the located folds of the cycle branch
        (:class:`~hbcore.ResponseSpecialPoint`, with the generic point's ``lam``/``x``/``data``);
        ``stable`` is ``None`` (:func:`cycle_stability` per point gives it); ``branch`` the
        generic continuation result.
    """
    from ..continuation import PseudoArclength, continuation

    t0 = time.perf_counter()
    options = _validate.renamed("arclength", arclength, "options", options)
    if options is not None:
        options = _validate.options("arclength", options, PseudoArclength)

    if not isinstance(start, Solution) or not start.success:
        raise ValueError("`start` must be a converged hbcore.Solution of a limit cycle.")
    lo, hi = _validate.finite_float("span[0]", span[0]), _validate.finite_float("span[1]", span[1])
    lam0 = lo if lam0 is None else _validate.finite_float("lam0", lam0)
    family = _family(system, parameter)
    if family is None:
        raise ValueError("`parameter` is required (a parameter name or a callable λ -> System).")
    cp = CycleProblem(family(lam0), start.basis, parameter=family)
    A = _shift_phase(start.coefficients, np.arctan2(start.coefficients[phase_dof, 1], start.coefficients[phase_dof, 2]))
    ext = extend(cp, sine_phase(cp, phase_dof))
    br = continuation(ext, np.append(A.ravel(), start.omega), lam0, arclength=options,
                      direction=(1 if hi >= lam0 else -1) if direction is None else direction,
                      lam_bounds=(min(lo, hi, lam0), max(lo, hi, lam0)),
                      max_points=max_points)
    return _cycle_branch(br, cp, parameter, time.perf_counter() - t0)
