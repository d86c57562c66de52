"""Layer: analysis.  Quasi-periodic responses with two base frequencies: the solve and the sweep.

:func:`solve_quasiperiodic` and :func:`quasiperiodic_response` drive the torus
discretisation :class:`hbcore.orbit.torus.QuasiPeriodicProblem` (hyper-time, coefficient layout,
AFT and laws are described there) with :func:`hbcore.newton`.  The discretisation's names are
re-exported here (``hbcore.torus.TorusBasis`` ... keep importing: ``hbcore.torus`` is this module).
"""

import time
from dataclasses import dataclass

import numpy as np

from .. import _validate
from .._threads import single_threaded_blas
from ..curves import SweepCurve, SweepPoints, alias, per_dof, point_index
from ..errors import ArgumentError
from ..newton import Newton, newton as _newton
from ..orbit.torus import QuasiPeriodicProblem, TorusBasis, TorusGrid, TorusNonlinearity
from ..results import NOT_AN_ANSWER, PointWork, iterate
from ..status import Status
from ..continuation.march import March, PointRecord, Work

__all__ = [
    "QuasiPeriodicProblem",
    "TorusBasis",
    "TorusGrid",
    "TorusNonlinearity",
    "TorusResponse",
    "TorusSolution",
    "quasiperiodic_response",
    "solve_quasiperiodic",
]

@dataclass(frozen=True)
class TorusSolution(PointWork):
    """A quasi-periodic steady state on the torus.

    Attributes
    ----------
    omegas : (float, float)
    coefficients : ndarray, shape (n_dof, n_coef)
        Layout of :class:`TorusBasis`.
    basis : TorusBasis
    success : bool
    status, message : str
    n_iter, n_fev, n_jev : int
    residual_norms : ndarray
        Scaled ``‖R‖∞`` history of Newton.
    time : float
    last_iterate : ndarray, shape (n_dof, n_coef), or None
        When the solve did not converge: the Newton iterate it stopped at, while
        ``coefficients`` (and so every measure) are NaN.  ``None`` for an answer.
    """

    omegas: tuple
    coefficients: np.ndarray
    basis: object
    success: bool
    status: Status  # a PointStatus
    message: str
    # n_iter, n_fev, n_jev, residual_norms, time, problem, last_iterate and the __post_init__
    # (status coerced, a non-answer's iterate held): PointWork, as on Solution

    # The optional views of hbcore.Solution (curves.SOLUTION_INTERFACE) that a torus has none of:
    # stability (no Floquet multipliers of a torus here), a refined exact orbit, a period.
    multipliers = stable = events = stick_fraction = orbit = period = None

    @property
    def omega(self):
        """``omegas[0]``, the first frequency ω1 (:class:`~hbcore.Solution`'s ``omega``; the pair is ``omegas``)."""
        return self.omegas[0]

    @property
    def n_dof(self):
        """Number of degrees of freedom."""
        return self.coefficients.shape[0]

    @property
    def mean(self):
        """Mean over the torus (the ``(0, 0)`` coefficient): float for 1 DOF, (n_dof,) otherwise."""
        m = self.coefficients[:, 0]
        return float(m[0]) if m.shape == (1,) else m

    @property
    def rms(self):
        """Torus rms (mean included): float for 1 DOF, (n_dof,) otherwise."""
        r = self.basis.rms(self.coefficients)
        return float(r[0]) if r.shape == (1,) else r

    @property
    def rms_ac(self):
        """Torus rms without the mean."""
        r = self.basis.rms(self.coefficients, include_mean=False)
        return float(r[0]) if r.shape == (1,) else r

    @property
    def amplitudes(self):
        """``[|a0|, |a_k| ...]`` in the order of ``basis.k``: (P+1,) for 1 DOF, (n_dof, P+1) otherwise."""
        amp = self.basis.amplitudes(self.coefficients)
        return amp[0] if amp.shape[0] == 1 else amp

    def amplitude(self, k1, k2):
        """Amplitude of the component at ``k1·ω1 + k2·ω2``: float or (n_dof,)."""
        p, _ = self.basis.index(k1, k2)
        amp = np.hypot(self.coefficients[:, 2 * p + 1], self.coefficients[:, 2 * p + 2])
        return float(amp[0]) if amp.shape == (1,) else amp

    def displacement(self, tau, theta0=(0.0, 0.0)):
        """``q(τ) = Q(ω1τ + θ0₁, ω2τ + θ0₂)``: (m,) for 1 DOF, (n_dof, m) otherwise."""
        tau = np.asarray(tau, dtype=float)
        out = self.basis.evaluate(self.coefficients, self.omegas[0] * tau + theta0[0], self.omegas[1] * tau + theta0[1])
        return out[0] if out.shape[0] == 1 else out

    def velocity(self, tau, theta0=(0.0, 0.0)):
        """``q'(τ)`` along the same line."""
        tau = np.asarray(tau, dtype=float)
        d = self.basis.differentiate(self.coefficients, self.basis.orders(self.omegas))
        out = self.basis.evaluate(d, self.omegas[0] * tau + theta0[0], self.omegas[1] * tau + theta0[1])
        return out[0] if out.shape[0] == 1 else out

    def acceleration(self, tau, theta0=(0.0, 0.0)):
        """``q''(τ)`` along the same line."""
        tau = np.asarray(tau, dtype=float)
        nu = self.basis.orders(self.omegas)
        d2 = self.basis.differentiate(self.basis.differentiate(self.coefficients, nu), nu)
        out = self.basis.evaluate(d2, self.omegas[0] * tau + theta0[0], self.omegas[1] * tau + theta0[1])
        return out[0] if out.shape[0] == 1 else out

    def time_series(self, n_points=512, duration=None):
        """``(tau, q, q')`` on ``n_points`` equally spaced times over ``duration`` (default one
        period of the slower frequency, ``2π/min(ω1, ω2)``: a quasi-periodic state never repeats)."""
        if duration is None:
            duration = 2.0 * np.pi / min(self.omegas)
        tau = np.arange(n_points) * float(duration) / n_points
        return tau, self.displacement(tau), self.velocity(tau)

    def __repr__(self):
        if not self.status.ok:
            return (f"<TorusSolution ω=({self.omegas[0]:.6g}, {self.omegas[1]:.6g}): NOT converged ({self.status}) "
                    f"after {self.n_iter} steps: {NOT_AN_ANSWER}; N={self.basis.n_harmonics}>")
        state = "converged" if self.success else f"NOT converged ({self.status})"
        return (f"<TorusSolution ω=({self.omegas[0]:.6g}, {self.omegas[1]:.6g}): {state} in {self.n_iter} steps, "
                f"rms={np.array2string(np.atleast_1d(self.rms), precision=6)}, N={self.basis.n_harmonics}>")


def _omegas(omegas):
    try:
        pair = np.ndim(omegas) == 1 and len(omegas) == 2
    except (TypeError, ValueError):  # ragged or unsized: not a pair either
        pair = False
    if not pair:
        raise ArgumentError(f"`omegas` must be a pair (omega1, omega2), got {omegas!r}.")
    w1 = _validate.finite_float("omegas[0]", omegas[0], minimum=0.0, strict_minimum=True)
    w2 = _validate.finite_float("omegas[1]", omegas[1], minimum=0.0, strict_minimum=True)
    if abs(w1 - w2) <= 1e-12 * max(w1, w2):
        raise ArgumentError(
            f"`omegas` = ({w1}, {w2}): ω1 = ω2 is one frequency, not two; solve the periodic problem with "
            "hbcore.solve(system, omega) instead."
        )
    return w1, w2


def solve_quasiperiodic(system, omegas, basis=None, *, x0=None, newton=None):
    """The quasi-periodic response with base frequencies ``omegas = (ω1, ω2)``.

    Parameters
    ----------
    system : System
        Forcing keys ``(k1, k2)`` (integer orders mean ``(n, 0)``); laws use ``phi`` = θ2 or
        :class:`TorusNonlinearity` (module docstring).
    omegas : (float, float)
        Positive and distinct.
    basis : TorusBasis, optional
        Default ``TorusBasis((5, 5))``.
    x0 : TorusSolution or array_like, shape (n_dof, n_coef), optional
        Start.  Default: the linear response, or, on a basis of at least
        :data:`COARSE_START_COEFFICIENTS` coefficients, the solution on the half box (its Newton
        steps are counted in ``n_iter``; if it fails, the linear response).
    newton : Newton, optional

    Returns
    -------
    TorusSolution
        Never passed off as converged: check ``success``/``status``.
    """
    w = _omegas(omegas)
    basis = TorusBasis((5, 5)) if basis is None else basis
    prob = QuasiPeriodicProblem(system, basis)
    return _solve(prob, w, x0, Newton() if newton is None else newton)


#: A cold solve on a basis with at least this many coefficients per DOF first solves on the box
#: of half the size and starts from that (a 441-coefficient LU is ~8x a 121-coefficient one).
COARSE_START_COEFFICIENTS = 200


def _embed(small, big, A):
    """Coefficients on basis ``small`` (n_dof, n_coef) placed on the larger box ``big``."""
    pos = {tuple(k): p for p, k in enumerate(big.k.tolist())}
    out = np.zeros((A.shape[0], big.n_coef))
    out[:, 0] = A[:, 0]
    for p, k in enumerate(small.k.tolist()):
        q = pos[tuple(k)]
        out[:, 2 * q + 1], out[:, 2 * q + 2] = A[:, 2 * p + 1], A[:, 2 * p + 2]
    return out


def _coarse_start(prob, w, opts):
    """Start of a cold solve from the half box (``None`` if it fails); returns (a0, work)."""
    coarse = getattr(prob, "_coarse", None)
    if coarse is None:  # built once per problem
        n1, n2 = prob.basis.n_harmonics
        small = TorusBasis(((n1 + 1) // 2, (n2 + 1) // 2))
        coarse = prob._coarse = QuasiPeriodicProblem(prob.system.replace(nonlinearities=prob.elements), small)
    small = coarse.basis
    sol = _solve(coarse, w, None, opts)
    if not sol.success:
        return None, sol
    return _embed(small, prob.basis, sol.coefficients).ravel(), sol


def _solve(prob, w, x0, opts):
    t0 = time.perf_counter()
    coarse = None
    if x0 is None and prob.basis.n_coef >= COARSE_START_COEFFICIENTS:
        a0, coarse = _coarse_start(prob, w, opts)
        if a0 is None:
            a0 = prob.linear_solution(w)
    elif x0 is None:
        a0 = prob.linear_solution(w)
    elif isinstance(x0, TorusSolution):
        a0 = np.asarray(iterate(x0), dtype=float).ravel()
    else:
        a0 = _validate.finite_array("x0", x0).ravel()
    if a0.size != prob.n_unknowns:
        raise ValueError(f"`x0` must have {prob.n_unknowns} entries, got {a0.size}.")
    s = prob.residual_scale
    with single_threaded_blas():
        res = _newton(lambda a: prob.residual(a, w) / s, a0, jac=lambda a: prob.jacobian(a, w) / s, options=opts)
    extra = (coarse.n_iter, coarse.n_fev, coarse.n_jev) if coarse is not None else (0, 0, 0)
    # work on the coarse box is counted in the counters; residual_norms is the history on this basis
    return TorusSolution(omegas=w, coefficients=prob.unpack(res.x).copy(), basis=prob.basis, success=res.success,
                         status=res.status.name, message=res.message, n_iter=res.n_iter + extra[0],
                         n_fev=res.n_fev + extra[1], n_jev=res.n_jev + extra[2], residual_norms=res.residual_norms,
                         time=time.perf_counter() - t0, problem=prob)


@dataclass(frozen=True)
class TorusResponse(SweepPoints, SweepCurve):
    """A sweep of quasi-periodic solutions in one frequency with the other fixed.

    Attributes
    ----------
    omega1, omega2 : ndarray, shape (m,)
    coefficients : ndarray, shape (m, n_dof, n_coef)
    basis : TorusBasis
    converged : ndarray of bool, shape (m,)
    iterations : ndarray of int
        Newton steps per point, the retry and the coarse start included (``n_iter``).
    n_fev, n_jev : ndarray of int, shape (m,)
        Residual and Jacobian evaluations per point, counted the same way.
    residual : ndarray
    times : ndarray
    status : SweepStatus
        How the sweep ended (= ``curve_status``), indexing per point (= ``point_status``)
        as in :class:`~hbcore.FrequencyResponse`.
    message : str
    raw_coefficients : ndarray, shape (m, n_dof, n_coef), or None
        The last Newton iterates, converged or not (for diagnosis); ``coefficients`` are NaN
        where a point did not converge, so every measure is NaN there.

    A :class:`~hbcore.Curve`: ``parameter`` is the swept frequency (``'omega1'`` or
    ``'omega2'``), ``values`` and ``omega`` its value per point.
    """

    omega1: np.ndarray
    omega2: np.ndarray
    # coefficients, basis, converged, iterations, residual, times, status (per point, compares
    # as the curve status), message, raw_coefficients, n_fev, n_jev: SweepPoints

    # ------------------------------------------------------------ the Curve interface
    special_points = ()

    @property
    def parameter(self):
        """The swept frequency: ``'omega2'`` when ``omega1`` is fixed, else ``'omega1'``."""
        fixed1 = self.omega1.size > 1 and np.all(self.omega1 == self.omega1[0])
        return "omega2" if fixed1 and not np.all(self.omega2 == self.omega2[0]) else "omega1"

    @property
    def values(self):
        """The swept frequency per point."""
        return self.omega2 if self.parameter == "omega2" else self.omega1

    omega = alias("values", "``values`` (the swept base frequency).")

    @property
    def rms(self):
        """Torus rms per point: (m,) for 1 DOF, (m, n_dof) otherwise."""
        return per_dof(self.basis.rms(self.coefficients))

    @property
    def rms_ac(self):
        return per_dof(self.basis.rms(self.coefficients, include_mean=False))

    def solution(self, i):
        """The :class:`TorusSolution` of point ``i`` (NaN coefficients and ``last_iterate`` set
        where the point did not converge, as :func:`solve_quasiperiodic` returns it)."""
        i = point_index(i, self.n_points)
        status = self.point_status[i]
        raw = None if self.raw_coefficients is None else self.raw_coefficients[i]
        return TorusSolution(
            omegas=(float(self.omega1[i]), float(self.omega2[i])), coefficients=self.coefficients[i],
            basis=self.basis, success=bool(self.converged[i]), status=status,
            message=f"point {i} of a quasi-periodic sweep: {status.name}", n_iter=int(self.iterations[i]),
            n_fev=0 if self.n_fev is None else int(self.n_fev[i]), n_jev=0 if self.n_jev is None else int(self.n_jev[i]),
            residual_norms=np.array([self.residual[i]]), time=float(self.times[i]),
            last_iterate=None if status.ok else raw)

    def amplitude(self, k1, k2):
        """Amplitude of the ``(k1, k2)`` component per point."""
        p, _ = self.basis.index(k1, k2)
        return per_dof(np.hypot(self.coefficients[:, :, 2 * p + 1], self.coefficients[:, :, 2 * p + 2]))


def quasiperiodic_response(system, omega1, omega2, basis=None, *, newton=None):
    """Sweep one base frequency with the other fixed (warm start, secant predictor).

    Exactly one of ``omega1``, ``omega2`` is an array (the swept one), the other a float.
    A point that fails to converge is retried once from the last converged point without the
    predictor, then recorded as failed (``converged[i] = False``), never as an answer.  A point
    where the swept frequency equals the fixed one is not a torus: it is recorded with status
    ``'EQUAL_FREQUENCIES'`` (solve it with :func:`hbcore.solve`).

    Returns
    -------
    TorusResponse
    """
    s1, s2 = np.ndim(omega1) == 1, np.ndim(omega2) == 1
    if s1 == s2:
        raise ValueError("exactly one of `omega1`, `omega2` must be an array (the swept frequency).")
    swept = _validate.finite_array("omega1" if s1 else "omega2", omega1 if s1 else omega2, ndim=1)
    fixed = float(omega2 if s1 else omega1)
    basis = TorusBasis((5, 5)) if basis is None else basis
    prob = QuasiPeriodicProblem(system, basis)
    opts = Newton() if newton is None else newton
    pts = [(w, fixed) if s1 else (fixed, w) for w in swept]
    _omegas((abs(fixed) + 1.0, fixed))  # the fixed one must be a valid frequency
    for p in pts:
        if p[0] != p[1]:
            _omegas(p)
    policy = _TorusPolicy(prob, pts, 0 if s1 else 1, opts)
    # no BLAS context around the march: each solve sets its own (_solve)
    records = March(np.arange(len(pts)), policy, label="quasiperiodic_response", single_threaded=False).run()
    arr = np.array(pts)
    ok = [r.success for r in records]
    n_bad = int(len(ok) - np.sum(ok))
    return TorusResponse(omega1=arr[:, 0], omega2=arr[:, 1], coefficients=np.array([r.data["coefficients"] for r in records]),
                         basis=prob.basis, converged=np.array(ok), iterations=np.array([r.n_iter for r in records]),
                         n_fev=np.array([r.n_fev for r in records], dtype=int),
                         n_jev=np.array([r.n_jev for r in records], dtype=int),
                         residual=np.array([r.data["residual"] for r in records]),
                         times=np.array([r.data["time"] for r in records]), status=tuple(r.status for r in records),
                         raw_coefficients=np.array([r.data["raw"] for r in records]),
                         message="all points converged" if not n_bad else f"{n_bad} point(s) did not converge")


class _TorusPolicy:
    """One point of the quasi-periodic sweep (the march's policy; the march walks the point
    indices, the swept frequency is component ``ia`` of each pair): the secant in the swept
    frequency through the last two tori, one retry from the last torus."""

    def __init__(self, prob, pts, ia, opts):
        self.prob, self.pts, self.ia, self.opts = prob, pts, ia, opts

    def _guess(self, hist, w):
        ia = self.ia
        if len(hist) >= 2:
            (wa, xa), (wb, xb) = hist[-2], hist[-1]
            t = (w[ia] - wb[ia]) / (wb[ia] - wa[ia]) if wb[ia] != wa[ia] else 0.0
            return xb + t * (xb - xa)
        return hist[-1][1] if hist else None

    def solve(self, march, i, _):
        prob, w, hist = self.prob, self.pts[i], march.history
        if abs(w[0] - w[1]) <= 1e-12 * max(w):
            # ω1 = ω2 is one frequency, not a torus: recorded as not solved, never as an answer
            nan = np.full((prob.n_dof, prob.n_coef), np.nan)
            return PointRecord(value=w, x=None, success=False, status="EQUAL_FREQUENCIES",
                               data=dict(coefficients=nan, raw=nan, residual=np.nan, time=0.0))
        work = Work()
        sol = work.add(_solve(prob, w, self._guess(hist, w), self.opts))
        if not sol.success and hist:
            sol = work.add(_solve(prob, w, hist[-1][1], self.opts))
        if sol.success:
            march.accept(w, sol.coefficients.ravel())
        # an unconverged iterate is no answer: NaN, so every measure is NaN there (as on every curve)
        coefs = sol.coefficients if sol.success else np.full_like(sol.coefficients, np.nan)
        return PointRecord(value=w, x=sol.coefficients.ravel(), success=sol.success, n_iter=work.n_iter,
                           n_fev=work.n_fev, n_jev=work.n_jev, status=sol.status,
                           data=dict(coefficients=coefs, raw=iterate(sol), residual=sol.residual_norms[-1],
                                     time=sol.time))
