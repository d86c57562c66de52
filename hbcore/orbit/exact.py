"""Layer: orbit.  The exact orbit by shooting on the period map, seeded by harmonic balance.

Harmonic balance and shooting are two discretisations of one problem, a ``T``-periodic orbit of
``M q'' + C q' + K q + Σ f = p(τ)``: HB's unknowns are Fourier coefficients (residual
:class:`~hbcore.HBProblem`), shooting's the state ``y0 = (q(0), q'(0))`` with the residual

    R(y0) = φ_T(y0) − y0,        ∂R/∂y0 = Φ(T) − I,

``φ_T`` the event-driven period map (:mod:`hbcore.hybrid`) and ``Φ(T)`` its monodromy matrix with
the saltation matrices of every switch.  Both are solved by :func:`hbcore.newton`, and both feed
one multiplier computation, :func:`orbit_multipliers` (the eigenvalues of ``Φ(T)``), which the
registered stability method ``'saltation'`` uses for laws that harmonic balance can only
approximate.

:func:`refine` turns an HB :class:`~hbcore.Solution` into the exact orbit; a fully stuck orbit
(every switching element sticks the whole period) is a continuum — the element offsets
``c_e = w_eᵀq`` are free within an admissible polytope — and the member returned is the one of
least ``Σ|c_e|`` (``c = 0``, the unloaded position, when admissible), with status
``'STUCK_CONTINUUM'``; its harmonics ``k >= 1`` are those of every member.
"""

import contextlib
import logging
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .. import _validate
from .._threads import single_threaded_blas
from ..errors import HBError
from ..fourier import FourierBasis
from .flow import BudgetError, segment_groups
from .hybrid import HybridSystem, ZenoError
from ..newton import Newton, newton as _newton
from .shooting import PeriodFlow, orbit_multipliers, shooting_problem

__all__ = ["refine", "PeriodicOrbit", "orbit_multipliers", "shooting_problem", "stuck_member", "stuck_solution",
           "STUCK_STATUS", "STUCK_MESSAGE"]

logger = logging.getLogger(__name__)

#: Status of a fully stuck orbit (a continuum of orbits; one defined member returned).
STUCK_STATUS = "STUCK_CONTINUUM"
STUCK_MESSAGE = (
    "fully stuck orbit: every switching element sticks the whole period, so the orbits form a "
    "continuum (any admissible constant element offset c_e = w_eᵀq); returned the member of least "
    "Σ|c_e| (c = 0 when admissible); its harmonics k >= 1 are shared by every member."
)
STATE_STUCK_MESSAGE = (
    "fully stuck orbit: every slider (internal state of an element with memory) sticks the whole period, "
    "so every state in an interval is periodic (a continuum); returned the member with the harmonic-"
    "balance seed's internal state (the element's own rule, e.g. the midpoint of the admissible interval), "
    "exact for that state; its multiplier 1 is the continuum's neutral direction."
)


@dataclass(frozen=True)
class PeriodicOrbit:
    """An exact periodic orbit found by event-driven shooting.

    Attributes
    ----------
    state0 : ndarray, shape (2·n_dof + n_states,)
        ``(q, q', s)`` at ``τ = 0`` (``s``: internal states of elements with memory, if any).
    period : float
    monodromy : ndarray, shape (dim, dim)
        ``Φ(T)`` with saltation matrices.
    events : tuple of dict
        Switching events of one period: ``time``, ``element``, ``kind`` ('stick', 'stick_exit',
        'reversal'), ``from``/``to`` modes (+1, −1 slip, 0 stick); a stateful element's events
        also name the ``component`` (slider) that switched.
    stick_fraction : ndarray, shape (n_switching + n_states,)
        Fraction of the period each switching element sticks, then each stateful component.
    fully_stuck : bool
    residual : float
        ``‖φ_T(y0) − y0‖∞``.
    """

    state0: np.ndarray
    period: float
    monodromy: np.ndarray = field(repr=False)
    events: tuple = field(default=(), repr=False)
    stick_fraction: np.ndarray = None
    fully_stuck: bool = False
    residual: float = float("nan")
    segments: list = field(default=None, repr=False, compare=False)
    flow: object = field(default=None, repr=False, compare=False)

    @property
    def n_dof(self):
        return self.flow.h.n

    def states(self, tau):
        """``y(τ)`` at times ``tau`` in ``[0, T]``, shape (dim, len(tau)): ``(q, q', s)``."""
        return self.flow.sample(self.segments, np.mod(np.asarray(tau, dtype=float), self.period))

    @property
    def multipliers(self):
        """Floquet multipliers, sorted by decreasing modulus."""
        return orbit_multipliers(self.monodromy)

    def quadrature(self, n_per_period=0):
        """``(t, w)``: nodes in ``[0, T]`` and weights (summing to 1) of the orbit's mean
        ``(1/T)∫ g(τ) dτ ≈ Σ w g(t)``: 8-point Gauss-Legendre on every integrator step (the
        dense output is a polynomial within a step, so the rule is exact to the integrator
        tolerance: nothing is truncated to a basis).  ``n_per_period``: no sub-interval longer
        than ``T/n_per_period`` (for a weight that oscillates, such as a harmonic's)."""
        t, w, _ = self._nodes(int(n_per_period))
        return t, w

    def nodes(self, n_per_period=0):
        """``(t, w, y)``: :meth:`quadrature` and the states ``(q, q')`` at its nodes, ``y`` of shape
        (2·n_dof, K) (cached: measures and their gradients reuse one sampling)."""
        return self._nodes(int(n_per_period))

    def _nodes(self, n_per_period=0):
        """``(t, w, y)``: the quadrature's nodes, weights and the states ``(q, q')`` there (cached).

        ``n_per_period``: no sub-interval longer than ``T/n_per_period`` (a harmonic's
        oscillation within a long step, or a stuck one whose state is constant, needs nodes of
        its own: 4 sub-intervals per period of the highest harmonic)."""
        cache = getattr(self, "_quad", None)
        if cache is None:
            cache = {}
            object.__setattr__(self, "_quad", cache)  # derived from the frozen fields: a cache, not state
        if n_per_period in cache:
            return cache[n_per_period]
        m = 2 * self.n_dof
        parts = self._sampled(n_per_period)
        out = cache[n_per_period] = (np.concatenate([t for _, t, _, _ in parts]),
                                     np.concatenate([w for _, _, w, _ in parts]) / self.period,
                                     np.concatenate([y[:m] for _, _, _, y in parts], axis=1))
        return out

    def _sampled(self, n_per_period=0):
        """``[(segment, t, w, y)]``: :meth:`_segment_nodes` with the full states ``y`` (dim, len(t))
        there (cached: the measures, the energy and the coefficients share one sampling; a node set
        that splits no step is the one of ``n_per_period = 0``)."""
        cache = getattr(self, "_parts", None)
        if cache is None:
            cache = {}
            object.__setattr__(self, "_parts", cache)  # derived from the frozen fields: a cache, not state
        if n_per_period not in cache:
            dim = self.flow.h.dim
            parts, split = [], False
            for seg, t, w, pieces in self._segment_nodes(n_per_period, pieces=True):
                split = split or pieces
                parts.append((seg, t, w, None))
            if n_per_period and not split:
                cache[n_per_period] = self._sampled(0)
            else:
                cache[n_per_period] = [(seg, t, w, np.asarray(seg.sol(t))[:dim].reshape(dim, t.size))
                                       for seg, t, w, _ in parts]
        return cache[n_per_period]

    def _segment_nodes(self, n_per_period=0, pieces=False):
        """``(segment, t, w)`` per integrator segment: 8-point Gauss-Legendre nodes on each of its
        steps and their weights (summing to the segment's length); ``n_per_period`` as in
        :meth:`_nodes`; ``pieces``: also whether a step of the segment was split (a fourth item)."""
        x, gw = np.polynomial.legendre.leggauss(8)
        for seg in self.segments:
            ts = getattr(seg.sol, "ts", None)
            ts = np.array([seg.t0, seg.t1]) if ts is None else np.clip(np.asarray(ts), seg.t0, seg.t1)
            a, b = ts[:-1], ts[1:]
            keep = b > a
            a, b = a[keep], b[keep]
            if a.size == 0:
                continue
            split = False
            if n_per_period:
                cut = np.maximum(1, np.ceil((b - a) * n_per_period / self.period)).astype(int)
                split = bool(np.any(cut > 1))
                if split:
                    i = np.repeat(np.arange(a.size), cut)
                    j = np.arange(i.size) - np.repeat(np.cumsum(cut) - cut, cut)
                    h = (b - a)[i] / cut[i]
                    a, b = a[i] + j * h, a[i] + (j + 1) * h
            t = ((0.5 * (b - a))[:, None] * x + (0.5 * (a + b))[:, None]).ravel()
            w = np.repeat(0.5 * (b - a), x.size) * np.tile(gw, a.size)
            yield (seg, t, w, split) if pieces else (seg, t, w)

    def mean_square(self):
        """``(1/T)∫ y(τ)² dτ`` per state component ``(q, q')``, shape (2·n_dof,) (:meth:`quadrature`)."""
        _, w, y = self._nodes()
        return (y**2 * w).sum(axis=1)

    def mean(self):
        """``(1/T)∫ q(τ) dτ`` per DOF, shape (n_dof,)."""
        _, w, y = self._nodes()
        return (y[: self.n_dof] * w).sum(axis=1)

    @property
    def rms(self):
        """RMS of each displacement over one period (mean included), exact to the integrator
        tolerance (not truncated to a basis), shape (n_dof,)."""
        return np.sqrt(self.mean_square()[: self.n_dof])

    @property
    def rms_ac(self):
        """RMS of each displacement with its mean removed, shape (n_dof,)."""
        _, w, y = self._nodes()
        q = y[: self.n_dof]
        return np.sqrt(((q - (q * w).sum(axis=1, keepdims=True)) ** 2 * w).sum(axis=1))

    def coefficients(self, basis, omega):
        """The orbit's Fourier coefficients on ``basis`` (layout of :mod:`hbcore.fourier`) by
        the same quadrature: the exact orbit's harmonics up to ``basis``'s, not aliased samples.
        Shape (n_dof, basis.n_coef)."""
        t, w, y = self._nodes(4 * basis.n_freq)
        # the basis functions (n_coef, N) at the nodes: 1, sin kψ, cos kψ (basis.evaluate of the
        # identity, without its two (n_coef × H) @ (H × N) products)
        arg = np.outer(np.arange(1, basis.n_freq + 1), omega * t / basis.subharmonic)
        E = np.empty((basis.n_coef, t.size))
        E[0] = 1.0
        E[1::2] = np.sin(arg)
        E[2::2] = np.cos(arg)
        norm = (E**2 * w).sum(axis=1)  # 1 for the mean, 1/2 for every sin and cos
        return (y[: self.n_dof] * w) @ E.T / norm

    def _segment_states(self, tau):
        """``(segment, τ, y)`` triples for the times ``tau`` (folded into ``[0, T]``), grouped by
        the integrator segment (and mode set) each falls in."""
        tau = np.mod(np.atleast_1d(np.asarray(tau, dtype=float)), self.period)
        for seg, mask in segment_groups(self.segments, tau):
            sel = np.flatnonzero(mask)
            yield seg, sel, tau[sel], np.asarray(seg.sol(tau[sel]))[: self.flow.h.dim]

    def acceleration(self, tau):
        """``q''(τ)`` of the exact orbit, shape (n_dof, len(tau)): the vector field of the mode
        set in force at each time (a stuck DOF's acceleration is zero; at a switching instant the
        segment that starts there)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        out = np.empty((self.n_dof, tau.size))
        h = self.flow.h
        with _laws_at_free_time(h):
            for seg, sel, t, y in self._segment_states(tau):
                for j, (tk, yk) in enumerate(zip(t, y.T)):
                    out[:, sel[j]] = h.evaluate(tk, yk, seg.modes)[0]
        return out

    def dissipated_energy(self):
        """``∫₀ᵀ f_e(τ) · v_e(τ) dτ`` per element of the system, shape (n_elements,): the energy
        each nonlinear element takes from the exact orbit over one period, by the Gauss rule of
        :meth:`quadrature` on the element's own law in the mode set of each integrator step."""
        h = self.flow.h
        total = np.zeros(len(h.system.nonlinearities))
        for seg, t, w, y in self._sampled():
            with _laws_at_free_time(h):
                many = h.element_powers_many(t, y, seg.modes)  # the laws' vectorised form, where they have one
                if many is not None:
                    total += many @ w
                    continue
                for tk, wk, yk in zip(t, w, y.T):
                    total += wk * h.element_powers(tk, yk, seg.modes)
        return total

    def displacement(self, tau):
        """``q(τ)`` of the exact orbit, shape (n_dof, len(tau))."""
        return self.states(np.atleast_1d(tau))[: self.n_dof]

    def velocity(self, tau):
        """``q'(τ)`` of the exact orbit, shape (n_dof, len(tau))."""
        return self.states(np.atleast_1d(tau))[self.n_dof: 2 * self.n_dof]


@contextlib.contextmanager
def _laws_at_free_time(h):
    """Evaluate ``h``'s laws at the time given: the integration leaves ``h.piece`` at its last
    piece of a load with breaks, which would clamp every later time into it."""
    saved, h.piece = h.piece, None
    try:
        yield
    finally:
        h.piece = saved


def seed_state(solution, hybrid=None):
    """``(q, q')`` at τ = 0 and, for stateful elements, their settled state from the HB samples."""
    tau = np.array([0.0])
    n = solution.n_dof
    q = np.asarray(solution.displacement(tau)).reshape(n)
    v = np.asarray(solution.velocity(tau)).reshape(n)
    parts = [q, v]
    if hybrid is not None and hybrid.stateful:
        from ..elements import SampleGrid

        b = solution.basis
        coef = np.asarray(solution.coefficients).reshape(n, -1)
        Q = b.to_time(coef)
        V = solution.omega * b.to_time(b.differentiate(coef))
        grid = SampleGrid(b.time_samples(solution.omega), solution.omega, b.subharmonic, (b.n_samples, b.subharmonic))
        parts.extend(term.seed(Q, V, grid) for term in hybrid.stateful)
    return np.concatenate(parts)


def _orbit_from_run(flow, y0, out, residual, rec=None):
    T = flow.h.period
    if rec is None:
        rec = flow.run(y0, record=True, locked=out.get("locked", False))
    return PeriodicOrbit(state0=np.array(y0), period=T, monodromy=rec["Phi"],
                         events=tuple(rec["events"]), stick_fraction=rec["stick_time"] / T,
                         fully_stuck=bool(out.get("locked", False) or rec["fully_stuck"]), residual=residual,
                         segments=rec["segments"], flow=flow)


# ------------------------------------------------------------------------------ stuck orbits
def _locked_space(W):
    """``(Z, pinv)``: a basis of the states with ``Wᵀq = c``, ``Wᵀq' = 0`` free of ``c`` (columns),
    and the pseudo-inverse of ``y -> (Wᵀq, Wᵀq')``, for the directions ``W`` (n, m)."""
    n, m = W.shape
    Cm = np.zeros((2 * m, 2 * n))
    Cm[:m, :n] = W.T
    Cm[m:, n:] = W.T
    _, sv, Vt = np.linalg.svd(Cm)
    if np.sum(sv > 1e-12 * sv.max()) < 2 * m:
        raise HBError("the directions of the switching elements are linearly dependent; a fully stuck "
                      "orbit is then not defined by independent offsets.")
    return Vt[2 * m:].T, np.linalg.pinv(Cm)


def stuck_member(hybrid, *, rtol=1e-11, atol=1e-12, tol=1e-10):
    """The defined member of a fully stuck orbit (rule in the module docstring), or ``None``.

    Every switching element is locked (``w_eᵀq' = 0``); the locked dynamics are integrated for
    the offsets ``c = 0`` and ``c = e_k`` and the stick forces and interval ends sampled along
    the orbit, which are affine in ``c`` for a linear remainder (assumption; checked at the
    result).  The least-``Σ|c|`` admissible ``c`` is a small linear programme.

    Returns
    -------
    (ndarray, PeriodFlow) or None
        ``y0`` of the member and the flow, or ``None`` when no ``c`` keeps every contact stuck.
    """
    from scipy.optimize import linprog

    h = hybrid
    n, m = h.n, len(h.switching)
    if m == 0:
        return None
    flow = PeriodFlow(h, rtol=rtol, atol=atol)
    W = h.W
    Z, pinv = _locked_space(W)

    def member(c):
        yp = pinv @ np.concatenate([c, np.zeros(m)])
        if Z.shape[1] == 0:
            return yp
        # the locked dynamics are smooth: Newton on the free coordinates, as for any orbit
        def fun(xi):
            return Z.T @ (flow.run(yp + Z @ xi, locked=True)["y"] - (yp + Z @ xi))

        def jac(xi):
            return Z.T @ (flow.run(yp + Z @ xi, locked=True)["Phi"] - np.eye(2 * n)) @ Z

        res = _newton(fun, np.zeros(Z.shape[1]), jac=jac, options=Newton(ftol=tol, max_iter=30))
        if not res.success:
            return None
        return yp + Z @ res.x

    n_s = 256
    grid = (np.arange(n_s) + 0.5) * h.period / n_s

    def record(y0):
        return flow.run(y0, locked=True, record=True)["segments"]

    def margins(segs, tau):
        ys = flow.sample(segs, tau)
        out = np.empty((2 * m, len(tau)))
        h.piece = None
        for k, t in enumerate(tau):
            _, lam, _ = h.evaluate(t, ys[:, k], (0,) * m)
            for j in range(m):
                lo, hi = h.interval(j, float(W[:, j] @ ys[:n, k]), t)
                out[j, k] = hi - lam[j]
                out[m + j, k] = lam[j] - lo
        return out

    base = member(np.zeros(m))
    if base is None:
        return None
    runs = [record(base)]
    for k in range(m):
        e = np.zeros(m)
        e[k] = 1.0
        yk = member(e)
        if yk is None:
            return None
        runs.append(record(yk))

    def lp(tau):
        # margins(τ; c) ≈ g0(τ) + Σ c_k slope_k(τ) >= 0;  min Σ|c| with c = c⁺ − c⁻
        g0 = margins(runs[0], tau)
        A = np.stack([(margins(r, tau) - g0).ravel() for r in runs[1:]], axis=1)
        res = linprog(np.ones(2 * m), A_ub=np.concatenate([-A, A], axis=1), b_ub=g0.ravel(),
                      bounds=[(0, None)] * (2 * m), method="highs")
        return (res.x[:m] - res.x[m:]) if res.success else None, g0

    c, g0 = lp(grid)
    if c is None:
        return None
    # The binding margins sit at minima between grid points: polish each one's time at the LP
    # solution (bounded scalar minimisation on the dense orbit) and solve the LP again with them.
    from scipy.optimize import minimize_scalar

    yc = member(c)
    if yc is None:
        return None
    seg_c = record(yc)
    gc = margins(seg_c, grid)
    dt = grid[1] - grid[0]
    extra = []
    for row in range(2 * m):
        k = int(np.argmin(gc[row]))
        f = lambda t, row=row: float(margins(seg_c, np.array([t]))[row, 0])  # noqa: E731
        r = minimize_scalar(f, bounds=(max(grid[k] - dt, 0.0), min(grid[k] + dt, h.period)), method="bounded",
                            options={"xatol": 1e-12 * h.period})
        extra.append(float(r.x))
    c, g0 = lp(np.sort(np.concatenate([grid, extra])))
    if c is None:
        return None
    y0 = member(c)
    if y0 is None:
        return None
    scale = 1.0 + float(np.max(np.abs(g0)))
    if np.min(margins(record(y0), grid)) < -1e-7 * scale:
        return None  # not affine in c after all: no defined member by this rule
    return y0, flow


def stuck_solution(problem, omega, *, ftol=1e-8):
    """Harmonic balance of a fully stuck orbit: the defined member's coefficients on the basis.

    Called by :func:`hbcore.solve` when Newton meets a singular Jacobian: if every element can
    be integrated event by event and a fully stuck member exists, its coefficients (harmonics
    ``k >= 1`` exact, mean by the least-``Σ|c_e|`` rule) are returned with the scaled HB
    residual there; otherwise ``None``.

    Returns
    -------
    (ndarray of shape (n_dof, n_coef), float) or None
    """
    from ..errors import DeclarationError

    system = getattr(problem, "system", None)
    if system is None or hasattr(problem, "recover"):
        return None
    try:
        hyb = HybridSystem(system, omega, problem.basis.subharmonic)
        if not hyb.switching:
            return None
        found = stuck_member(hyb)
    except (DeclarationError, HBError, RuntimeError, np.linalg.LinAlgError, ValueError):
        return None
    if found is None:
        return None
    y0, flow = found
    rec = flow.run(y0, locked=True, record=True)
    orbit = PeriodicOrbit(state0=y0, period=hyb.period, monodromy=rec["Phi"], segments=rec["segments"], flow=flow,
                          fully_stuck=True)
    coef = orbit.coefficients(problem.basis, omega)
    resid = float(np.max(np.abs(problem.residual(coef.ravel(), omega)))) / problem.residual_scale
    if not np.isfinite(resid) or resid > ftol:
        return None
    return coef, resid


# ------------------------------------------------------------------------------ refine
#: Refinements of other kinds of points, registered by their modules (``'mode'``: a nonlinear-mode
#: point, ``'mode_curve'``: every point of a mode, :mod:`hbcore.orbit.exact_mode`, which imports
#: this module: a registry, not an import back).
_REFINERS = {}


def register_refiner(kind, function):
    """Register ``function(solution, **options)`` as the :func:`refine` of points of ``kind`` (``'mode'``)."""
    if kind not in ("mode", "mode_curve"):
        raise ValueError(f"`kind` must be 'mode' or 'mode_curve', got {kind!r}.")
    _REFINERS[kind] = function


def checked_budget(tol, max_iter, max_periods, max_time):
    """``(tol, max_iter, max_periods, max_time)`` of :func:`refine`, validated (clear errors)."""
    tol = _validate.finite_float("tol", tol, minimum=0.0, strict_minimum=True)
    max_iter = _validate.positive_int("max_iter", max_iter)
    max_periods = None if max_periods is None else _validate.positive_int("max_periods", max_periods)
    max_time = None if max_time is None else _validate.finite_float("max_time", max_time, minimum=0.0,
                                                                     strict_minimum=True)
    return tol, max_iter, max_periods, max_time


def refine(solution, *, tol=1e-10, rtol=1e-10, atol=1e-12, n_harmonics=None, max_iter=20,
           max_events=2000, stability_tol=1e-6, executor=None, max_periods=500, max_time=None):
    """The exact periodic orbit by shooting on the event-driven period map, seeded by HB.

    Parameters
    ----------
    solution : Solution, FrequencyResponse, ModeSolution or NonlinearMode
        A converged harmonic-balance solution (its ``problem`` gives the system); a
        FrequencyResponse is refined point by point; a nonlinear-mode point or curve
        (:func:`hbcore.nonlinear_mode`) to its exact EPMC orbits.
    tol : float
        Newton tolerance on ``‖φ_T(y0) − y0‖∞ / (1 + ‖y0‖∞)``.
    rtol, atol : float
        Integrator (DOP853) tolerances.
    n_harmonics : int, optional
        Harmonics of the returned coefficients (default: the seed's basis; a finer count gives
        the orbit's harmonics beyond it).  The other measures do not depend on it: they are the
        exact orbit's.
    max_iter : int
        Newton steps.
    max_events : int
        Switching events allowed per period (more: status ``'ZENO'``).
    stability_tol : float
        ``stable`` when every ``|μ| <= 1 + stability_tol``.
    executor : concurrent.futures.Executor, optional
        For a FrequencyResponse: refine the points in parallel (as in :func:`hbcore.response_map`).
    max_periods : int or None
        Budget of integrated periods (each period-map or Jacobian evaluation integrates one; a
        converging refinement takes 5-60); beyond it the status is ``'BUDGET'``.  ``None``: no cap.
    max_time : float or None
        Wall-time budget in seconds (checked after every integrated piece); ``'BUDGET'`` beyond
        it.  ``None`` (default): no cap.  A far-off seed used to integrate for many minutes.

    Returns
    -------
    Solution or list of Solution
        Of a nonlinear-mode point (a ``ModeSolution``): the exact EPMC orbit at the same modal
        amplitude, ω and ξ unknown (:func:`hbcore.orbit.exact_mode.refine_mode`); of a
        ``NonlinearMode``: the curve with ``exact`` set (:func:`~hbcore.orbit.exact_mode.refine_curve`).
        Otherwise ``coefficients`` of the exact orbit (its harmonics up to the basis', by quadrature over
        its integrator steps), ``multipliers``, ``stable``, ``events``, ``stick_fraction`` (per
        switching element) and ``orbit`` (:class:`PeriodicOrbit`).  Every measure is the exact
        orbit's: ``rms``, ``rms_ac`` and ``mean`` by quadrature of the orbit (not Parseval over
        the truncated coefficients), ``displacement``, ``velocity`` and ``time_series`` from its
        dense trajectory, ``amplitudes`` from its harmonics; ``acceleration`` and
        ``dissipated_energy()`` are still the series' (harmonic balance's) on the basis.
        Status ``'CONVERGED'``, ``'STUCK_CONTINUUM'``, ``'ZENO'``, ``'BUDGET'`` (``max_periods``
        or ``max_time`` ran out) or Newton's failure status.

    Raises
    ------
    ValueError
        For an unconverged seed or a solution without its problem.
    """
    from ..modal import NonlinearMode
    from ..results import FrequencyResponse, ModeSolution, Solution

    executor = _validate.executor("executor", executor)
    kw = dict(tol=tol, rtol=rtol, atol=atol, n_harmonics=n_harmonics, max_iter=max_iter, max_events=max_events,
              stability_tol=stability_tol, max_periods=max_periods, max_time=max_time)
    if isinstance(solution, NonlinearMode):
        return _REFINERS["mode_curve"](solution, **kw)
    if isinstance(solution, FrequencyResponse):
        points = [solution.solution(i) for i in range(solution.n_points)]
        if executor is None:
            return [refine(s, **kw) if s.success else _failed_seed(s) for s in points]
        futures = [executor.submit(_refine_or_fail, s, kw) for s in points]
        return [f.result() for f in futures]
    if not isinstance(solution, Solution):
        raise TypeError(f"`solution` must be an hbcore.Solution or FrequencyResponse, got {type(solution).__name__}.")
    if isinstance(solution, ModeSolution):
        return _REFINERS["mode"](solution, **kw)  # a nonlinear-mode point: ω and ξ are unknowns too
    if not solution.success:
        raise ValueError(
            f"`solution` did not converge (status {solution.status}: {solution.message}); refine needs a "
            "converged harmonic-balance seed — re-solve it (more harmonics, a better start) first."
        )
    if solution.problem is None:
        raise ValueError("`solution` carries no problem (system); solve it with hbcore.solve.")
    tol, max_iter, max_periods, max_time = checked_budget(tol, max_iter, max_periods, max_time)
    # the segment exponentials and Newton's solves are small matrices: BLAS threads only cost
    # (a 103 x 103 inverse took 0.36 s with them at load 9, under 1 ms without)
    with single_threaded_blas():
        return _refine_point(solution, tol, rtol, atol, n_harmonics, max_iter, max_events, stability_tol,
                             max_periods, max_time)


def _refine_point(solution, tol, rtol, atol, n_harmonics, max_iter, max_events, stability_tol, max_periods, max_time):
    """:func:`refine` of one converged harmonic-balance point (arguments checked there)."""
    from ..results import Solution

    t_start = time.perf_counter()
    system = solution.problem.system
    basis = solution.basis
    omega = solution.omega
    H = basis.n_harmonics if n_harmonics is None else _validate.positive_int("n_harmonics", n_harmonics)
    out_basis = basis if H == basis.n_harmonics else FourierBasis(H, basis.subharmonic)
    hyb = HybridSystem(system, omega, basis.subharmonic)
    flow = PeriodFlow(hyb, rtol=rtol, atol=atol, max_events=max_events)
    flow.budget = (max_periods, None if max_time is None else time.monotonic() + max_time)
    y0 = seed_state(solution, hyb)
    scale = 1.0 + float(np.max(np.abs(y0)))
    status, message, n_iter, norms = "CONVERGED", "exact periodic orbit found (event-driven shooting)", 0, []
    orbit = None
    try:
        fun, jac = shooting_problem(flow)
        first = fun.run(y0)
        if first["fully_stuck"]:
            found = stuck_member(hyb, rtol=rtol, atol=atol)
            if found is not None:
                ys, sflow = found
                resid = float(np.max(np.abs(sflow.run(ys, locked=True)["y"] - ys)))
                orbit = _orbit_from_run(sflow, ys, {"locked": True}, resid)
                status, message = STUCK_STATUS, STUCK_MESSAGE
                norms = [resid / scale]
        if orbit is None:
            res = _newton(lambda y: fun(y) / scale, y0, jac=lambda y: jac(y) / scale,
                          options=Newton(ftol=tol, max_iter=max_iter, xtol=1e-15))
            n_iter, norms = res.n_iter, list(res.residual_norms)
            rec = fun.run(res.x)
            orbit = _orbit_from_run(flow, res.x, {}, res.residual_norm * scale, rec=rec)
            held = rec.get("stuck_states", np.zeros(0, dtype=int))
            if res.success and rec.get("state_stuck") and not hyb.switching:
                status, message = STUCK_STATUS, STATE_STUCK_MESSAGE
            elif res.success and held.size:
                message = (f"exact periodic orbit found (event-driven shooting); {held.size} of {hyb.n_states} "
                           "internal states (sliders) stick the whole period, so their positions are free in an "
                           "interval: held at the harmonic-balance seed's (multiplier 1 each)")
            if orbit.fully_stuck:
                found = stuck_member(hyb, rtol=rtol, atol=atol)
                if found is not None:
                    ys, sflow = found
                    orbit = _orbit_from_run(sflow, ys, {"locked": True}, orbit.residual)
                    status, message = STUCK_STATUS, STUCK_MESSAGE
            elif not res.success:
                status = res.status.name
                message = f"shooting did not converge: {res.message} (|R| = {res.residual_norm:.3e})"
    except ZenoError as exc:
        return replace(solution, success=False, status="ZENO", message=str(exc),
                       time=time.perf_counter() - t_start, n_iter=n_iter)
    except BudgetError as exc:  # a far-off seed: say so rather than integrate for many minutes
        return replace(solution, success=False, status="BUDGET",
                       message=f"not refined: {exc} ({flow.n_fev} right-hand-side evaluations); raise the "
                               "budget or start from a closer harmonic-balance seed",
                       time=time.perf_counter() - t_start, n_iter=n_iter)
    coef = orbit.coefficients(out_basis, omega)
    mu = orbit.multipliers
    converged = status in ("CONVERGED", STUCK_STATUS)
    from .harmonic import HBProblem

    return Solution(
        omega=omega, coefficients=coef, basis=out_basis, success=converged, status=status, message=message,
        n_iter=int(n_iter), n_fev=int(flow.n_fev), n_jev=int(n_iter), residual_norms=np.asarray(norms, dtype=float),
        time=time.perf_counter() - t_start,
        problem=solution.problem if out_basis is basis else HBProblem(system, out_basis),
        # a shooting that did not close has no orbit to judge: its iterate's multipliers, events and
        # stick fractions stay on `orbit` (for diagnosis), the Solution shows none of them
        multipliers=mu if converged else None,
        stable=bool(np.all(np.abs(mu) <= 1.0 + stability_tol)) if converged else None,
        events=orbit.events if converged else None, stick_fraction=orbit.stick_fraction if converged else None,
        orbit=orbit,
    )


def _failed_seed(solution):
    return replace(solution, message=f"not refined: the harmonic-balance seed did not converge ({solution.status})")


def _refine_or_fail(solution, kw):
    return refine(solution, **kw) if solution.success else _failed_seed(solution)
