"""Layer: results.  The interface every curve result shares: :class:`Curve`.

hbcore computes curves several ways — a warm-started sweep, with one harmonic count or with the
count chosen per point (:class:`~hbcore.FrequencyResponse`; ``hbcore.AdaptiveResponse`` is that
class), continuation of harmonic-balance responses, forced or limit cycles
(:class:`~hbcore.ResponseBranch`; ``hbcore.CycleBranch`` is that class) or of any problem
(:class:`~hbcore.Branch`), quasi-periodic sweeps (:class:`~hbcore.TorusResponse`) and maps of sweeps (:class:`~hbcore.ResponseMap`).  They keep
their own fields (the data each method has), and they all read the same way through the members
below, so code written for one curve works on every other (scipy's one ``OdeResult`` and
BifurcationKit's one ``ContResult`` are the models).

Members of every curve (``m`` points; a :class:`~hbcore.ResponseMap` has shape
``(n_rows, n_omega)`` where a curve has ``(m,)``; the generic :class:`~hbcore.Branch` has all but
``omega``, ``rms`` and ``rms_ac``, being free of harmonic balance):

=================  ==========================================================================
``parameter``      name of the parameter along the curve (``'omega'`` for frequency sweeps)
``values``         its value per point, shape (m,)
``omega``          excitation (or cycle) frequency per point, shape (m,)
``rms``            rms per point, mean included, (m,) or (m, n_dof); **NaN where the point is
                   not an answer** (``point_status[i].ok`` is False)
``rms_ac``         rms with the mean removed, same shape and NaN rule
``converged``      bool mask, shape (m,)
``point_status``   :class:`~hbcore.Status` per point (read-only object array)
``curve_status``   one :class:`~hbcore.Status` for the curve: ``CONVERGED`` (every point),
                   ``PARTIAL`` (some points, or a continuation stopped early), ``FAILED``
``success``        ``curve_status is Status.CONVERGED`` (for continuations: finished normally)
``message``        what happened, in words
``n_iter``         Newton steps per point (retries included), int array (m,)
``n_fev``          residual evaluations per point (retries, start searches, fold crossings
                   included: they sum to every residual evaluation of the curve), int (m,)
``n_jev``          Jacobian evaluations per point, the same way, int (m,)
``special_points`` folds, bifurcations, user test-function zeros (empty where none are located)
``stable``         bool per point, or ``None`` where stability was not computed
``solution(i)``    the state of point ``i``: a :class:`~hbcore.Solution` (its kind on a torus
                   sweep, a mode, a map: ``solution(row, j)``; the generic ``Branch`` its
                   ``BranchPoint`` ``(x, λ)``)
``plot()``         :func:`hbcore.plot_response`: stable solid, unstable dashed, gaps at failures
``table()``        one dict per point (the columns above); ``to_csv(path)`` writes it atomically,
                   ``to_dataframe()`` gives it to pandas (optional extra)
=================  ==========================================================================

``status`` has one meaning on every result: how the whole computation ended.  On a sweep or a
map it is the curve status (``CONVERGED``/``PARTIAL``/``FAILED``, equal to ``curve_status``); on
a sweep it is a :class:`~hbcore.SweepStatus`, which also indexes and iterates per point as the
tuple it was before (existing code keeps working).  On a continuation it is ``FINISHED`` or
``FAILED`` (of the run: ``curve_status`` is ``PARTIAL`` when it stopped early).
``point_status`` and ``curve_status`` are the same on every type.

Four curve types remain, because four kinds of data remain (docs/results.md, "Why these four"):
one state per grid frequency (``FrequencyResponse``, whatever harmonic count each point used),
a continuation of harmonic-balance states in any parameter, with free or forced frequency
(``ResponseBranch``), a continuation of any problem (``Branch``: no harmonic balance), and
states on a 2-torus (``TorusResponse``: a 2-D frequency lattice per point).  ``ResponseMap``
and :class:`~hbcore.SteadyStates` are sets of curves.

This module is generic (no harmonic balance), so the continuation layer's ``Branch`` uses it too.
"""

import operator
from dataclasses import dataclass, field

import numpy as np

from .status import Status, SweepStatus, curve_status, point_array

__all__ = ["Curve", "SweepCurve", "ContinuationCurve", "PointCounts", "SweepPoints", "Status", "alias", "INTERFACE", "RESPONSE_INTERFACE",
           "SOLUTION_INTERFACE"]

#: The members every curve has, the generic :class:`~hbcore.Branch` included (a test checks every
#: curve type against these lists).
INTERFACE = ("parameter", "values", "converged", "point_status", "curve_status", "success", "message", "n_iter",
             "n_fev", "n_jev", "special_points", "stable", "plot", "table", "to_csv", "to_dataframe", "n_points",
             "solution")
#: And every response curve (all but the generic ``Branch``, which knows no harmonic balance: its
#: measure is ``norm`` and its ``record``).
RESPONSE_INTERFACE = INTERFACE + ("omega", "rms", "rms_ac")
#: The members every point result of a steady state has (:class:`~hbcore.Solution` and
#: :class:`~hbcore.analysis.TorusSolution`; a test checks both): its data, the solve's work
#: (``PointWork``), the measures and the states, and the optional views, ``None`` where a result
#: has none (``multipliers``, ``stable``: stability; ``events``, ``stick_fraction``, ``orbit``: a
#: refined exact orbit; ``period``: a quasi-periodic state has none).
SOLUTION_INTERFACE = ("omega", "coefficients", "basis", "success", "status", "message", "n_iter", "n_fev",
                      "n_jev", "residual_norms", "time", "problem", "last_iterate", "converged", "residual_norm",
                      "n_dof", "period", "rms", "rms_ac", "mean", "amplitudes", "displacement", "velocity",
                      "acceleration", "time_series", "multipliers", "stable", "events", "stick_fraction", "orbit")


def alias(name, doc=None):
    """A read-only property that reads the attribute ``name``: another spelling of a field (the
    one every result shares, e.g. ``n_iter`` for ``iterations``, or an older one kept)."""
    return property(operator.attrgetter(name), doc=doc or f"``{name}``.")


def point_index(i, n_points):
    """``i`` as an index of a curve's ``n_points`` points (negative from the end), or an
    ``IndexError`` naming the value and the range (what every ``curve.solution(i)`` takes)."""
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
        raise TypeError(f"`i` must be an integer point index, got {i!r}.")
    if not -n_points <= i < n_points:
        raise IndexError(f"`i` = {i} is outside the curve's {n_points} points (0 .. {n_points - 1}, or negative from the end).")
    return int(i) % n_points


def as_measure(arr):
    """A per-DOF measure of one point: a float for one DOF, else the (n_dof,) array."""
    arr = np.asarray(arr, dtype=float)
    return float(arr[0]) if arr.shape == (1,) else arr


def per_dof(values):
    """A per-point measure of shape (m, n_dof, ...) without its DOF axis when ``n_dof == 1``.

    Every curve returns (m,) for one degree of freedom and (m, n_dof) otherwise (amplitudes:
    (m, H+1) and (m, n_dof, H+1))."""
    return values[:, 0] if values.shape[1] == 1 else values


@dataclass(frozen=True, kw_only=True)
class PointCounts:
    """The work counters a curve stores per point, keyword-only after the curve's own fields (one
    definition for every curve that keeps them: the sweeps, the torus sweep, the continuations,
    the nonlinear modes, the bifurcation curves).

    Attributes
    ----------
    n_fev, n_jev : ndarray of int, shape of ``converged``, or None
        Residual and Jacobian evaluations per point, everything the point cost included
        (``None``: not counted, a curve built by hand).
    """

    n_fev: np.ndarray = field(default=None, repr=False)
    n_jev: np.ndarray = field(default=None, repr=False)


@dataclass(frozen=True, kw_only=True)
class SweepPoints(PointCounts):
    """The per-point record of a curve with one solve a value of a grid, keyword-only (one
    definition for :class:`~hbcore.FrequencyResponse`, :class:`~hbcore.TorusResponse` and
    :class:`~hbcore.NonlinearMode`; each puts its own grid fields, and any more, beside them).

    Attributes
    ----------
    coefficients : ndarray, shape (m, n_dof, n_coef)
        NaN at points that are not answers, so every measure is NaN there.
    basis : object
        The basis of ``coefficients``.
    converged : ndarray of bool, shape (m,)
    iterations : ndarray of int, shape (m,)
        Newton steps per point, everything the point cost included (``n_iter``).
    residual : ndarray, shape (m,)
        Final scaled residual norm per point.
    times : ndarray, shape (m,)
        Wall time per point (s).
    status : SweepStatus
        How the curve ended (= ``curve_status``) and, indexed, per point (= ``point_status``);
        a sequence of names passed in is converted.
    message : str
    raw_coefficients : ndarray, shape (m, n_dof, n_coef), or None
        The last Newton iterate of every point, converged or not (for diagnosis).
    n_fev, n_jev : ndarray of int, shape (m,), or None
        :class:`PointCounts`.
    """

    coefficients: np.ndarray
    basis: object
    converged: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    times: np.ndarray
    status: SweepStatus
    message: str
    raw_coefficients: np.ndarray = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "status", SweepStatus(self.status))


class Curve:
    """Base class of every curve result (the interface is in the module docstring).

    A subclass (a frozen dataclass) provides ``parameter``, ``values``, ``omega``, ``rms``,
    ``rms_ac``, ``converged``, ``message``, ``n_iter``, ``n_fev``, ``n_jev``, ``special_points``, ``stable`` and
    ``success`` as fields or properties, and either ``_point_statuses()`` (an iterable of
    statuses, one per point) or its own ``point_status``.  It inherits ``point_status``,
    ``curve_status``, ``table``, ``to_csv``, ``to_dataframe``, ``plot`` and ``__len__``.
    """

    #: Continuations that stopped before the end of their span are PARTIAL even if every point
    #: they have converged; a subclass says so by overriding this.
    def _stopped_early(self):
        return False

    def _point_statuses(self):
        return [Status.CONVERGED if c else Status.FAILED for c in np.ravel(self.converged)]

    @property
    def point_status(self):
        """:class:`~hbcore.Status` per point, read-only object array (shape of ``converged``)."""
        return point_array(self._point_statuses(), np.shape(self.converged))

    @property
    def curve_status(self):
        """One :class:`~hbcore.Status` for the curve: ``CONVERGED``, ``PARTIAL`` or ``FAILED``."""
        return curve_status([s.ok for s in np.ravel(self.point_status)], converged=np.ravel(self.converged),
                            stopped_early=self._stopped_early())

    def __len__(self):
        return int(self.n_points)

    # ------------------------------------------------------------------ export
    def _measure_columns(self, name, values, i):
        v = np.asarray(values, dtype=float)[i]
        if np.ndim(v) == 0:
            return {name: float(v)}
        return {f"{name}_{k}": float(x) for k, x in enumerate(np.ravel(v))}

    def table(self):
        """One dict per point: the parameter (when not Ω), ``omega``, ``rms``, ``rms_ac``
        (one column per DOF for n-DOF measures: ``rms_0``, ...), ``converged``, ``status``,
        ``n_iter`` and ``stable`` (empty where not computed)."""
        rows = []
        stable = self.stable
        status = self.point_status
        n_iter = np.asarray(self.n_iter)
        for i in range(self.n_points):
            row = {} if self.parameter == "omega" else {self.parameter: float(self.values[i])}
            if self.values is not self.omega or self.parameter == "omega":  # a torus' swept ω is its parameter
                row["omega"] = float(self.omega[i])
            row.update(self._measure_columns("rms", self.rms, i))
            row.update(self._measure_columns("rms_ac", self.rms_ac, i))
            row.update(converged=bool(self.converged[i]), status=status[i], n_iter=int(n_iter[i]),
                       stable="" if stable is None else bool(stable[i]))
            rows.append(row)
        return rows

    #: Meaning and unit of the columns of :meth:`table` (docs/outputs.md, "Curve.to_csv").
    COLUMNS = {
        "omega": ("excitation frequency Ω (the cycle's frequency for limit cycles)", "rad per unit time"),
        "rms": ("rms over one response period, mean included (NaN where the point is not an answer)",
                "displacement"),
        "rms_ac": ("rms with the mean removed", "displacement"),
        "converged": ("the point's solve met its tolerance", "boolean"),
        "status": ("hbcore.Status of the point", "text"),
        "n_iter": ("Newton steps of the point, retries included", "dimensionless"),
        "stable": ("all Floquet multipliers inside the unit circle (empty: not computed)", "boolean"),
        "n_harmonics": ("adaptive sweeps: harmonic count the point stopped at", "dimensionless"),
        "estimate": ("adaptive sweeps: estimated absolute rms error (inf where a level failed)", "displacement"),
    }

    def to_csv(self, path):
        """Write :meth:`table` to ``path`` atomically (:func:`hbcore.write_csv`); returns the path."""
        from ._io import write_csv  # the atomic writer (shared with the scenes)

        rows = self.table()
        write_csv(path, rows, columns=list(rows[0]) if rows else None)
        return path

    def to_dataframe(self):
        """:meth:`table` as a :class:`pandas.DataFrame` (needs the optional extra ``hbcore[pandas]``)."""
        try:
            import pandas
        except ImportError:
            raise ImportError(f"{type(self).__name__}.to_dataframe needs pandas: pip install 'hbcore[pandas]'") from None
        return pandas.DataFrame(self.table())

    def plot(self, ax=None, **options):
        """Plot the curve with :func:`hbcore.plot_response` (stable solid, unstable dashed,
        special points marked, gaps where points are not answers); returns the Axes."""
        from .plot import plot_response

        return plot_response(self, ax, **options)


class SweepCurve(Curve):
    """A :class:`Curve` with one solve per frequency of a grid (the sweeps: ``FrequencyResponse``,
    ``TorusResponse``, ``ResponseMap``): ``parameter`` ``'omega'``,
    ``values`` = ``omega``, ``n_iter`` = ``iterations``, ``point_status`` = the per-point
    ``status``, no stability (``stable`` is ``None``), ``success`` when every point converged."""

    parameter = "omega"
    stable = None

    @property
    def n_points(self):
        """Number of grid values."""
        return int(np.size(self.values))

    @property
    def success(self):
        """``True`` when every point converged."""
        return bool(np.all(self.converged))

    values = alias("omega")
    n_iter = alias("iterations", "``iterations``: Newton steps per point, retries included.")

    def _point_statuses(self):
        return self.status


class ContinuationCurve(Curve):
    """A :class:`Curve` traced by continuation (``Branch``, ``ResponseBranch``): every point it
    keeps converged, ``n_iter`` = ``newton_iterations``, ``PARTIAL`` when it stopped early."""

    @property
    def converged(self):
        """All ``True``: a continuation keeps converged points only."""
        return np.ones(self.n_points, dtype=bool)

    n_iter = alias("newton_iterations")

    @property
    def total_fev(self):
        """Residual evaluations of the whole run (``n_fev.sum()``; ``n_fev`` is per point)."""
        return int(np.sum(self.n_fev))

    @property
    def total_jev(self):
        """Jacobian evaluations of the whole run (``n_jev.sum()``)."""
        return int(np.sum(self.n_jev))

    def _stopped_early(self):
        return self.status == Status.FAILED
