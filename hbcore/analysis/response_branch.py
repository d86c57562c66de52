"""Layer: analysis.  The result of a continuation of harmonic-balance responses: :class:`ResponseBranch`.

A struct of arrays, one entry per point of the branch, with the :class:`~hbcore.Curve` interface
(``hbcore.CycleBranch`` is this class, for limit cycles).  :func:`hbcore.continue_response`
(:mod:`hbcore.analysis.branches`) and :func:`hbcore.continue_limit_cycle` build it; it imports
neither (what it needs to rebuild a point's problem comes with it, ``context``).
"""

from dataclasses import dataclass, field

import numpy as np

from .peaks import branch_peak
from ..curves import ContinuationCurve, PointCounts, alias, per_dof, point_index
from ..results import Solution
from ..stability import get_stability_method
from ..status import Status, store_status

__all__ = ["ResponseBranch"]


@dataclass(frozen=True)
class ResponseBranch(PointCounts, ContinuationCurve):
    """A response curve as a struct of arrays (``m`` points).

    A :class:`~hbcore.Curve`: every point is converged (``point_status`` all ``CONVERGED``),
    ``n_iter`` = ``newton_iterations``, ``curve_status`` ``CONVERGED`` when the continuation
    finished, ``PARTIAL`` when it stopped early with points, ``FAILED`` without.

    Attributes
    ----------
    parameter : str
        Name of the continued parameter (``'family'`` for a callable family).
    values : ndarray, shape (m,)
        Parameter value λ per point.
    omega : ndarray, shape (m,)
        Excitation frequency per point (``values`` when ``parameter == 'omega'``).
    coefficients : ndarray, shape (m, n_dof, n_coef)
        Layout of :mod:`hbcore.fourier`.
    basis : FourierBasis
    rms, rms_ac : ndarray, shape (m,) or (m, n_dof)
        RMS with and without the mean (convention of :mod:`hbcore.results`).
    stable : ndarray of bool, shape (m,), or None
        ``None`` when stability was not requested.
    multipliers : ndarray of complex, shape (m, 2·n_dof), or None
        Sorted by decreasing modulus per point.
    special_points : tuple of ResponseSpecialPoint
    newton_iterations : ndarray of int, shape (m,)
    step_kind : ndarray of str, shape (m,)
        ``'start'``, ``'arclength'``, ``'natural'`` or ``'located'`` (see :class:`~hbcore.Branch`).
    on_grid : ndarray of bool, shape (m,)
        Points exactly on a requested parameter value (the sweep grid, or an array ``span``).
    status : Status
        ``FINISHED`` or ``FAILED`` (of the continuation; compares equal to ``'finished'``).
    message, success
        From the continuation (``success`` only when it finished normally).
    stability_method : str or None
    n_fev, n_jev : ndarray of int, shape (m,)
        Residual and Jacobian evaluations per point (the continuation's, :class:`~hbcore.Branch`;
        the start's correction on the first point); ``total_fev``, ``total_jev`` their sums.
    n_steps, n_failed_steps : int
    time : float
        Wall time (s).
    branch : Branch
        The generic continuation result (tangents, arclength steps, raw special points).
    free_frequency : bool
        ``True`` for a branch of limit cycles (:func:`hbcore.continue_limit_cycle`;
        ``hbcore.CycleBranch`` is this class): ``omega`` is then an unknown per point, the
        cycle's frequency, and ``context`` is ``None`` (no ``problem(i)``).

    Also ``lam`` (= ``values``), ``period`` (``2πν/Ω`` per point) and ``amplitudes``.
    """

    parameter: str
    values: np.ndarray
    omega: np.ndarray
    coefficients: np.ndarray = field(repr=False)
    basis: object = field(repr=False)
    rms: np.ndarray = field(repr=False)
    rms_ac: np.ndarray = field(repr=False)
    stable: np.ndarray = field(repr=False)
    multipliers: np.ndarray = field(repr=False)
    special_points: tuple
    newton_iterations: np.ndarray = field(repr=False)
    step_kind: np.ndarray = field(repr=False)
    status: Status  # a CurveStatus
    message: str
    success: bool
    stability_method: str = None
    n_steps: int = 0
    n_failed_steps: int = 0
    time: float = 0.0
    branch: object = field(default=None, repr=False, compare=False)
    context: object = field(default=None, repr=False, compare=False)
    on_grid: np.ndarray = field(default=None, repr=False)
    free_frequency: bool = False

    def __post_init__(self):
        store_status(self)

    lam = alias("values", "``values``: the parameter per point (the generic :class:`~hbcore.Branch`'s name).")

    @property
    def period(self):
        """Response period ``2πν/Ω`` per point, shape (m,)."""
        return self.basis.period(self.omega)

    @property
    def amplitudes(self):
        """Harmonic amplitudes per point, (m, H+1) for 1 DOF, (m, n_dof, H+1) otherwise."""
        return per_dof(self.basis.amplitudes(self.coefficients))

    def plot(self, ax=None, **options):
        """Plot the branch (:func:`hbcore.plot_response`): stable solid, unstable dashed, points marked."""
        from ..plot import plot_response

        return plot_response(self, ax, **options)

    @property
    def n_points(self):
        return int(self.values.size)

    @property
    def folds(self):
        return tuple(p for p in self.special_points if p.kind == "fold")

    def points(self, kind):
        """Special points of one kind."""
        return tuple(p for p in self.special_points if p.kind == kind)

    @property
    def n_unstable(self):
        """Multipliers outside the unit circle per point, shape (m,) (needs stability)."""
        if self.multipliers is None:
            raise ValueError("this branch has no multipliers; pass `stability='hill'` or 'monodromy'.")
        # the method instance itself (a custom StabilityMethod need not be registered by name)
        method = self.context.stability if self.context is not None and self.context.stability is not None \
            else get_stability_method(self.stability_method)
        return np.array([method.n_unstable(mu) for mu in self.multipliers], dtype=int)

    def peak(self, measure="rms", *, dof=None, harmonic=None):
        """The peak of ``measure`` (``'rms'``, ``'rms_ac'``, ``'amplitude'`` of ``harmonic``, default 1)
        of ``dof`` along the branch, to the Newton tolerance: a ``PeakPoint``, the ``start`` of a peak
        curve (:func:`hbcore.bifurcation_curve`; :func:`hbcore.analysis.peaks.branch_peak`)."""
        return branch_peak(self, measure, dof=dof, harmonic=harmonic)

    def problem(self, i):
        """The :class:`~hbcore.HBProblem` of point ``i`` (for recomputing residuals, stability)."""
        if self.context is None:
            raise ValueError("this branch carries no problem family (a limit-cycle branch); rebuild the system "
                             "at `lam[i]` and use hbcore.HBProblem(system, branch.basis).")
        return self.context.problem_at(float(self.values[i]))

    def solution(self, i):
        """The :class:`~hbcore.Solution` of point ``i`` (converged): ``problem`` the HBProblem at
        ``values[i]`` (``None`` on a limit-cycle branch: no problem family), ``stable`` the verdict."""
        i = point_index(i, self.n_points)
        return Solution(
            omega=float(self.omega[i]), coefficients=self.coefficients[i], basis=self.basis, success=True,
            status=Status.CONVERGED, message=f"point {i} of a continuation in {self.parameter}",
            n_iter=int(self.newton_iterations[i]), n_fev=0 if self.n_fev is None else int(self.n_fev[i]),
            n_jev=0 if self.n_jev is None else int(self.n_jev[i]), stable=None if self.stable is None else bool(self.stable[i]),
            problem=self.problem(i) if self.context is not None else None)

    def solution_vector(self, i):
        """Flat coefficients of point ``i``, shape (n_dof·n_coef,)."""
        return self.coefficients[i].ravel().copy()

    def __repr__(self):
        kinds = {}
        for p in self.special_points:
            kinds.setdefault(p.kind, []).append(f"{p.value:.6g}")
        sp = "; ".join(f"{k} at {', '.join(v)}" for k, v in kinds.items()) or "none"
        stab = "" if self.stable is None else f", {int(np.sum(~self.stable))} unstable points ({self.stability_method})"
        span = f"[{self.values.min():.6g}, {self.values.max():.6g}]" if self.n_points else "[]"
        what = "limit cycles, " if self.free_frequency else ""
        return (f"<ResponseBranch {self.parameter} in {span}: {what}{self.n_points} points, status={str(self.status).lower()!r}"
                f"{stab}; special points: {sp}; Nh={self.basis.n_harmonics}, ν={self.basis.subharmonic}>")
