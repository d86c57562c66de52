"""Layer: analysis.  :class:`BifurcationCurve`, the result of :func:`hbcore.bifurcation_curve`."""

from dataclasses import dataclass, field

import numpy as np

from ...curves import ContinuationCurve, PointCounts
from ...status import Status, store_status

__all__ = ["BifurcationCurve"]


@dataclass(frozen=True)
class BifurcationCurve(PointCounts, ContinuationCurve):
    """A bifurcation followed in a second parameter λ (``m`` points): a :class:`~hbcore.Curve`.

    Attributes
    ----------
    kind : str
        ``'fold'``, ``'period_doubling'``, ``'neimark_sacker'``, ``'hopf'``, ... (the condition).
    parameter : str
        Name of λ (a law parameter's name, or ``'family'`` for a callable).
    values : ndarray, shape (m,)
        λ per point.
    omega : ndarray, shape (m,)
        Excitation frequency Ω of the bifurcating orbit (a Hopf point's: the frequency ω of the
        cycle born there).
    mu : ndarray, shape (m,)
        The start branch's own parameter per point (``omega`` itself for forced responses; the
        ``find_hopf`` parameter for a Hopf curve).
    coefficients : ndarray, shape (m, n_dof, n_coef)
        The orbit per point (a Hopf point's: the equilibrium as the mean).
    basis : FourierBasis
    rms, rms_ac : ndarray, shape (m,) or (m, n_dof)
    special_points : tuple of ResponseSpecialPoint
        Codimension-2 points and turning points of the curve in λ: ``'cusp'`` (a fold curve
        turning in λ, where two folds merge), ``'turning_point'``, the condition's own
        (``'bogdanov_takens'``, ``'fold_hopf'``, ...) and ``'corner'`` (a kink of a non-smooth
        law the curve crossed).  ``value`` is λ, ``omega`` Ω there.
    extra : mapping of str to ndarray, shape (m,)
        Per-point values of the condition (e.g. ``'theta'``, the Neimark–Sacker angle).
    newton_iterations, step_kind, on_grid
        Of the continuation (:class:`~hbcore.Branch`).
    status : Status
        ``FINISHED`` or ``FAILED`` (the continuation's; ``curve_status`` is ``PARTIAL`` when it
        stopped early with its points, ``FAILED`` without).
    message : str
    success : bool
    n_fev, n_jev : ndarray of int, shape (m,)
        Residual and Jacobian evaluations per point (of the continuation, :class:`~hbcore.Branch`;
        ``total_fev``, ``total_jev`` their sums).
    n_steps, n_failed_steps : int
    time : float
    branch : Branch
        The generic continuation result (tangents, raw special points).
    condition : DefiningCondition
        What built the curve (:meth:`solution` asks it for the orbit).
    refined : tuple of Solution or None
        With ``refine=True``: the exact orbit (:func:`hbcore.refine`) at each point's (λ, Ω).
    """

    kind: str
    parameter: str
    values: np.ndarray
    omega: np.ndarray
    mu: np.ndarray = field(repr=False)
    coefficients: np.ndarray = field(repr=False)
    basis: object = field(repr=False)
    rms: np.ndarray = field(repr=False)
    rms_ac: np.ndarray = field(repr=False)
    special_points: tuple
    newton_iterations: np.ndarray = field(repr=False)
    step_kind: np.ndarray = field(repr=False)
    on_grid: np.ndarray = field(repr=False)
    status: Status
    message: str
    success: bool
    extra: dict = field(default_factory=dict, repr=False)
    n_steps: int = 0
    n_failed_steps: int = 0
    time: float = 0.0
    branch: object = field(default=None, repr=False, compare=False)
    condition: object = field(default=None, repr=False, compare=False)
    refined: tuple = field(default=None, repr=False, compare=False)

    stable = None

    def __post_init__(self):
        store_status(self)

    @property
    def n_points(self):
        return int(self.values.size)

    def points(self, kind):
        """Special points of one kind."""
        return tuple(p for p in self.special_points if p.kind == kind)

    @property
    def cusps(self):
        """The ``'cusp'`` points (a fold curve turning in λ: the end of the hysteresis)."""
        return self.points("cusp")

    def solution(self, i):
        """The orbit of point ``i``: a :class:`~hbcore.Solution` (its ``problem`` at ``values[i]``)."""
        i = int(i)
        if not -self.n_points <= i < self.n_points:
            raise IndexError(f"point {i} of a curve of {self.n_points} points")
        return self.condition.solution(np.asarray(self.branch.x[i]), float(self.values[i]))

    def table(self):
        """:meth:`hbcore.Curve.table` with ``mu`` (where it is not Ω) and the ``extra`` columns."""
        rows = super().table()
        same = np.array_equal(self.mu, self.omega)
        for i, row in enumerate(rows):
            if not same:
                row["mu"] = float(self.mu[i])
            for k, v in self.extra.items():
                row[k] = float(v[i])
        return rows

    def plot(self, ax=None, **options):
        """The curve in the (λ, Ω) plane, as a bifurcation diagram: special points marked and
        named (cusps as ``^``); returns the Axes."""
        from ...plot import plot_bifurcation_curve

        return plot_bifurcation_curve(self, ax, **options)

    def __repr__(self):
        span = f"[{self.values.min():.6g}, {self.values.max():.6g}]" if self.n_points else "[]"
        kinds = {}
        for p in self.special_points:
            kinds.setdefault(p.kind, []).append(f"{p.value:.6g}")
        sp = "; ".join(f"{k} at {', '.join(v)}" for k, v in kinds.items()) or "none"
        return (f"<BifurcationCurve {self.kind} in {self.parameter} {span}: {self.n_points} points, "
                f"status={str(self.status).lower()!r}; special points: {sp}>")
