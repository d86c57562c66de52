"""Layer: results.  The curve of a nonlinear mode, :class:`NonlinearMode` (its points: :class:`~hbcore.results.ModeSolution`).

:func:`hbcore.nonlinear_mode` computes them (the extended periodic motion concept, EPMC:
:mod:`hbcore.orbit.modal`); the equations, the amplitude definition and the synthesis of forced
responses are in ``docs/modes.md``.  Like every result here they hold data and draw it; the
problem of a point is built by the analysis layer (``problem_of``), never imported from it.
"""

from dataclasses import dataclass, field

import numpy as np

from .curves import Curve, SweepCurve, per_dof
from .results import ModeSolution
from .status import SweepStatus

__all__ = ["NonlinearMode"]


@dataclass(frozen=True)
class NonlinearMode(SweepCurve):
    """A nonlinear mode over a list of modal amplitudes (:func:`hbcore.nonlinear_mode`).

    A :class:`~hbcore.Curve` whose parameter is the modal amplitude ``a`` (``values`` =
    ``amplitude``); ``omega`` is the modal frequency, ``rms``/``rms_ac`` the orbit's (mean
    included / removed).  Points that did not converge are NaN in every measure (their last
    iterate is ``raw_coefficients``).

    Attributes
    ----------
    amplitude : ndarray, shape (m,)
        The modal amplitudes asked for.
    omega : ndarray, shape (m,)
        Modal frequency ω per point.
    damping_ratio : ndarray, shape (m,)
        Modal damping ratio ξ per point (exactly 0 for a conservative system: its computed value,
        zero to rounding, is ``unfolding``).
    coefficients : ndarray, shape (m, n_dof, n_coef)
        Harmonic-balance coefficients of each orbit (``A = aΨ``).
    basis : FourierBasis
    converged : ndarray of bool, shape (m,)
    iterations : ndarray of int, shape (m,)
        Newton steps per point, sub-steps included.
    residual : ndarray, shape (m,)
        Final scaled residual norm per point.
    times : ndarray, shape (m,)
    status : SweepStatus
        How the curve ended (``CONVERGED``/``PARTIAL``/``FAILED``) and, indexed, per point.
    message : str
    definition : {'all', 'first'}
        The modal-amplitude definition.
    mode : int
        The linear mode the curve started from (by increasing frequency).
    system : System
        The unforced system as given.
    special_points : tuple of ResponseSpecialPoint
        ``'fold'``: ω(a) has an extremum (located: ``value`` is ``a``); ``'internal_resonance'``:
        a higher harmonic's share of ``a²`` jumps between two points, or the amplitude turns
        (the curve cannot be followed in ``a`` there).
    unfolding : ndarray, shape (m,)
        ξ as solved (the unfolding parameter of a conservative system, zero to rounding).
    shares : ndarray, shape (m, H)
        Each harmonic's share of ``a²`` (definition ``'all'``).
    linear : tuple (float, float)
        The linear modal frequency and damping ratio the curve started from.
    raw_coefficients : ndarray, shape (m, n_dof, n_coef)
        Last iterate of every point, converged or not.
    problem_of : callable ``(damping_ratio, omega) -> OrbitProblem``
        The problem of a point (the damped system ``C − 2ξωM``), set by the analysis layer.
    """

    amplitude: np.ndarray
    omega: np.ndarray
    damping_ratio: np.ndarray
    coefficients: np.ndarray
    basis: object
    converged: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    times: np.ndarray
    status: SweepStatus
    message: str
    definition: str = "all"
    mode: int = 0
    system: object = field(default=None, repr=False, compare=False)
    special_points: tuple = ()
    unfolding: np.ndarray = field(default=None, repr=False)
    shares: np.ndarray = field(default=None, repr=False)
    linear: tuple = (float("nan"), float("nan"))
    raw_coefficients: np.ndarray = field(default=None, repr=False, compare=False)
    problem_of: object = field(default=None, repr=False, compare=False)

    parameter = "amplitude"

    def __post_init__(self):
        object.__setattr__(self, "status", SweepStatus(self.status))

    # ------------------------------------------------------------------ the Curve interface
    @property
    def values(self):
        """``amplitude`` (a sweep over the modal amplitude: ``n_iter`` is ``iterations``,
        ``point_status`` the per-point ``status``)."""
        return self.amplitude

    @property
    def n_points(self):
        return int(self.amplitude.size)

    @property
    def success(self):
        """Every point converged."""
        return bool(np.all(self.converged))

    @property
    def rms(self):
        """RMS of the orbit per point (mean included): (m,) or (m, n_dof)."""
        return per_dof(self.basis.rms(self.coefficients, include_mean=True))

    @property
    def rms_ac(self):
        """RMS with the mean removed, per point."""
        return per_dof(self.basis.rms(self.coefficients, include_mean=False))

    @property
    def amplitudes(self):
        """Harmonic amplitudes per point, (m, H+1) or (m, n_dof, H+1)."""
        return per_dof(self.basis.amplitudes(self.coefficients))

    @property
    def folds(self):
        """The special points of kind ``'fold'`` (extrema of ω(a))."""
        return tuple(p for p in self.special_points if p.kind == "fold")

    COLUMNS = {
        **Curve.COLUMNS,
        "amplitude": ("modal amplitude a (docs/modes.md: definition 'all' or 'first')", "displacement·√mass"),
        "omega": ("modal frequency ω", "rad per unit time"),
        "damping_ratio": ("modal damping ratio ξ", "dimensionless"),
    }

    def table(self):
        """One dict per point: ``amplitude``, ``omega``, ``damping_ratio``, ``rms``, ``rms_ac``,
        ``converged``, ``status``, ``n_iter``, ``stable`` (empty)."""
        rows = super().table()
        for row, xi in zip(rows, self.damping_ratio):
            row["damping_ratio"] = float(xi)
        return rows

    # ------------------------------------------------------------------ points
    def solution(self, i):
        """The :class:`ModeSolution` of point ``i`` (its ``problem`` the damped system at its ξ)."""
        ok = bool(self.status[i].ok)
        xi, om = float(self.damping_ratio[i]), float(self.omega[i])
        problem = self.problem_of(xi, om) if (ok and self.problem_of is not None) else None
        msg = "converged" if self.converged[i] else f"point {i} did not converge ({self.status[i]})"
        return ModeSolution(
            omega=om, coefficients=self.coefficients[i], basis=self.basis, success=bool(self.converged[i]),
            status=self.status[i], message=msg, n_iter=int(self.iterations[i]),
            residual_norms=np.array([self.residual[i]]), time=float(self.times[i]), problem=problem,
            last_iterate=None if ok or self.raw_coefficients is None else self.raw_coefficients[i],
            damping_ratio=xi, modal_amplitude=float(self.amplitude[i]), amplitude_definition=self.definition,
            mode=int(self.mode), free_system=self.system)

    def __len__(self):
        return self.n_points

    # ------------------------------------------------------------------ drawing
    def plot(self, ax=None, *, color=None, label=None, mark_special=True):
        """ω(a) and ξ(a) on a logarithmic amplitude axis, one above the other.

        Parameters
        ----------
        ax : pair of Axes, optional
            Where to draw ω and ξ (default a new figure with two rows sharing the amplitude).

        Returns
        -------
        (Axes, Axes)
            The ω axes and the ξ axes.  Failed points are gaps; folds of ω(a) are marked.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, (ax_w, ax_x) = plt.subplots(2, 1, sharex=True)
        else:
            ax_w, ax_x = ax
        a = self.amplitude
        ax_w.semilogx(a, self.omega, color=color, label=label)
        ax_x.semilogx(a, self.damping_ratio, color=color, label=label)
        if mark_special:
            for p in self.special_points:
                marker = "o" if p.kind == "fold" else "s"
                ax_w.plot([p.value], [p.omega], marker, color="k", mfc="none", label=p.kind)
        ax_w.set_ylabel("modal frequency ω")
        ax_x.set_ylabel("modal damping ratio ξ")
        ax_x.set_xlabel(f"modal amplitude a ({self.definition})")
        return ax_w, ax_x

    def __repr__(self):
        n_ok = int(np.sum(self.converged))
        span = f"a=[{self.amplitude.min():.4g}, {self.amplitude.max():.4g}]" if self.n_points else "no points"
        return (f"<NonlinearMode mode {self.mode}: {self.n_points} points in {span}, {n_ok} converged, "
                f"{len(self.special_points)} special points, Nh={self.basis.n_harmonics}>")
