"""Layer: analysis.  Nonlinear modes by the extended periodic motion concept: :func:`nonlinear_mode`.

The equations are :mod:`hbcore.orbit.modal` (the autonomous harmonic-balance problem, ω and a
modal damping ratio ξ unknown through the term ``−2ξωM q'``, a phase condition and the modal
amplitude ``a``, unknowns scaled by ``a``).  This module is the march in ``λ = log a`` over the
amplitudes asked for, a policy of :class:`hbcore.continuation.march.March`:

1. *Start.*  The linearisation at the equilibrium (the first-harmonic block of the
   harmonic-balance Jacobian at zero amplitude: the tangent stiffness ``K_t`` and damping
   ``C_t`` the elements add) gives the linear modes, ``K_t φ = ω² M φ`` sorted by frequency and
   mass-normalised, and the modal damping ``ξ = φᵀ C_t φ / (2ω)``.  Mode ``mode`` at the first
   amplitude is the start; if Newton fails there, the same start at amplitudes 10, 100, ...
   times smaller (:data:`START_DECADES`), marched up to the first amplitude.
2. *Predictor.*  The tangent ``dy/dλ = −E_y⁻¹ E_λ`` at the last converged point (exact, from the
   analytic Jacobian), times the step in ``λ``.
3. *Corrector.*  Newton at fixed ``a``; a failure, or a step onto another orbit (a harmonic's
   share of ``a²`` moved by more than :data:`JUMP_SHARE`: near an internal resonance Newton can
   land on the resonant mode), is retried in 2, 4, ... 2^:data:`MAX_SUBSTEP_LEVEL` equal
   sub-steps from the last converged point; then *crossed* by pseudo-arclength in ``(y, λ)``
   (:class:`hbcore.Continuation`, options ``arclength=``) from the last converged point until
   the curve passes the amplitude going forward (where the amplitude turns back, at an internal
   resonance, the curve is not a function of ``a``; the march keeps the sheet it reaches last).
   A point that still fails is NaN with its Newton status (``FAILED`` for a jump), and the
   march goes on from the last converged point.
4. *Special points.*  A sign change of ``dω/dλ`` (the tangent's ω entry) between two points is a
   **fold** of ω(a), located by the secant method on ``dω/dλ = 0`` (each iterate a corrected
   point).  A turn of the amplitude found by a crossing (a fold of the continuation in ``λ``,
   located by it) is an **internal resonance**; so is, where no turn was found, the largest of a
   run of jumps of more than :data:`SHARE_JUMP` in a higher harmonic's share of ``a²`` between
   two points, or points the march could not reach.
"""

import logging
import time

import numpy as np
import scipy.linalg

from .. import _validate
from ..continuation import Continuation, ContinuationStatus, PseudoArclength
from ..continuation.march import March, PointRecord, Work
from ..errors import ArgumentError, ArgumentTypeError
from ..fourier import FourierBasis
from ..modal import NonlinearMode
from ..newton import Newton, newton as _newton
from ..orbit.exact_mode import refine_curve
from ..orbit.harmonic import HBProblem
from ..orbit.modal import AMPLITUDE_DEFINITIONS, harmonic_shares, mode_problem
from ..results import ResponseSpecialPoint
from ..status import Status
from ..system import System
from .equilibria import check_autonomous
from .response import DEFAULT_N_HARMONICS

__all__ = ["nonlinear_mode", "linear_modes"]

logger = logging.getLogger(__name__)

#: Decades below the first amplitude tried as starts when Newton fails at the first amplitude.
START_DECADES = 6
#: A failed point is retried in 2, 4, ..., 2**MAX_SUBSTEP_LEVEL sub-steps.
MAX_SUBSTEP_LEVEL = 4
#: A change of a higher harmonic's share of ``a²`` above this between two points is an internal resonance.
SHARE_JUMP = 0.05
#: A step that moves a harmonic's share of ``a²`` by more than this jumped onto another orbit.
JUMP_SHARE = 0.25
#: The crossing's pseudo-arclength options when ``arclength`` is not given.
DEFAULT_ARCLENGTH = PseudoArclength(ds=0.02, ds_max=0.2)
#: Continuation steps a crossing may take, and how far below its start (in log a) it may go.
CROSS_POINTS = 200
CROSS_BACK = np.log(100.0)
#: |dω/dλ| below this times ω is taken for zero (rounding noise) when looking for folds.
FOLD_NOISE = 1e-9
#: Secant iterations locating a fold of ω(a).
FOLD_ITERATIONS = 12


def _check_system(system):
    if not isinstance(system, System):
        raise ArgumentTypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
    forced = [f"{kind} {{{k}: {np.asarray(amp).tolist()}}}" for kind in ("sin", "cos")
              for k, amp in system.forcing[kind].items() if np.any(amp)]
    if forced:
        raise ArgumentError(
            f"`system` is forced: it has the harmonic forcing terms {', '.join(forced)}. A nonlinear mode is a free "
            "vibration: remove them, e.g. nonlinear_mode(system.replace(forcing=None), ...) (a constant load "
            "forcing={'const': ...} is allowed); the forced response is hbcore.frequency_response, or "
            "curve.forced_response(force, omegas) synthesised from the mode.")
    check_autonomous(system, caller="nonlinear_mode")


def _check_amplitudes(amplitudes):
    if amplitudes is None or isinstance(amplitudes, (str, bytes)):
        raise ArgumentTypeError(f"`amplitudes` must be a 1-D array of modal amplitudes, got {amplitudes!r}.")
    a = _validate.finite_array("amplitudes", amplitudes)
    a = np.atleast_1d(a)
    if a.ndim != 1 or a.size == 0:
        raise ArgumentError(f"`amplitudes` must be a non-empty 1-D array, got shape {np.shape(amplitudes)}.")
    if np.any(a <= 0):
        raise ArgumentError(f"`amplitudes` must be positive (modal amplitudes a > 0), got min {float(a.min())!r}.")
    steps = np.diff(a)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ArgumentError(
            f"`amplitudes` must be strictly increasing, got {float(a[k])!r} followed by {float(a[k + 1])!r} "
            f"at index {k + 1} "
            "(np.geomspace(a_min, a_max, n) gives a good list).")
    return a


def linear_modes(problem, equilibrium=None):
    """The linear modes of the linearisation of ``problem``'s system at an equilibrium.

    The tangent stiffness and damping are read from the first-harmonic block of the
    harmonic-balance Jacobian at ``Ω = 1`` and the static coefficients (elements included: a
    stuck friction element adds its spring).

    Parameters
    ----------
    problem : HBProblem
    equilibrium : ndarray, shape (n_dof,), optional
        The static displacement (default zero).

    Returns
    -------
    omega : ndarray, shape (n_dof,)
        Linear natural frequencies ``√eig(K_t, M)``, increasing (NaN where ``eig < 0``).
    shapes : ndarray, shape (n_dof, n_dof)
        Mass-normalised mode shapes, one a column.
    damping_ratio : ndarray, shape (n_dof,)
        ``φᵀ C_t φ / (2ω)`` per mode.
    K_t, C_t : ndarray, shape (n_dof, n_dof)
    """
    nd, nc = problem.n_dof, problem.n_coef
    A = np.zeros((nd, nc))
    if equilibrium is not None:
        A[:, 0] = equilibrium
    J = problem.jacobian(A.ravel(), 1.0, dense=True)
    s = np.arange(nd) * nc + 1
    M = np.asarray(problem.system.dense().mass, dtype=float)
    # harmonic 1 at Ω = 1: ∂R_sin/∂s = K_t − M, ∂R_cos/∂s = C_t (layout of hbcore.fourier)
    K_t = J[np.ix_(s, s)] + M
    C_t = J[np.ix_(s + 1, s)]
    Ks = 0.5 * (K_t + K_t.T)
    w2, phi = scipy.linalg.eigh(Ks, M)
    order = np.argsort(w2)
    w2, phi = w2[order], phi[:, order]
    with np.errstate(invalid="ignore"):
        om = np.sqrt(np.where(w2 > 0, w2, np.nan))
        xi = np.einsum("ik,ij,jk->k", phi, C_t, phi) / (2.0 * om)
    return om, phi, xi, K_t, C_t


def _conservative(system):
    """No linear damping and every element a memoryless law of the displacement alone."""
    if np.any(np.asarray(system.dense().damping) != 0):
        return False
    for e in system.nonlinearities:
        expr = getattr(e, "expression", None)
        if expr is None or "v" in {str(s) for s in expr.free_symbols}:
            return False
    return True


class _ModePolicy:
    """The march's point policy (module docstring, rules 2-3): tangent predictor, Newton, sub-steps."""

    def __init__(self, ext, newton, start, arclength, lam_max, mass):
        self.ext = ext
        self.mass = mass
        self.newton = newton
        self.start = start  # (λ, y) of the cold start
        self.arclength = arclength  # PseudoArclength of the crossings (rule 3), or None
        self.lam_max = lam_max
        self.tangent = None  # dy/dλ at the last converged point
        self.dead_end = None  # λ of the last converged point a crossing failed from
        self.work = Work()  # every Newton solve's counters (a point's: the change over its solve)

    def solve_at(self, lam, y0):
        fun, jac = self.ext.at(lam)
        return self.work.add(_newton(fun, y0, jac=jac, options=self.newton))

    def tangent_at(self, y, lam):
        """``dy/dλ = −E_y⁻¹ E_λ`` at a converged point, shape (n + 2,) (its ω entry: ``dω/dλ``)."""
        mp = self.ext.problem
        J, d_lam = mp.jacobian_and_dlam(y, lam)
        J = J.toarray() if hasattr(J, "toarray") else J
        rows = [J] + [np.atleast_2d(c.jacobian(y, lam)) for c in self.ext.constraints]
        rhs = np.concatenate([d_lam] + [np.atleast_1d(c.dlam(y, lam)) for c in self.ext.constraints])
        try:
            t = -np.linalg.solve(np.vstack(rows), rhs)
        except np.linalg.LinAlgError:
            t = np.full(y.shape, np.nan)
        return t

    def _reach(self, lam_from, y_from, t_from, lam, levels):
        """From a converged point to ``lam`` in 2**level equal steps: ``(last NewtonResult, steps, ok)``.

        A step that jumped onto another orbit (:meth:`_jumped`) is not ok."""
        n_sub = 2 ** levels
        y, t, lam_k, iters = y_from, t_from, lam_from, 0
        res = None
        for k in range(1, n_sub + 1):
            target = lam_from + (lam - lam_from) * k / n_sub
            guess = y + t * (target - lam_k) if t is not None and np.all(np.isfinite(t)) else y
            res = self.solve_at(target, guess)
            iters += res.n_iter
            if not res.success:
                return res, iters, False
            if self._jumped(y, res.x):
                return res, iters, False
            y, lam_k = res.x, target
            t = self.tangent_at(y, lam_k) if k < n_sub else None
        return res, iters, True

    def _jumped(self, y, x):
        """Did the step from ``y`` land on another orbit?  Its harmonics' shares of ``a²`` moved by
        more than :data:`JUMP_SHARE` (near an internal resonance Newton can jump onto the resonant
        mode, whose orbit is another harmonic)."""
        mp = self.ext.problem
        M = self.mass
        s0, s1 = (harmonic_shares(v[:mp.n].reshape(mp.n_dof, mp.n_coef), M) for v in (y, x))
        return bool(np.nanmax(np.abs(s1 - s0)) > JUMP_SHARE)

    def solve(self, march, index, lam):
        last_lam, last_y = march.last
        retries, iters, ok = 0, 0, False
        work0 = Work().add(self.work)
        if last_y is None:
            lam0, y0 = self.start
            res = self.solve_at(lam, y0)
            iters += res.n_iter
            ok = res.success
            if not ok:  # start lower and march up (rule 1)
                for k in range(1, START_DECADES + 1):
                    retries += 1
                    low = lam - k * np.log(10.0)
                    r0 = self.solve_at(low, y0)
                    iters += r0.n_iter
                    if r0.success:
                        res, it, ok = self._reach(low, r0.x, self.tangent_at(r0.x, low), lam, 2 + k)
                        iters += it
                        break
        else:
            level = 0
            while not ok and level <= MAX_SUBSTEP_LEVEL:
                retries += level > 0
                res, it, ok = self._reach(last_lam, last_y, self.tangent, lam, level)
                iters += it
                level += 1
        turns = []
        if not ok and last_y is not None and self.arclength is not None and self.dead_end != last_lam:
            retries += 1
            crossed, turns, it = self._cross(last_lam, last_y, lam)
            iters += it
            if crossed is not None:  # corrected at the grid value from the continuation's point
                res = self.solve_at(lam, crossed)
                iters += res.n_iter
                ok = res.success
            else:  # the curve from there does not come back to larger amplitudes: do not try again
                self.dead_end = last_lam
        status = res.status.name if not res.success or ok else "FAILED"  # converged elsewhere: a jump
        spent = self.work.since(work0)
        record = PointRecord(value=lam, x=res.x, success=bool(ok), n_iter=iters, retries=retries,
                             n_fev=spent.n_fev, n_jev=spent.n_jev, status=status,
                             data={"residual": res.residual_norm, "turns": turns})
        if ok:
            x = _time_reversed(res.x, self.ext.problem) if res.x[self.ext.problem.n] < 0 else res.x
            record.x = x
            march.accept(lam, x)
            self.tangent = self.tangent_at(x, lam)
            record.data["tangent"] = self.tangent
        return record

    def _cross(self, lam_from, y_from, lam):
        """Pseudo-arclength in ``(y, λ)`` from the last converged point until the curve passes ``lam``
        going forward (rule 3): ``(y at lam or None, [(λ, y) of each turn of the amplitude], steps)``."""
        t = np.append(self.tangent, 1.0)
        cont = Continuation(self.ext, y_from, lam_from, arclength=self.arclength, tangent=t / np.linalg.norm(t),
                            lam_bounds=(lam_from - CROSS_BACK, max(self.lam_max, lam)), max_points=CROSS_POINTS,
                            lam_grid=[lam], correct_start=False)
        seen, n = 1, len(y_from)
        while cont.status == ContinuationStatus.RUNNING:
            cont.step()
            for i in range(seen, cont.n_points):
                y, l, tan, _ = cont.point(i)
                if abs(l - lam) <= 1e-12 * max(1.0, abs(lam)) and tan[n] > 0:
                    turns = [(p.lam, np.asarray(p.x, dtype=float)) for p in cont.special_points if p.kind == "fold"]
                    branch = self.work.add_branch(cont.branch())
                    return y, turns, int(np.sum(branch.newton_iterations))
            seen = cont.n_points
        logger.info("nonlinear_mode: the crossing to a = %.6g ended: %s", np.exp(lam), cont.message)
        branch = self.work.add_branch(cont.branch())
        return None, [], int(np.sum(branch.newton_iterations))


def _fill_back(policy, lams, records):
    """Leading amplitudes the start did not reach, by sub-steps down from the first converged one.

    The start is the linear mode of the linearisation at rest, which for a stiff friction law is
    a viscous one (tanh(v/ε): ξ ≈ 4 on NLvib's chain) far from the small-amplitude stuck mode;
    Newton found the curve a few amplitudes up and the march left the first ones NaN."""
    first = next((k for k, r in enumerate(records) if r.success), None)
    for j in range(first - 1, -1, -1) if first else ():
        y = records[j + 1].x
        tangent = policy.tangent_at(y, lams[j + 1])
        work0 = Work().add(policy.work)
        for level in range(MAX_SUBSTEP_LEVEL + 1):
            res, iters, ok = policy._reach(lams[j + 1], y, tangent, lams[j], level)
            if ok:
                break
        r, spent = records[j], policy.work.since(work0)
        r.n_iter, r.n_fev, r.n_jev = r.n_iter + iters, r.n_fev + spent.n_fev, r.n_jev + spent.n_jev
        if not ok:
            return
        mp = policy.ext.problem
        r.x = _time_reversed(res.x, mp) if res.x[mp.n] < 0 else res.x
        r.success, r.status, r.retries = True, res.status.name, r.retries + 1
        r.data.update(residual=res.residual_norm, tangent=policy.tangent_at(r.x, lams[j]))


def _time_reversed(y, mp):
    """The same orbit written with ``(−ω, −ξ)`` turned into ``(ω, ξ)``: only ``ξω`` enters the
    equations, and ``q(τ)`` in harmonics of ``−ω`` has its sine coefficients negated.  Newton may
    converge onto either writing (on NLvib's friction chain, 50 of 51 points came out with ω < 0);
    every point is reported with ω > 0 (exact negations: the residual is the same)."""
    out = np.array(y, dtype=float, copy=True)
    psi = out[:mp.n].reshape(mp.n_dof, mp.n_coef)
    psi[:, 1::2] *= -1.0  # sin(n(−ω)τ) = −sin(nωτ); the phase condition (a sine = 0) still holds
    out[mp.n:mp.n + 2] *= -1.0
    return out


def _locate_fold(policy, mp, r0, r1):
    """The amplitude where ``dω/dλ = 0`` between two converged records (secant on the tangent)."""
    n = mp.n
    (l0, y0, g0), (l1, y1, g1) = ((r.value, r.x, r.data["tangent"][n]) for r in (r0, r1))
    best = (l0, y0, g0) if abs(g0) < abs(g1) else (l1, y1, g1)
    for _ in range(FOLD_ITERATIONS):
        if g1 == g0:
            break
        lam = l1 - g1 * (l1 - l0) / (g1 - g0)
        lo, hi = min(r0.value, r1.value), max(r0.value, r1.value)
        if not lo <= lam <= hi:
            lam = 0.5 * (lo + hi)
        near_l, near_y = (l0, y0) if abs(lam - l0) < abs(lam - l1) else (l1, y1)
        res = policy.solve_at(lam, near_y + policy.tangent_at(near_y, near_l) * (lam - near_l))
        if not res.success:
            return best, False
        g = policy.tangent_at(res.x, lam)[n]
        best = (lam, res.x, g)
        if abs(g) <= 1e-12 * max(1.0, abs(res.x[n])) or abs(lam - l1) <= 1e-13 * max(1.0, abs(lam)):
            return best, True
        (l0, y0, g0), (l1, y1, g1) = (l1, y1, g1), (lam, res.x, g)
    return best, abs(best[2]) <= 1e-8 * max(1.0, abs(best[1][n]))


def _special_points(policy, mp, records, shares):
    """Folds of ω(a) and internal resonances between consecutive converged records (rule 4),
    ordered along the curve."""
    out, jumps = [], []
    ok = [i for i, r in enumerate(records) if r.success]
    for k, (i, j) in enumerate(zip(ok[:-1], ok[1:])):
        ri, rj = records[i], records[j]
        gi, gj = ri.data["tangent"][mp.n], rj.data["tangent"][mp.n]
        # dω/dλ of a linear stretch (a stuck friction element) is rounding noise: no fold there;
        # across a turn of the amplitude dω/dλ changes sign anyway
        tol = FOLD_NOISE * max(abs(ri.x[mp.n]), abs(rj.x[mp.n]))
        if np.isfinite(gi) and np.isfinite(gj) and gi * gj < 0 and min(abs(gi), abs(gj)) > tol \
                and not rj.data["turns"]:
            (lam, y, _), located = _locate_fold(policy, mp, ri, rj)
            out.append(ResponseSpecialPoint(kind="fold", index=i, value=float(np.exp(lam)), omega=float(y[mp.n]),
                                            coefficients=mp.coefficients(y, lam), located=bool(located)))
        for lam, y in rj.data["turns"]:  # the amplitude turned: located by the continuation
            out.append(ResponseSpecialPoint(kind="internal_resonance", index=i, value=float(np.exp(lam)),
                                            omega=float(y[mp.n]), coefficients=mp.coefficients(y, lam)))
        jump = float(np.nanmax(np.abs(shares[j, 1:] - shares[i, 1:]))) if shares.shape[1] > 1 else 0.0
        if jump > SHARE_JUMP or j > i + 1:
            jumps.append((k, i, j, jump))
    # a run of consecutive jumps is one resonance, at its largest jump (none where the turns located it)
    runs = []
    for item in jumps:
        if runs and item[0] == runs[-1][-1][0] + 1:
            runs[-1].append(item)
        else:
            runs.append([item])
    for run in runs:
        if any(records[j].data["turns"] for _, _, j, _ in run) or \
                (run[-1][0] + 1 < len(ok) - 1 and records[ok[run[-1][0] + 2]].data["turns"]):
            continue
        _, i, j, _ = max(run, key=lambda r: r[3])
        rj = records[j]
        out.append(ResponseSpecialPoint(kind="internal_resonance", index=i, value=float(np.exp(rj.value)),
                                        omega=float(rj.x[mp.n]), coefficients=mp.coefficients(rj.x, rj.value),
                                        located=False))
    return tuple(sorted(out, key=lambda p: p.index))


def nonlinear_mode(system, amplitudes, basis=None, *, mode=0, definition="all", newton=None, arclength=None,
                   phase_dof=None, callback=None, progress=False, refine=False):
    """A nonlinear mode of an unforced system by the extended periodic motion concept (EPMC).

    Solves ``M q'' + (C − 2ξωM) q' + K q + f(q, q') = p₀`` for periodic ``q`` with the modal
    frequency ω and the modal damping ratio ξ unknown, at each modal amplitude ``a`` of
    ``amplitudes`` (``q(τ) = Re Σₙ ψₙ e^{inωτ}``, ``a² = Σ_{n≥1} ψₙᴴ M ψₙ``; docs/modes.md),
    from the linear mode ``mode`` (module docstring: start, predictor, corrector, special points).

    Parameters
    ----------
    system : System
        Unforced: no harmonic forcing (a constant load is allowed) and time-invariant laws.  A
        system without damping and with laws of the displacement alone is conservative: ξ is 0
        (the curve is the backbone).
    amplitudes : array_like, shape (m,)
        Modal amplitudes, positive and strictly increasing (e.g. ``np.geomspace(1e-3, 1, 50)``).
    basis : FourierBasis, optional
        ``subharmonic`` 1; default ``Nh = 20``.
    mode : int
        Which linear mode to start from, by increasing frequency (0: the lowest).
    definition : {'all', 'first'}
        The modal amplitude over every harmonic (NLvib's) or the first alone.
    newton : Newton, optional
        Corrector options (default ``Newton(ftol=1e-12, max_iter=30)``); residuals are scaled
        to the size of the mode shape.
    arclength : PseudoArclength or False, optional
        Options of the pseudo-arclength crossing of what the natural steps cannot pass (the
        amplitude turns back at an internal resonance; default ``PseudoArclength(ds=0.02,
        ds_max=0.2)``); ``False``: no crossing, such points fail.
    phase_dof : int, optional
        DOF whose first-harmonic sine coefficient is zero (default: the largest entry of the
        linear mode shape).
    callback : callable ``callback(index, record)``, optional
        Called after each point (the march's :class:`~hbcore.analysis.PointRecord`).
    progress : bool or callable
        A progress bar over the amplitudes.
    refine : bool
        Also refine every converged point to its exact EPMC orbit (``hbcore.refine`` of the
        point: event-driven shooting at the same modal amplitude, ω and ξ unknown; for friction
        and contact laws that harmonic balance only approximates): the curve's ``exact``,
        ``omega_exact``, ``damping_ratio_exact``, ``rms_exact`` and harmonic balance's error per
        point (``omega_error``, ``damping_ratio_error``, ``rms_error``); docs/modes.md.

    Returns
    -------
    NonlinearMode
        A :class:`~hbcore.Curve` over ``a``: ``omega``, ``damping_ratio``, ``rms``, ``converged``,
        ``status``, ``special_points``; ``solution(i)`` a :class:`~hbcore.modal.ModeSolution`.

    Raises
    ------
    ArgumentError
        A forced system (the message names the forcing terms to remove), amplitudes that are not
        positive and strictly increasing, ``mode`` outside ``0..n_dof-1``, an unknown
        ``definition``, a linear mode of zero or imaginary frequency.

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> duffing = hbcore.System(mass=1.0, damping=0.0, stiffness=1.0,
    ...                         nonlinearities=[hbcore.Nonlinearity("0.5*x**3")])
    >>> curve = hbcore.nonlinear_mode(duffing, [0.1, 0.5, 1.0], hbcore.FourierBasis(9))
    >>> np.round(curve.omega, 6).tolist(), curve.damping_ratio.tolist()
    ([1.001874, 1.045987, 1.174499], [0.0, 0.0, 0.0])
    """
    t0 = time.perf_counter()
    _check_system(system)
    amps = _check_amplitudes(amplitudes).copy()
    basis = FourierBasis(DEFAULT_N_HARMONICS) if basis is None else basis
    if not isinstance(basis, FourierBasis):
        raise ArgumentTypeError(f"`basis` must be an hbcore.FourierBasis or None, got {type(basis).__name__}.")
    if basis.subharmonic != 1:
        raise ArgumentError(f"`basis.subharmonic` must be 1 for a nonlinear mode (ω is its fundamental), "
                            f"got {basis.subharmonic}.")
    if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or not 0 <= mode < system.n_dof:
        raise ArgumentError(f"`mode` must be an integer in 0..{system.n_dof - 1} (the system has n_dof = "
                            f"{system.n_dof} linear modes, indexed by increasing frequency), got {mode!r}.")
    mode = int(mode)
    definition = _validate.one_of("definition", definition, AMPLITUDE_DEFINITIONS)
    opts = Newton(ftol=1e-12, max_iter=30) if newton is None else _validate.options("newton", newton, Newton)
    if arclength is False:
        cross = None
    else:
        cross = DEFAULT_ARCLENGTH if arclength is None else _validate.options("arclength", arclength, PseudoArclength)
    callback = _validate.optional_callable("callback", callback, "callback(index, record)")
    progress = _validate.progress("progress", progress)
    refine = _validate.flag("refine", refine)

    hb = HBProblem(system, basis)
    M = np.asarray(system.dense().mass, dtype=float)
    const = np.asarray(system.forcing["const"], dtype=float)
    q_eq = np.linalg.lstsq(np.asarray(system.dense().stiffness, dtype=float), const, rcond=None)[0] \
        if np.any(const) else np.zeros(system.n_dof)
    om_lin, shapes, xi_lin, K_t, _ = linear_modes(hb, q_eq)
    if not np.isfinite(om_lin[mode]) or om_lin[mode] <= 0:
        raise ArgumentError(f"`mode` = {mode}: the linearised system's mode {mode} has no positive frequency "
                            f"(ω² = {om_lin[mode] ** 2 if np.isfinite(om_lin[mode]) else 'negative'}); a "
                            "nonlinear mode starts from an oscillating linear mode.")
    phi = shapes[:, mode]
    d = int(np.argmax(np.abs(phi))) if phase_dof is None else phase_dof
    phi = phi * np.sign(phi[d]) if phi[d] != 0 else phi
    scale = float(np.max(np.abs(np.diag(K_t)))) or 1.0
    ext = mode_problem(hb, phase_dof=d, definition=definition, scale=scale)
    mp = ext.problem
    conservative = _conservative(system)

    psi = np.zeros((hb.n_dof, hb.n_coef))
    psi[:, 2] = phi  # φᵀMφ = 1: modal amplitude one under both definitions
    lams = np.log(amps)
    psi[:, 0] = q_eq / amps[0]
    start = (lams[0], np.concatenate([psi.ravel(), [om_lin[mode], 0.0 if conservative else xi_lin[mode]]]))
    policy = _ModePolicy(ext, opts, start, cross, float(lams[-1]), M)
    records = March(lams, policy, callback=callback, progress=progress, label="nonlinear_mode").run()
    _fill_back(policy, lams, records)

    m, n = amps.size, mp.n
    ok = np.array([r.success for r in records])
    Y = np.array([r.x for r in records])
    raw = np.exp(lams)[:, None] * Y[:, :n]
    raw = raw.reshape(m, hb.n_dof, hb.n_coef)
    coefs = np.where(ok[:, None, None], raw, np.nan)
    omega = np.where(ok, Y[:, n], np.nan)
    unfolding = np.where(ok, Y[:, n + 1], np.nan)
    xi = np.where(ok, 0.0, np.nan) if conservative else unfolding.copy()
    shares = harmonic_shares(coefs, M)
    specials = _special_points(policy, mp, records, np.nan_to_num(shares))
    statuses = [r.status for r in records]
    n_bad = int(np.sum(~ok))
    msg = (f"{m - n_bad} of {m} amplitudes converged" + (f" ({n_bad} failed: NaN)" if n_bad else "")
           + f"; linear mode {mode} at ω = {om_lin[mode]:.6g}, ξ = {xi_lin[mode]:.3g}"
           + ("; conservative: ξ = 0" if conservative else "")
           + (f"; {len(specials)} special point(s)" if specials else ""))
    M_free, C_free = system.mass, system.damping

    def problem_of(damping_ratio, om):
        return HBProblem(system.replace(damping=C_free - (2.0 * damping_ratio * om) * M_free), hb.basis)

    for arr in (amps, omega, xi, coefs, unfolding, shares):
        arr.setflags(write=False)
    logger.debug("nonlinear_mode: %s", msg)
    curve = NonlinearMode(
        amplitude=amps, omega=omega, damping_ratio=xi, coefficients=coefs, basis=hb.basis, converged=ok,
        iterations=np.array([r.n_iter for r in records], dtype=int),
        n_fev=np.array([r.n_fev for r in records], dtype=int), n_jev=np.array([r.n_jev for r in records], dtype=int),
        residual=np.array([r.data["residual"] for r in records]), times=np.array([r.time for r in records]),
        status=statuses, message=msg, definition=definition, mode=mode, system=system, special_points=specials,
        unfolding=unfolding, shares=shares, linear=(float(om_lin[mode]), float(xi_lin[mode])),
        raw_coefficients=raw, problem_of=problem_of)
    return refine_curve(curve) if refine else curve
