"""Layer: results.  Result objects.

All results are frozen dataclasses with a status, a message and work counters.  Measures of a
1-DOF system are scalars (or arrays over the frequency points); for ``n_dof > 1`` they gain a
trailing dof axis.  Coefficients always keep the dof axis: shape ``(n_dof, n_coef)`` per point
(layout of :mod:`hbcore.fourier`).

RMS convention: ``rms`` is taken over one full response period ``2πν/Ω`` *with* the mean
(``sqrt(a0² + ½Σ(a_s² + a_c²))``); ``rms_ac`` removes the mean.  Both come from the
coefficients by Parseval, so they are exact for the truncated series; of a refined
:class:`Solution` (``orbit`` set, :func:`hbcore.refine`) they are the exact orbit's, by
quadrature of its trajectory.

A result that is not an answer (``status.ok`` False) measures NaN everywhere and keeps the
iterate its solver stopped at as ``last_iterate``.
"""

from dataclasses import KW_ONLY, dataclass, field

import numpy as np

from .curves import SweepCurve, SweepPoints, alias, as_measure as _as_measure, per_dof
from .status import NOT_AN_ANSWER, Status, hold_iterate, iterate, store_status  # noqa: F401 (iterate: its old home)
from .time_results import TimeSolution  # the result of time integration (its own module)

__all__ = ["Solution", "ModeSolution", "FrequencyResponse", "ResponseSpecialPoint", "TimeSolution"]


#: Error estimators behind ``error_estimate()``, registered by :mod:`hbcore.accuracy` when it is
#: imported (``import hbcore`` does).  Results sit below the solvers in the data flow, so they
#: never import them: the dependency points from accuracy to results, not back.
_ESTIMATORS = {}


def register_estimator(kind, function):
    """Register ``function(result, **options)`` as the ``error_estimate`` of ``kind``
    (``'solution'`` or ``'response'``)."""
    if kind not in ("solution", "response"):
        raise ValueError(f"`kind` must be 'solution' or 'response', got {kind!r}.")
    _ESTIMATORS[kind] = function


def _estimator(kind):
    try:
        return _ESTIMATORS[kind]
    except KeyError:
        raise RuntimeError("no error estimator registered: import hbcore (hbcore.accuracy registers it).") from None


@dataclass(frozen=True, kw_only=True)
class PointWork:
    """What every point result keeps of its solve, keyword-only after the result's own fields.

    Shared by :class:`Solution` and :class:`~hbcore.analysis.TorusSolution` (one definition of
    the counters, so they are spelt and defaulted alike), with the ``__post_init__`` both need:
    ``status`` stored as a :class:`~hbcore.Status` and the coefficients of a result that is not
    an answer held as ``last_iterate`` (:func:`hold_iterate`).

    Attributes
    ----------
    n_iter, n_fev, n_jev : int
        Newton steps, residual and Jacobian evaluations.
    residual_norms : ndarray
        ``‖R‖∞/scale`` at the start and after every Newton step.
    time : float
        Wall time of the solve in seconds.
    problem : object or None
        The problem that was solved.
    last_iterate : ndarray, shape (n_dof, n_coef), or None
        Of a result that is not an answer: the iterate the solver stopped at; ``None`` for an answer.
    """

    n_iter: int = 0
    n_fev: int = 0
    n_jev: int = 0
    residual_norms: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    time: float = 0.0
    problem: object = field(default=None, repr=False, compare=False)
    last_iterate: np.ndarray = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        store_status(self)
        hold_iterate(self, self.status.ok)

    converged = alias("success", "Alias of ``success``.")

    @property
    def residual_norm(self):
        """Final scaled residual norm ``residual_norms[-1]``."""
        return float(self.residual_norms[-1]) if len(self.residual_norms) else float("nan")


@dataclass(frozen=True)
class Solution(PointWork):
    """A periodic steady state found by harmonic balance.

    Attributes
    ----------
    omega : float
    coefficients : ndarray, shape (n_dof, n_coef)
        NaN when the result is not an answer (``status.ok`` False: the solve did not converge,
        a limit cycle fell onto the equilibrium, ...), so every measure (``rms``, ``amplitudes``,
        ``displacement``, ``dissipated_energy()``, ...) is NaN then.
    basis : FourierBasis
    success : bool
        ``True`` only when Newton met its residual tolerance.  Alias: ``converged``.
    status : Status
        How the solve ended (:class:`~hbcore.Status`: the :class:`~hbcore.NewtonStatus` of the
        same name, ``NOT_RUN``, or a solver's own outcome such as ``EQUILIBRIUM``); any name
        passed in is converted, and it compares equal to its name (``status == 'CONVERGED'``).
    message : str
    n_iter : int
        Newton steps.
    residual_norms : ndarray
        ``‖R‖∞/scale`` at the start and after every Newton step (scale = the forcing amplitude,
        or 1), so ``residual_norms[0]`` is the residual of the initial guess.
    time : float
        Wall time of the solve in seconds.
    multipliers : ndarray of complex, shape (2·n_dof,) or None
        Floquet multipliers of the exact orbit (:func:`hbcore.refine`), by decreasing modulus.
    stable : bool or None
        Every ``|μ| <= 1 + tol`` (``None`` when not computed).
    events : tuple of dict or None
        Switching events of one period of the exact orbit (time, element, kind, from, to).
    stick_fraction : ndarray, shape (n_switching,) or None
        Fraction of the period each switching element sticks.
    orbit : PeriodicOrbit or None
        The exact orbit (state, monodromy, dense trajectory) behind a refined solution.
    last_iterate : ndarray, shape (n_dof, n_coef), or None
        Of a result that is not an answer: the iterate the solver stopped at (for diagnosis or
        as a start, ``solve(..., x0=sol.last_iterate)``; never a steady state).  ``None`` for an
        answer.
    """

    omega: float
    coefficients: np.ndarray
    basis: object
    success: bool
    status: Status  # a PointStatus
    message: str
    # n_iter, n_fev, n_jev, residual_norms, time, problem, last_iterate: PointWork; everything
    # after ``message`` is keyword-only (a seventh positional argument was n_iter: it fails now
    # instead of landing in another field)
    _: KW_ONLY
    # periodic-orbit layer (hbcore.refine); None for plain harmonic balance
    multipliers: np.ndarray = field(default=None, repr=False, compare=False)
    stable: bool = None
    events: tuple = field(default=None, repr=False, compare=False)
    stick_fraction: np.ndarray = field(default=None, repr=False, compare=False)
    orbit: object = field(default=None, repr=False, compare=False)

    @property
    def n_dof(self):
        """Number of degrees of freedom."""
        return self.coefficients.shape[0]

    @property
    def period(self):
        """Response period ``2πν/Ω``."""
        return self.basis.period(self.omega)

    @property
    def _exact(self):
        """The exact orbit behind a refined answer (its measures are the orbit's), else ``None``."""
        return self.orbit if self.orbit is not None and self.status.ok else None

    @property
    def rms(self):
        """RMS over one response period, mean included; float for 1 DOF, (n_dof,) otherwise.

        Of a refined solution (``orbit`` set) the exact orbit's, by quadrature over its
        integrator steps (:meth:`PeriodicOrbit.rms`), not the truncated series' (Parseval)."""
        if self._exact is not None:
            return _as_measure(self._exact.rms)
        return _as_measure(self.basis.rms(self.coefficients, include_mean=True))

    @property
    def rms_ac(self):
        """RMS with the mean removed (of a refined solution: the exact orbit's)."""
        if self._exact is not None:
            return _as_measure(self._exact.rms_ac)
        return _as_measure(self.basis.rms(self.coefficients, include_mean=False))

    @property
    def mean(self):
        """Mean value over one response period: ``a0`` (of a refined solution: the exact orbit's)."""
        if self._exact is not None:
            return _as_measure(self._exact.mean())
        return _as_measure(self.coefficients[:, 0])

    @property
    def amplitudes(self):
        """Harmonic amplitudes ``[|a0|, |a_1|, ..., |a_H|]``, shape (H+1,) or (n_dof, H+1) (of a
        refined solution: the exact orbit's harmonics, its ``coefficients`` being computed by
        quadrature of the orbit)."""
        amp = self.basis.amplitudes(self.coefficients)
        return amp[0] if amp.shape[0] == 1 else amp

    def displacement(self, tau):
        """``x(τ)`` at times ``tau``: shape (m,) for 1 DOF, (n_dof, m) otherwise (of a refined
        solution: the exact orbit's dense trajectory, not the series)."""
        if self._exact is not None:
            out = self._exact.displacement(np.ravel(tau).astype(float)).reshape((self.n_dof,) + np.shape(tau))
        else:
            phase = self.omega * np.asarray(tau, dtype=float) / self.basis.subharmonic
            out = self.basis.evaluate(self.coefficients, phase)
        return out[0] if out.shape[0] == 1 else out

    def velocity(self, tau):
        """``x'(τ)`` at times ``tau`` (same shapes as :meth:`displacement`; of a refined solution
        the exact orbit's)."""
        if self._exact is not None:
            out = self._exact.velocity(np.ravel(tau).astype(float)).reshape((self.n_dof,) + np.shape(tau))
        else:
            phase = self.omega * np.asarray(tau, dtype=float) / self.basis.subharmonic
            out = self.omega * self.basis.evaluate(self.basis.differentiate(self.coefficients), phase)
        return out[0] if out.shape[0] == 1 else out

    def acceleration(self, tau):
        """``x''(τ)`` at times ``tau`` (same shapes as :meth:`displacement`; of a refined solution
        the exact orbit's, from its vector field in the mode set of each time)."""
        if self._exact is not None:
            out = self._exact.acceleration(np.ravel(tau).astype(float)).reshape((self.n_dof,) + np.shape(tau))
            return out[0] if out.shape[0] == 1 else out
        phase = self.omega * np.asarray(tau, dtype=float) / self.basis.subharmonic
        out = self.omega**2 * self.basis.evaluate(self.basis.differentiate(self.coefficients, 2), phase)
        return out[0] if out.shape[0] == 1 else out

    def time_series(self, n_points=512):
        """``(tau, x, x')`` on ``n_points`` equally spaced times over one response period."""
        tau = np.arange(n_points) * self.period / n_points
        return tau, self.displacement(tau), self.velocity(tau)

    def dissipated_energy(self, element=None):
        """Energy dissipated per response period by the nonlinear elements, Eq. (13).

        ``∫₀ᵀ f_e(τ) x_e'(τ) dτ`` evaluated with the element law at the AFT samples (the
        rectangle rule is exact for the trigonometric polynomial ``x'`` against the sampled law).
        Of a refined solution the exact orbit's (:meth:`hbcore.PeriodicOrbit.dissipated_energy`).

        Parameters
        ----------
        element : int, optional
            Index of one element; default the sum over all.
        """
        if self.problem is None:
            raise ValueError("this Solution carries no problem; re-solve it with hbcore.solve.")
        if not self.status.ok:  # no state: no energy (the iterate's would be a number it did not earn)
            return float("nan")
        if self._exact is not None:
            return float(np.sum(self._exact.dissipated_energy()[slice(None) if element is None else element]))
        samples = self.problem.element_samples(self.coefficients.ravel(), self.omega)
        idx = range(len(samples)) if element is None else [element]
        total = 0.0
        for i in idx:
            x, v, forces = samples[i]
            # one input: (K,); several inputs: (m, K), summed over the inputs
            total += float(np.sum(np.mean(np.asarray(forces.force) * v, axis=-1))) * self.period
        return total

    def error_estimate(self, **options):
        """A-posteriori truncation-error estimate of ``rms`` (:func:`hbcore.accuracy.estimate_error`)."""
        return _estimator("solution")(self, **options)

    def __repr__(self):
        if not self.status.ok:
            return (
                f"<Solution Ω={self.omega:.6g}: NOT converged ({self.status}) after {self.n_iter} Newton steps, "
                f"|R|={self.residual_norm:.2e}: {NOT_AN_ANSWER}; Nh={self.basis.n_harmonics}, "
                f"ν={self.basis.subharmonic}>"
            )
        state = "converged" if self.success else f"an answer that missed a target ({self.status})"
        rms = np.atleast_1d(self.rms)
        return (
            f"<Solution Ω={self.omega:.6g}: {state} in {self.n_iter} Newton steps, "
            f"|R|={self.residual_norm:.2e}, rms={np.array2string(rms, precision=6)}, "
            f"Nh={self.basis.n_harmonics}, ν={self.basis.subharmonic}>"
        )


@dataclass(frozen=True, kw_only=True)
class ModeSolution(Solution):
    """A point of a nonlinear mode (:func:`hbcore.nonlinear_mode`): a :class:`Solution` with ``omega``
    the modal frequency and the HB ``coefficients`` of the orbit; its ``problem`` the
    :class:`~hbcore.HBProblem` with damping ``C − 2ξωM`` (the orbit is an ordinary periodic orbit of it).

    Attributes (keyword-only): ``damping_ratio`` ξ (0 for a conservative system);
    ``modal_amplitude`` ``a`` under ``amplitude_definition`` (``'all'``: ``a² = Σ_{n≥1} ψₙᴴMψₙ``,
    ``'first'``: harmonic 1; :func:`hbcore.orbit.modal.modal_amplitude`); ``mode``, the linear
    mode the curve started from (by increasing frequency); ``free_system``, the unforced system
    as given (without ``−2ξωM q'``).
    """

    damping_ratio: float = float("nan")
    modal_amplitude: float = float("nan")
    amplitude_definition: str = "all"
    mode: int = 0
    free_system: object = field(default=None, repr=False, compare=False)

    def __repr__(self):
        head = f"<ModeSolution mode {self.mode}, a={self.modal_amplitude:.6g} ({self.amplitude_definition})"
        if not self.status.ok:
            return f"{head}: NOT converged ({self.status}): {NOT_AN_ANSWER}>"
        return (f"{head}: ω={self.omega:.10g}, ξ={self.damping_ratio:.6g}, {self.n_iter} Newton steps, "
                f"|R|={self.residual_norm:.2e}, Nh={self.basis.n_harmonics}>")


@dataclass(frozen=True)
class ResponseSpecialPoint:
    """A fold, a bifurcation or a user test-function zero on a response curve.

    Attributes
    ----------
    kind : str
        ``'fold'``, ``'branch_point'``, ``'period_doubling'``, ``'neimark_sacker'``, or the name
        of a user test function.
    index : int
        The point lies between the curve's points ``index`` and ``index + 1``.
    value : float
        Parameter value λ.
    omega : float
    coefficients : ndarray, shape (n_dof, n_coef)
    multiplier : complex or None
        The critical Floquet multiplier at the located point (``None`` without stability).
    stability_change : bool or None
        Whether ``stable`` differs between the two bracketing points.
    located : bool
        False when the location solve failed (then the point is an interpolation).
    raw : SpecialPoint or None
        The generic continuation's point behind it (continuations; ``None`` on sweeps).

    ``lam`` (= ``value``), ``x`` and ``data`` read as on the generic
    :class:`~hbcore.SpecialPoint` (``x``: the continuation's unknowns, of a limit cycle with ω
    last; ``data``: its bracket, tangent and test values, empty without ``raw``).
    """

    kind: str
    index: int
    value: float
    omega: float
    coefficients: np.ndarray = field(repr=False)
    multiplier: complex = None
    stability_change: bool = None
    located: bool = True
    raw: object = field(default=None, repr=False, compare=False)

    @property
    def bracket(self):
        return (self.index, self.index + 1)

    lam = alias("value", "``value`` (the generic :class:`~hbcore.SpecialPoint`'s name).")

    @property
    def x(self):
        """The continuation's unknowns at the point (``raw.x``), else the flat ``coefficients``."""
        return self.raw.x if self.raw is not None else self.coefficients.ravel()

    @property
    def data(self):
        """``raw.data`` (bracket, tangent, test values), or an empty mapping."""
        return self.raw.data if self.raw is not None else {}


@dataclass(frozen=True)
class FrequencyResponse(SweepPoints, SweepCurve):
    """A frequency sweep: one :class:`Solution`-like record per Ω, stored as arrays.

    A :class:`~hbcore.Curve` (``parameter`` ``'omega'``, ``values`` = ``omega``, ``n_iter`` =
    ``iterations``, ``point_status`` = ``status``, ``curve_status``, ``table``/``to_csv``).
    The result of :func:`hbcore.frequency_response` and of :func:`hbcore.adaptive_response`
    (harmonics chosen per point; ``hbcore.AdaptiveResponse`` is this class): a sweep whose
    points used different harmonic counts holds them zero-padded into its largest ``basis``,
    which is exact (the same trigonometric polynomial, the same measures by Parseval).

    Attributes
    ----------
    omega : ndarray, shape (m,)
    coefficients : ndarray, shape (m, n_dof, n_coef)
        NaN at points that are not answers (``point_status[i].ok`` False: the solve did not
        converge), so every measure (``rms``, ``amplitudes``, ...) is NaN there and a plot
        leaves a gap instead of drawing an iterate.
    basis : FourierBasis
        The basis of ``coefficients`` (of an adaptive sweep: the largest level it used).
    converged : ndarray of bool, shape (m,)
        Alias ``success`` per point; the whole sweep's ``success`` is ``converged.all()``.  Of
        an adaptive sweep: the point also met ``rtol`` (``TOLERANCE_NOT_MET`` points are
        answers that missed it, and keep their numbers).
    iterations : ndarray of int, shape (m,)
        Newton steps per point, retries included (``n_iter``).
    n_fev, n_jev : ndarray of int, shape (m,), or None
        Residual and Jacobian evaluations per point (every one of the sweep on the point it served).
    residual : ndarray, shape (m,)
        Final scaled residual norm per point.
    times : ndarray, shape (m,)
        Wall time per point (s).
    retries : ndarray of int, shape (m,)
        How many fall-backs (restart, sub-steps, homotopy) each point needed.
    status : SweepStatus
        How the sweep ended, ``CONVERGED``/``PARTIAL``/``FAILED`` (= ``curve_status``:
        ``status == 'PARTIAL'``, ``str(status)``), and per point as before: ``status[i]``,
        iteration and ``len`` give the points' :class:`~hbcore.Status` (= ``point_status``;
        a sequence of names passed in is converted).
    message : str
    raw_coefficients : ndarray, shape (m, n_dof, n_coef), or None
        The last Newton iterate of every point, converged or not (for diagnosis only).
    special_points : tuple of ResponseSpecialPoint
        Folds passed by the sweep (``folds='follow'``), ordered along the sweep.
    jumped : ndarray of bool, shape (m,), or None
        Points reached through a fold: the sweep's state jumped to another part of the curve
        just before them (the hysteresis jump of a quasi-static sweep).  Of an adaptive sweep: those of its
        lowest level (whose folds, located at ``n_min`` harmonics, are its ``special_points``).
    crossings : ndarray of int, shape (m,), or None
        Pseudo-arclength fold crossings the sweep attempted before each point (``folds='follow'``;
        their Newton steps are in ``iterations``): zero everywhere on a curve without folds.
    coarse_iterations : ndarray of int, shape (m,), or None
        Newton steps of the multilevel predictor's coarse level per point (included in
        ``iterations``); ``None`` when the sweep ran without it.
    n_harmonics : ndarray of int, shape (m,)
        Harmonic count each point was solved with: ``basis.n_harmonics`` everywhere on a plain
        sweep (the default), the level each point stopped at on an adaptive one.
    estimate : ndarray, shape (m,), or None
        Adaptive sweeps: the estimated absolute rms error per point (of the largest rms over the
        DOFs; ``inf`` where a level failed).  ``None`` on plain sweeps
        (:meth:`error_estimate` computes one).
    solutions : tuple of Solution, or None
        Adaptive sweeps: each point's :class:`Solution` on its own basis (``None`` on plain
        sweeps; :meth:`solution` gives point ``i`` on ``basis``).
    """

    omega: np.ndarray
    # coefficients, basis, converged, iterations, residual, times, status (per point, compares
    # as the curve status), message, raw_coefficients, n_fev, n_jev: SweepPoints
    retries: np.ndarray
    problem: object = field(default=None, repr=False, compare=False)
    special_points: tuple = ()
    jumped: np.ndarray = field(default=None, repr=False)
    crossings: np.ndarray = field(default=None, repr=False)
    coarse_iterations: np.ndarray = field(default=None, repr=False)
    n_harmonics: np.ndarray = field(default=None, repr=False)
    estimate: np.ndarray = field(default=None, repr=False)
    solutions: tuple = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        super().__post_init__()
        if self.n_harmonics is None:  # one basis for every point
            nh = np.full(np.size(self.omega), self.basis.n_harmonics, dtype=int)
            nh.setflags(write=False)
            object.__setattr__(self, "n_harmonics", nh)

    @property
    def folds(self):
        """The special points of kind ``'fold'``."""
        return tuple(p for p in self.special_points if p.kind == "fold")

    def _measure(self, values):
        return values[..., 0] if values.shape[-1] == 1 else values

    @property
    def rms(self):
        """RMS (mean included) per point: (m,) for 1 DOF, (m, n_dof) otherwise."""
        return self._measure(self.basis.rms(self.coefficients, include_mean=True))

    @property
    def rms_ac(self):
        """RMS with the mean removed, per point."""
        return self._measure(self.basis.rms(self.coefficients, include_mean=False))

    @property
    def mean(self):
        """Mean value per point."""
        return self._measure(self.coefficients[..., 0])

    @property
    def amplitudes(self):
        """Harmonic amplitudes, shape (m, H+1) for 1 DOF, (m, n_dof, H+1) otherwise."""
        return per_dof(self.basis.amplitudes(self.coefficients))

    def table(self):
        """One dict per point (:meth:`hbcore.Curve.table`); an adaptive sweep adds its
        ``n_harmonics`` and ``estimate`` per point."""
        rows = super().table()
        if self.estimate is not None:
            for row, n, e in zip(rows, self.n_harmonics, self.estimate):
                row.update(n_harmonics=int(n), estimate=float(e))
        return rows

    def _point_message(self, i):
        if self.converged[i]:
            return "converged"
        if self.status[i].ok:  # an adaptive point that converged but missed rtol at n_max
            return f"point {i} converged but did not meet the accuracy target ({self.status[i]})"
        return f"point {i} did not converge ({self.status[i]})"

    def solution(self, i):
        """The :class:`Solution` of point ``i``."""
        return Solution(
            omega=float(self.omega[i]),
            coefficients=self.coefficients[i],
            basis=self.basis,
            success=bool(self.converged[i]),
            status=self.status[i],
            message=self._point_message(i),
            n_iter=int(self.iterations[i]),
            n_fev=0 if self.n_fev is None else int(self.n_fev[i]),
            n_jev=0 if self.n_jev is None else int(self.n_jev[i]),
            residual_norms=np.array([self.residual[i]]),
            time=float(self.times[i]),
            problem=self.problem,
            last_iterate=None if self.status[i].ok or self.raw_coefficients is None else self.raw_coefficients[i],
        )

    def plot(self, ax=None, **options):
        """Plot the sweep (:func:`hbcore.plot_response`): gaps where points failed, jumps dotted, folds marked."""
        from .plot import plot_response

        return plot_response(self, ax, **options)

    def error_estimate(self, **options):
        """Per-point truncation-error estimates of ``rms`` (:func:`hbcore.accuracy.estimate_errors`)."""
        return _estimator("response")(self, **options)

    def _nh_text(self):
        lo, hi = (int(np.min(self.n_harmonics)), int(np.max(self.n_harmonics))) if self.omega.size else (0, 0)
        return f"{hi}" if lo == hi else f"{lo}..{hi} per point"

    def __repr__(self):
        n_ok = int(np.sum(self.converged))
        return (
            f"<FrequencyResponse: {self.omega.size} points in Ω=[{self.omega.min():.4g}, {self.omega.max():.4g}], "
            f"{n_ok} converged, median {np.median(self.iterations) if self.omega.size else 0:.0f} Newton steps, "
            f"{1e3 * np.median(self.times) if self.omega.size else 0:.3g} ms/point, Nh={self._nh_text()}>"
        )
