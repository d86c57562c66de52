"""Layer: solvers.  One steppable march over the values of a parameter: :class:`March`.

Every curve entry point that walks a grid of parameter values (the frequency sweep behind
:func:`hbcore.frequency_response`, the adaptive and the quasi-periodic sweeps, the sweep that
switches to arclength at folds, :func:`sweep_or_continue`) is this march driving a *point
policy*: the march owns what is the same everywhere, the policy what a kind of curve solves at
one value.  Like :class:`Continuation` it knows nothing about harmonic balance.

The march (``init`` / :meth:`March.step` / :attr:`March.done`, like
:meth:`scipy.integrate.OdeSolver.step` and :meth:`Continuation.step`):

* walks ``values`` in the order given, one :meth:`~March.step` a value (a policy that covers
  several values in one step, or has to go back, says where to go on: :meth:`~March.resume_at`;
  one whose curve ended stops the march: :meth:`~March.stop`);
* keeps the last converged points ``(value, x)`` (:attr:`March.history`) and predicts from them
  (:meth:`March.secant`: the straight line through the last two, in the parameter); a policy
  accepts a converged point with :meth:`March.accept` and forgets the history where the curve
  jumped (:meth:`March.forget`);
* times each point, calls the caller's ``callback(index, record)``, advances the progress bar,
  and can run the whole march with single-threaded BLAS (``docs/contributing.md``);
* stores what the policy returns per point in :attr:`March.records`, from which the entry point
  builds its curve.

A policy is any object with ``solve(march, index, value) -> record``; ``record`` is whatever the
curve needs (a :class:`PointRecord` or a subclass).  Warm starts, the retry ladder, fold crossing
by continuation and the multilevel predictor are the frequency sweep's policy
(:mod:`hbcore.analysis.sweep`); the harmonic-count ladder is the adaptive sweep's
(:mod:`hbcore.analysis.accuracy`); natural steps with the switch into arclength mode at folds
are :func:`sweep_or_continue`'s (:mod:`hbcore.continuation.drivers`).  A new curve over a grid
(amplitude as the parameter of a nonlinear mode, a second parameter of a bifurcation curve) is a
new policy.
"""

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from .._progress import ProgressBar
from .._threads import single_threaded_blas

__all__ = ["March", "PointRecord", "Work"]


@dataclass(slots=True)
class Work:
    """The work a point's solve spent so far, retries included (mutable; a policy adds to it).

    Attributes
    ----------
    n_iter, n_fev, n_jev : int
        Newton steps, residual and Jacobian evaluations.
    """

    n_iter: int = 0
    n_fev: int = 0
    n_jev: int = 0

    def add(self, res):
        """Add the counters of ``res`` (a :class:`~hbcore.NewtonResult`, a :class:`Work`, a
        solution: anything with ``n_iter``, ``n_fev`` and ``n_jev``); returns ``res``."""
        self.n_iter += res.n_iter
        self.n_fev += res.n_fev
        self.n_jev += res.n_jev
        return res

    def since(self, earlier):
        """The work done after ``earlier`` (a copy of this tally taken before), a new :class:`Work`."""
        return Work(self.n_iter - earlier.n_iter, self.n_fev - earlier.n_fev, self.n_jev - earlier.n_jev)

    def add_branch(self, branch):
        """Add a continuation's work (a :class:`~hbcore.continuation.Branch`: its Newton steps
        and every residual and Jacobian evaluation it made); returns ``branch``."""
        self.n_iter += int(np.sum(branch.newton_iterations))
        self.n_fev += int(np.sum(branch.n_fev))
        self.n_jev += int(np.sum(branch.n_jev))
        return branch


@dataclass
class PointRecord:
    """What a march keeps of one point (a policy may return a subclass with more).

    Attributes
    ----------
    value : float
        The parameter value of the point.
    x : ndarray, shape (n,)
        The solver's unknowns at the end of the point's solve (an answer only when ``success``).
    success : bool
    n_iter, n_fev, n_jev : int
        Newton steps, residual and Jacobian evaluations spent on the point, retries included.
    retries : int
        Fall-backs tried after the first start.
    status : str
        The point's outcome (a :data:`~hbcore.status.PointStatus` name).
    time : float
        Seconds spent on the point (set by the march).
    data : dict
        Anything else the policy keeps for its curve.
    """

    value: float
    x: np.ndarray
    success: bool
    n_iter: int = 0
    n_fev: int = 0
    n_jev: int = 0
    retries: int = 0
    status: str = ""  # a PointStatus name
    time: float = 0.0
    data: dict = field(default_factory=dict)

    def add_work(self, work):
        """Add the counters of ``work`` (a :class:`Work`, a result: anything with ``n_iter``,
        ``n_fev`` and ``n_jev``) to the record's."""
        self.n_iter += int(work.n_iter)
        self.n_fev += int(work.n_fev)
        self.n_jev += int(work.n_jev)


class March:
    """Walk ``values`` with ``policy``, one point a :meth:`step` (module docstring).

    Parameters
    ----------
    values : array_like, shape (m,)
        The parameter values, in the order they are solved.
    policy : object
        ``solve(march, index, value) -> record``: solves one point; the record's ``time`` is set
        by the march after the call when it has that attribute.
    callback : callable ``callback(index, record)``, optional
        Called after every point (after its time is set).
    progress : bool, None or callable
        A progress bar over the points (:class:`hbcore.ProgressBar`).
    label : str
        The progress bar's label.
    history : int
        Converged points kept in :attr:`history` (the secant needs two; 0 keeps none).
    single_threaded : bool
        Run the march with single-threaded BLAS (small dense solves; ``docs/contributing.md``).

    Attributes
    ----------
    index : int
        The next point to solve.
    records : list
        One record per point solved, in order.
    history : list of (float, ndarray)
        The last converged points ``(value, x)``, oldest first.
    """

    def __init__(self, values, policy, *, callback=None, progress=False, label="march", history=2,
                 single_threaded=True):
        self.values = values
        self.policy = policy
        self.callback = callback
        self.index = 0
        self.records = []
        self.history = []
        self._keep = int(history)
        self._progress = progress
        self._label = label
        self._single = single_threaded
        self._stack = None
        self._bar = None
        self._next = 0

    # ------------------------------------------------------------------ the history
    def accept(self, value, x):
        """Keep the converged point ``(value, x)`` (a copy of ``x``) as the newest of the history."""
        self.history.append((value, x.copy()))
        self.history = self.history[-self._keep:] if self._keep else []

    def forget(self):
        """Drop the history (the curve jumped: a predictor through it points off the new branch)."""
        self.history = []

    @property
    def last(self):
        """The newest converged point ``(value, x)``, or ``(None, None)``."""
        return self.history[-1] if self.history else (None, None)

    def secant(self, value):
        """The secant prediction at ``value`` through the last two converged points, or ``None``
        (fewer than two, or both at the same value)."""
        if len(self.history) < 2:
            return None
        (w0, xa), (w1, x1) = self.history[-2], self.history[-1]
        if w1 == w0:
            return None
        return x1 + (x1 - xa) * (value - w1) / (w1 - w0)

    # ------------------------------------------------------------------ stepping
    @property
    def done(self):
        """``True`` once every value has been solved."""
        return self.index >= len(self.values)

    def __enter__(self):
        self._stack = contextlib.ExitStack()
        self._bar = self._stack.enter_context(ProgressBar(len(self.values), self._progress, label=self._label))
        if self._single:
            self._stack.enter_context(single_threaded_blas())
        return self

    def __exit__(self, *exc):
        stack, self._stack, self._bar = self._stack, None, None
        return stack.__exit__(*exc)

    def step(self):
        """Solve the next value; returns its record."""
        if self.done:
            raise RuntimeError("the march is done: every value has been solved")
        i = self.index
        value = float(self.values[i])
        self._next = i + 1
        t0 = time.perf_counter()
        record = self.policy.solve(self, i, value)
        if hasattr(record, "time"):
            record.time = time.perf_counter() - t0
        self.records.append(record)
        self.index = self._next
        if self.callback is not None:
            self.callback(i, record)
        if self._bar is not None:
            self._bar.update()
        return record

    def resume_at(self, index):
        """Make ``index`` the next value to solve (called by a policy during its step: it covered
        several values, or has to solve an earlier one again)."""
        self._next = int(index)

    def stop(self):
        """End the march after the current step (called by a policy whose curve ended)."""
        self._next = len(self.values)

    def run(self):
        """Step to the end (inside the progress bar and the BLAS context); returns the records."""
        with self:
            while not self.done:
                self.step()
        return self.records
