"""Layer: analysis.  Every periodic steady state over a frequency range, each point classified stable or unstable.

:func:`steady_states` is the one call of HarmonicBalance.jl's ``get_steady_states``: it combines
what a sweep finds with what continuation finds.

1. Sweeps up and down (:func:`hbcore.frequency_response`, through folds): the states a slow
   frequency sweep settles on, one per frequency and direction.  On a hysteresis curve the two
   sweeps end on different branches over the multi-valued range.  Both sweep one problem, and a
   point their warm starts cannot reach goes to the fold crossing at once (the sweep's
   sub-steps from the last converged point stall beyond a fold, and step 2 continues the
   branch anyway: ``substeps=False`` of :func:`~hbcore.analysis.response.sweep_problem`).
2. Continuation (:func:`hbcore.continue_response`, ``mode='auto'``) from the first converged
   state of the up-sweep over the whole grid: the connected curve through all its folds,
   including the unstable parts a sweep never sees, with exact points on every grid frequency.
3. Every converged sweep state that no branch so far passes through (at its grid frequency) is
   the seed of another branch (an isola, or a part of the curve the first continuation did not
   reach), continued in both directions from there.

Stability (Floquet multipliers by Hill's method by default, or monodromy) and the bifurcations
located on each branch come from :func:`hbcore.continue_response`.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _validate
from .response import sweep_problem, sweep_problem_for
from .sweep import default_newton
from .branches import continue_response, stability_method
from ..curves import Curve
from ..fourier import FourierBasis
from .._io import write_csv
from ..status import Outcome, Status, curve_status

__all__ = ["SteadyStates", "steady_states"]

#: Relative distance below which a sweep state counts as lying on a branch (states of different
#: branches at one frequency differ by O(1) relative; the solver tolerances are ~1e-10).
_SAME_STATE = 1e-4


@dataclass(frozen=True)
class SteadyStates(Outcome):
    """All steady states over a frequency grid: branches with stability, and the two sweeps.

    Attributes
    ----------
    omega : ndarray, shape (k,)
        The frequency grid (increasing).
    branches : tuple of ResponseBranch
        Every branch found, each with ``stable``, ``multipliers`` (when stability was computed),
        ``special_points`` and ``on_grid`` (points exactly at grid frequencies).
    up, down : FrequencyResponse
        The sweeps in increasing and decreasing Ω (through folds, so they jump at the ends of
        the hysteresis range).
    stability_method : str or None
    status : Status
        ``FINISHED`` when every branch finished and every sweep point converged, else
        ``FAILED`` (see ``message``); compares equal to ``'finished'``/``'failed'``.

    Notes
    -----
    Not a curve but a set of them: its curves are ``branches`` (:class:`~hbcore.ResponseBranch`)
    and ``up``/``down`` (:class:`~hbcore.FrequencyResponse`), each with the whole
    :class:`~hbcore.Curve` interface.  Of that interface it has ``curve_status``, ``success``,
    ``message``, ``special_points``, ``table``/``to_csv``/``to_dataframe`` and ``plot``.
    message : str
    time : float
        Wall time (s).
    """

    omega: np.ndarray
    branches: tuple
    up: object = field(repr=False)
    down: object = field(repr=False)
    stability_method: str = None
    # status (a CurveStatus: FINISHED or FAILED), message, time: Outcome

    @property
    def success(self):
        """``True`` when every branch finished normally and every sweep point converged."""
        return self.status == Status.FINISHED

    @property
    def curve_status(self):
        """``CONVERGED`` (every branch and sweep whole), ``PARTIAL`` or ``FAILED`` (no branch)."""
        return curve_status([True] * len(self.branches), stopped_early=not self.success)

    @property
    def total_fev(self):
        """Residual evaluations of the whole computation: its curves' ``n_fev`` summed (each
        curve counts them per point)."""
        return sum(int(np.sum(c.n_fev)) for c in (*self.branches, self.up, self.down) if c is not None)

    @property
    def total_jev(self):
        """Jacobian evaluations of the whole computation (its curves' ``n_jev`` summed)."""
        return sum(int(np.sum(c.n_jev)) for c in (*self.branches, self.up, self.down) if c is not None)

    @property
    def special_points(self):
        """Folds and bifurcations of every branch, as ``(branch index, ResponseSpecialPoint)``."""
        return tuple((k, p) for k, br in enumerate(self.branches) for p in br.special_points)

    @property
    def folds(self):
        """Ω of the folds over all branches, sorted."""
        return tuple(sorted(p.value for _, p in self.special_points if p.kind == "fold"))

    def table(self, *, grid_only=False):
        """One row per branch point: ``branch, omega, rms, rms_ac, stable, n_unstable, on_grid``.

        Multi-DOF measures get one column per DOF (``rms_0``, ``rms_1``, ...).  ``stable`` and
        ``n_unstable`` are empty without stability.  ``grid_only`` keeps the grid points.
        """
        rows = []
        for k, br in enumerate(self.branches):
            n_uns = br.n_unstable if br.multipliers is not None else None
            for i in range(br.n_points):
                if grid_only and not br.on_grid[i]:
                    continue
                row = {"branch": k, "omega": float(br.omega[i])}
                for name in ("rms", "rms_ac"):
                    value = np.atleast_1d(getattr(br, name)[i])
                    if value.size == 1:
                        row[name] = float(value[0])
                    else:
                        row.update({f"{name}_{d}": float(v) for d, v in enumerate(value)})
                row["stable"] = None if br.stable is None else bool(br.stable[i])
                row["n_unstable"] = None if n_uns is None else int(n_uns[i])
                row["on_grid"] = bool(br.on_grid[i])
                rows.append(row)
        return rows

    def states_at(self, omega):
        """The rows of :meth:`table` at grid frequency ``omega`` (one per coexisting state)."""
        omega = float(omega)
        tol = 1e-12 * (1.0 + abs(omega))
        return [r for r in self.table(grid_only=True) if abs(r["omega"] - omega) <= tol]

    def n_states(self):
        """Coexisting states per grid frequency, shape (k,), and how many of them are stable."""
        rows = self.table(grid_only=True)
        count = np.zeros(self.omega.size, dtype=int)
        stable = np.zeros(self.omega.size, dtype=int)
        for r in rows:
            j = int(np.argmin(np.abs(self.omega - r["omega"])))
            count[j] += 1
            stable[j] += bool(r["stable"])
        return count, stable

    #: Meaning and unit of every column of :meth:`table` (the JSON sidecar of :meth:`to_csv`).
    COLUMNS = {
        "branch": ("index of the branch in `branches`", "dimensionless"),
        "omega": ("excitation frequency Ω", "rad per unit time"),
        "rms": Curve.COLUMNS["rms"],  # the same measures as every curve's
        "rms_ac": Curve.COLUMNS["rms_ac"],
        "stable": ("all Floquet multipliers inside the unit circle", "boolean"),
        "n_unstable": ("Floquet multipliers outside the unit circle", "dimensionless"),
        "on_grid": ("the point lies exactly on a grid frequency", "boolean"),
    }

    def to_csv(self, path, *, grid_only=False):
        """Write :meth:`table` to ``path`` atomically (:func:`hbcore.write_csv`); returns the path."""
        rows = self.table(grid_only=grid_only)
        write_csv(path, rows, columns=list(rows[0]) if rows else list(self.COLUMNS))
        return path

    def to_dataframe(self, *, grid_only=False):
        """:meth:`table` as a :class:`pandas.DataFrame` (needs the optional extra ``hbcore[pandas]``)."""
        try:
            import pandas
        except ImportError:
            raise ImportError("SteadyStates.to_dataframe needs pandas: pip install 'hbcore[pandas]'") from None
        return pandas.DataFrame(self.table(grid_only=grid_only))

    def plot(self, ax=None, **options):
        """Every branch: stable solid, unstable dashed, folds and bifurcations marked (:func:`hbcore.plot_response`)."""
        from ..plot import plot_response

        return plot_response(self, ax, **options)

    def _intervals(self):
        """``(edges, counts)``: the grid's ends and the folds inside it, sorted, and the number of
        coexisting states on each interval between them (``None`` where it cannot be told).

        The state count is constant between consecutive folds and changes by two at each (the
        two states born there lie on the side of the fold its branch's neighbouring points are
        on).  It is read from the grid frequencies inside an interval; an interval without one
        (two folds closer than the grid step) takes its neighbour's count changed by its fold.
        A fold outside the grid is not used (a range then ends at the grid's end).
        """
        grid = self.omega
        count, _ = self.n_states()
        lo_g, hi_g = float(grid[0]), float(grid[-1])
        folds = {}
        for k, p in self.special_points:
            if p.kind != "fold" or not lo_g < p.value < hi_g:
                continue
            br = self.branches[k]
            i = min(max(p.index, 0), br.n_points - 1)
            near = np.asarray(br.omega[i:i + 2], dtype=float)
            side = 1 if np.mean(near) > p.value else -1  # the branch turns back: both neighbours on one side
            key = round(float(p.value), 9)  # the same fold seen from two branches counts once
            folds.setdefault(key, (float(p.value), side))
        marks = sorted(folds.values())
        edges = [lo_g] + [v for v, _ in marks] + [hi_g]
        n_int = len(edges) - 1
        counts = [None] * n_int
        for j in range(n_int):
            inside = (grid >= edges[j]) & (grid <= edges[j + 1])
            if np.any(inside):
                counts[j] = int(np.max(count[inside]))
        delta = [2 * side for _, side in marks]  # crossing fold j (between intervals j and j + 1) upwards in Ω
        for _ in range(n_int):  # fill the intervals without a grid point from a neighbour
            for j in range(n_int):
                if counts[j] is None:
                    if j > 0 and counts[j - 1] is not None:
                        counts[j] = counts[j - 1] + delta[j - 1]
                    elif j + 1 < n_int and counts[j + 1] is not None:
                        counts[j] = counts[j + 1] - delta[j]
        return edges, counts

    def multistable_ranges(self):
        """The Ω intervals where more than one state coexists, as ``((lo, hi), ...)``, exact to
        the located folds (:meth:`_intervals`); adjacent intervals of several states are merged."""
        edges, counts = self._intervals()
        out = []
        for j in range(len(counts)):
            if counts[j] is not None and counts[j] > 1:
                if out and out[-1][1] == edges[j]:
                    out[-1] = (out[-1][0], edges[j + 1])
                else:
                    out.append((edges[j], edges[j + 1]))
        return tuple(out)

    def __repr__(self):
        count, stable = self.n_states()
        ranges = self.multistable_ranges()
        most = max([int(count.max()) if count.size else 0] + [c for c in self._intervals()[1] if c is not None])
        span = (" ∪ ".join(f"[{a:.6g}, {b:.6g}]" for a, b in ranges) if ranges else "nowhere")
        return (f"<SteadyStates: {len(self.branches)} branch(es) over Ω=[{self.omega[0]:.6g}, "
                f"{self.omega[-1]:.6g}], up to {most} states at one Ω "
                f"({stable.max() if stable.size else 0} stable at a grid Ω), more than one state for Ω in {span}; "
                f"folds at {', '.join(f'{w:.6g}' for w in self.folds) or 'none'}; status={str(self.status).lower()!r}>")


def _grid(omegas):
    grid = _validate.finite_array("omegas", omegas, ndim=1)
    grid = np.unique(grid)
    if grid.size < 2:
        raise ValueError(f"`omegas` must hold at least two different frequencies, got {omegas!r}.")
    if grid[0] <= 0:
        raise ValueError(f"`omegas` must be > 0, got min {grid[0]}.")
    return grid


def _covered(branches, omega, coefficients):
    """Does a branch pass through this state (at its grid frequency)?"""
    a = np.asarray(coefficients).ravel()
    size = max(float(np.linalg.norm(a)), 1e-300)
    tol = 1e-12 * (1.0 + abs(omega))
    for br in branches:
        at = np.nonzero(br.on_grid & (np.abs(br.omega - omega) <= tol))[0]
        for i in at:
            if np.linalg.norm(br.coefficients[i].ravel() - a) <= _SAME_STATE * size:
                return True
    return False


def steady_states(system, omegas, basis=None, *, stability=True, newton=None, arclength=None, max_points=None,
                  progress=False, options=None):
    """All periodic steady states of ``system`` over ``omegas``, with stability and bifurcations.

    Parameters
    ----------
    system : System
    omegas : array_like, shape (k,)
        The frequency grid (sorted and made unique; at least two values).  Every branch gets an
        exact point at each grid frequency it passes.
    basis : FourierBasis, optional
        Default ``FourierBasis(10)``, as :func:`hbcore.continue_response`.
    stability : bool, 'hill', 'monodromy' or a StabilityMethod
        ``True`` means ``'hill'``; ``False`` computes no multipliers (e.g. for DLFT laws).
    newton : Newton, optional
        Options of the sweeps and of the fixed-frequency steps.
    arclength : PseudoArclength, optional
        Step control of the arclength parts.
    max_points : int, optional
        Cap on points per branch; default ``20·k + 100``.
    progress : bool, None or callable
        Progress of the two sweeps (see :func:`hbcore.frequency_response`).
    options : PseudoArclength, optional
        The old spelling of ``arclength`` (DeprecationWarning).

    Returns
    -------
    SteadyStates

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> duffing = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
    ...                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    >>> ss = hbcore.steady_states(duffing, np.linspace(0.5, 2.5, 81), hbcore.FourierBasis(9))
    >>> [(r["rms"] > 1, r["stable"]) for r in ss.states_at(1.5)]
    [(True, True), (True, False), (False, True)]
    """
    t0 = time.perf_counter()
    grid = _grid(omegas)
    progress = _validate.progress("progress", progress)
    basis = FourierBasis(10) if basis is None else basis
    method = stability_method(stability)
    arclength = _validate.renamed("arclength", arclength, "options", options)
    max_points = 20 * grid.size + 100 if max_points is None else _validate.positive_int("max_points", max_points)
    problem = sweep_problem_for(system, basis)
    sweep = dict(x0=None, options=default_newton(newton), predictor="secant", folds="follow", multilevel="auto",
                 progress=progress, callback=None, substeps=False)
    up = sweep_problem(problem, _validate.frequencies("omegas", grid), **sweep)
    down = sweep_problem(problem, _validate.frequencies("omegas", grid[::-1]), **sweep)
    kw = dict(stability=method, newton=newton, arclength=arclength, max_points=max_points)
    branches = []
    failures = []
    first = np.nonzero(up.converged)[0]
    if first.size:
        i0 = int(first[0])
        span = grid[i0:] if grid.size - i0 > 2 else grid[i0:][[0, -1]]
        br = continue_response(system, span, basis, x0=up.solution(i0), mode="auto", n_grid=2, **kw)
        branches.append(br)
    for fr in (up, down):
        for i in np.nonzero(fr.converged)[0]:
            om = float(fr.omega[i])
            if _covered(branches, om, fr.coefficients[i]):
                continue
            br = continue_response(system, grid, basis, x0=fr.solution(i), start=om, **kw)
            if br.n_points and not _covered(branches[:len(branches)], om, fr.coefficients[i]):
                branches.append(br)
            if not _covered(branches, om, fr.coefficients[i]):
                failures.append(f"no branch through the sweep state at Ω = {om:.6g}")
                break
    failures += [f"branch {k}: {br.message}" for k, br in enumerate(branches) if not br.success]
    n_fail = int((~up.converged).sum() + (~down.converged).sum())
    if n_fail:
        failures.append(f"{n_fail} sweep points did not converge")
    if not branches:
        failures.append("no converged state to start from")
    status = "failed" if failures else "finished"
    message = "; ".join(failures) if failures else f"{len(branches)} branch(es), every sweep state on one"
    return SteadyStates(omega=grid, branches=tuple(branches), up=up, down=down,
                        stability_method=None if method is None else str(getattr(method, "name", method)),
                        status=status, message=message, time=time.perf_counter() - t0)
