"""Layer: analysis.  Two-parameter response maps: rows of warm-started sweeps, run serially, in processes or on a cluster.

A map ``θ_rms(row, Ω)`` (duty ratio × frequency, load × frequency, ...) is a set of independent
rows; each row is one warm-started :func:`~hbcore.frequency_response` sweep over the same
frequencies.  Rows are the unit of parallel work: they share nothing, and a warm start inside a
row is what makes a point cheap, so a row is never split.  :func:`response_map` runs them

* in this process (``executor=None``, the default);
* in a local process pool (``executor='process'``, at most ``max_workers`` processes), sized
  by the cores free to this process and used only where it pays (:func:`plan_pool`; the choice
  is the result's ``schedule``);
* through any :class:`concurrent.futures.Executor` the caller owns, e.g. a Dask cluster's
  ``client.get_executor()`` (see ``docs/benchmarks.md``, "Maps on a cluster").

Every row runs the same deterministic code on the same inputs wherever it runs, so a parallel
map is bit-for-bit identical to the serial one (tested).

Picklability
------------
With processes or a cluster, the row task crosses a process boundary: ``build`` must be a
module-level function (or another picklable callable) and each row value picklable.  A
:class:`~hbcore.System` holding sympy-compiled laws may not pickle, so pass the *recipe*
(``build`` plus a small row value such as a float or a dict of floats), never the built system.
Results come back without their compiled problem (``FrequencyResponse.problem`` is ``None``),
in the serial run too, so that both runs return the same thing.
"""

import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import pickle
import signal
import time
import traceback
from collections import deque
from concurrent.futures import Executor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace

import numpy as np

from .. import _validate
from .._progress import ProgressBar
from ..curves import SweepCurve, point_index
from ..status import Status, store_status

__all__ = ["ResponseMap", "TaskPool", "plan_pool", "response_map"]

logger = logging.getLogger(__name__)

#: Seconds a pool worker costs before its first row runs (fork, pipe, the answer's way back):
#: measured 0.04-0.06 s a worker here (2 cores, load 1-10; ``_RowPool(n)`` running n trivial
#: tasks).  A pool is used only when the rows it takes over save at least twice that.
WORKER_START = 0.05


@dataclass(frozen=True)
class ResponseMap(SweepCurve):
    """A map of frequency responses: one warm-started sweep per row value.

    A :class:`~hbcore.Curve` whose per-point members have shape ``(n_rows, n_omega)``
    (``converged``, ``point_status``, ``rms``, ``n_iter``); ``values`` = ``omega``;
    ``table()`` has a ``row`` column; ``plot()`` draws every row's sweep.

    Attributes
    ----------
    rows : tuple
        The row values, in the order given (floats, dicts, ...).
    omega : ndarray, shape (n_omega,)
    rms, rms_ac : ndarray, shape (n_rows, n_omega) (1 DOF) or (n_rows, n_omega, n_dof)
        RMS with and without the mean; ``nan`` where the point did not converge.
    converged : ndarray of bool, shape (n_rows, n_omega)
    iterations : ndarray of int, shape (n_rows, n_omega)
        Newton steps per point (retries included).
    times : ndarray, shape (n_rows, n_omega)
        Wall time per point in seconds, measured where the row ran.
    row_times : ndarray, shape (n_rows,)
        Wall time per row (system build included).
    responses : tuple of FrequencyResponse
        The full sweeps (coefficients, status per point); ``problem`` is ``None``.
    status : Status
        ``CONVERGED`` (every point), ``PARTIAL`` (some points failed) or ``FAILED`` (no point
        converged); equal to ``curve_status``.
    message : str
    wall_time : float
        Wall time of the whole map (s).
    n_workers : int
        Worker processes used (1 when serial; the executor's size when known, else 0).
    schedule : str
        How the rows ran and why (``executor='process'``: the pool size from the free cores,
        or serial below the break-even; see :func:`plan_pool`).

    Notes
    -----
    Iterating over a map yields ``(FrequencyResponse, row_time)`` per row (the form the
    scene helpers consume); ``len(map)`` is the number of rows.
    """

    rows: tuple
    omega: np.ndarray
    rms: np.ndarray
    rms_ac: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    times: np.ndarray
    row_times: np.ndarray
    responses: tuple = field(repr=False)
    status: Status = "CONVERGED"  # a CurveStatus
    message: str = ""
    wall_time: float = 0.0
    n_workers: int = 1
    schedule: str = "serial"

    # --- status type and the Curve interface ---
    def solution(self, i, j=None):
        """The :class:`~hbcore.Solution` at row ``i``, frequency ``j`` (``solution((i, j))`` too;
        a single flat index counts row by row over the ``(n_rows, n_omega)`` grid)."""
        if j is None:
            if isinstance(i, tuple) and len(i) == 2:
                i, j = i
            else:
                i, j = divmod(point_index(i, self.converged.size), self.omega.size)
        return self.responses[point_index(i, len(self.responses))].solution(point_index(j, self.omega.size))

    def __post_init__(self):
        store_status(self)

    @property
    def n_points(self):
        """Points of the map, ``n_rows · n_omega``."""
        return int(self.converged.size)

    @property
    def special_points(self):
        """The folds the rows' sweeps passed, row after row (``responses[i].special_points`` per row)."""
        return tuple(p for fr in self.responses for p in fr.special_points)

    def _point_statuses(self):
        return [st for fr in self.responses for st in fr.status]

    @property
    def n_fev(self):
        """Residual evaluations per point, shape ``(n_rows, n_omega)`` (the rows' sweeps' ``n_fev``)."""
        return np.stack([fr.n_fev for fr in self.responses]) if self.responses else np.zeros((0, self.omega.size), int)

    @property
    def n_jev(self):
        """Jacobian evaluations per point, shape ``(n_rows, n_omega)``."""
        return np.stack([fr.n_jev for fr in self.responses]) if self.responses else np.zeros((0, self.omega.size), int)

    def table(self):
        """One dict per point: ``row`` (the row value), then the columns of :meth:`hbcore.Curve.table`."""
        rows = []
        for fr, value in zip(self.responses, self.rows):
            label = value if isinstance(value, (int, float, str)) else repr(value)
            rows += [dict({"row": label}, **r) for r in fr.table()]
        return rows

    def plot(self, ax=None, **options):
        """Every row's sweep with :func:`hbcore.plot_response`, labelled by its row value."""
        from ..plot import plot_response

        return plot_response(self, ax, **options)
    # --- end of the curves edit ---

    @property
    def success(self):
        return self.status == "CONVERGED"

    @property
    def shape(self):
        """``(n_rows, n_omega)``."""
        return self.converged.shape

    @property
    def time_per_point(self):
        """Wall time of the map divided by the number of points (s)."""
        return self.wall_time / max(self.converged.size, 1)

    def __len__(self):
        return len(self.rows)

    def __iter__(self):
        return iter(zip(self.responses, self.row_times))

    def __getitem__(self, i):
        return self.responses[i], self.row_times[i]

    def __repr__(self):
        n_ok = int(self.converged.sum())
        return (
            f"<ResponseMap {self.shape[0]} rows × {self.shape[1]} Ω: {n_ok}/{self.converged.size} converged, "
            f"{self.wall_time:.3g} s ({1e3 * self.time_per_point:.3g} ms/point, {self.n_workers} workers)>"
        )


def _run_row(build, row, omegas, basis, newton, x0):
    """One row: build the system and sweep it (module level so that it pickles)."""
    from .response import frequency_response

    t0 = time.perf_counter()
    system = build(**row) if isinstance(row, dict) else build(row)
    fr = frequency_response(system, omegas, basis, newton=newton, x0=x0)
    # The compiled problem (sympy lambdas) does not pickle; drop it here, serial runs included,
    # so that serial and parallel maps return identical objects.
    return replace(fr, problem=None), time.perf_counter() - t0


def _check_picklable(name, obj):
    try:
        pickle.dumps(obj)
    except Exception as exc:  # pickling raises many types (PicklingError, AttributeError, TypeError)
        raise TypeError(
            f"`{name}` must be picklable to run rows in other processes ({type(exc).__name__}: {exc}). "
            "Use a module-level function and plain row values (floats, dicts), not a built System "
            "or a lambda; or run serially with executor=None."
        ) from None


def response_map(build, rows, omegas, basis=None, *, executor=None, max_workers=None, pool="auto", newton=None,
                 x0=None, progress=None, label="response_map"):
    """Frequency responses over a second parameter: one warm-started sweep per row.

    Parameters
    ----------
    build : callable ``build(row) -> System``
        Builds the system of one row.  A ``dict`` row is passed as keyword arguments
        (``build(**row)``).  Must be picklable (a module-level function) unless ``executor``
        is ``None``.
    rows : sequence, length n_rows
        Row values (e.g. duty ratios, load levels, or dicts of ``build`` arguments).
    omegas : array_like, shape (n_omega,)
        Frequencies, swept in this order inside every row (warm start and secant predictor).
    basis : FourierBasis, optional
        Default ``FourierBasis(DEFAULT_N_HARMONICS)``.
    executor : None, 'process' or concurrent.futures.Executor
        ``None``: rows run one after the other in this process.  ``'process'``: ``max_workers``
        worker processes are started and ended here; when the map is interrupted
        (KeyboardInterrupt, SIGTERM in ``hbcore run``) or a row raises, they are terminated at
        once (killed after 1 s) and the pending rows dropped.  An executor instance (a process
        pool, a Dask ``client.get_executor()``, ...) is used as is and left running: only its
        pending rows are cancelled on an interrupt.
    max_workers : int, optional
        At most this many processes for ``executor='process'`` (default: one a row).  The pool
        takes only the cores free to this process, and only when the rows are long enough to
        pay for it (:func:`plan_pool`: the first row runs here and its time decides); the
        result's ``n_workers`` and ``schedule`` say what ran.
    pool : {'auto', 'fixed'}
        ``'auto'``: as just said; ``'fixed'``: ``max_workers`` processes (default one a core of
        the affinity), whatever the load and the rows' length.
    newton : Newton, optional
        Solver options of every point.
    x0 : array_like or Solution, optional
        Start of the first point of every row (default: the linear response).
    progress : bool, None or callable
        Progress over rows (:class:`hbcore.ProgressBar`).
    label : str
        Name on the progress bar (a scene passes its own name).

    Returns
    -------
    ResponseMap
        Unconverged points are reported as such (``converged``, ``status``) with ``nan`` rms.

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> def build(c):
    ...     return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 1.0}})
    >>> m = hbcore.response_map(build, [0.1, 0.2], np.linspace(0.5, 1.5, 3), hbcore.FourierBasis(1))
    >>> m.rms.shape, bool(m.success)
    ((2, 3), True)
    """
    if not callable(build):
        raise TypeError(f"`build` must be callable build(row) -> System, got {type(build).__name__}.")
    rows = tuple(rows)
    if not rows:
        raise ValueError("`rows` must contain at least one row value.")
    omegas = _validate.frequencies("omegas", omegas)
    progress = _validate.progress("progress", progress)
    schedule = "serial"
    if executor is None:
        n_workers = 1
    elif isinstance(executor, str):
        if executor != "process":
            raise ValueError(f"`executor` must be None, 'process' or a concurrent.futures.Executor, got {executor!r}.")
        pool = _validate.one_of("pool", pool, ("auto", "fixed"))
        if max_workers is None:
            cap = len(rows) if pool == "auto" else _cores()
        else:
            cap = _validate.positive_int("max_workers", max_workers)
        n_workers = min(cap, len(rows))
    elif isinstance(executor, Executor) or hasattr(executor, "submit"):
        n_workers = int(getattr(executor, "_max_workers", 0) or 0)
        schedule = f"the caller's executor ({n_workers or 'unknown'} workers)"
    else:
        raise TypeError(
            f"`executor` must be None, 'process' or a concurrent.futures.Executor, got {type(executor).__name__}."
        )
    if executor is not None:
        _check_picklable("build", build)
        for r in rows:
            _check_picklable("rows", r)
    t_start = time.perf_counter()
    out = [None] * len(rows)
    tasks = [(build, row, omegas, basis, newton, x0) for row in rows]
    with ProgressBar(len(rows), progress, label=label) as bar:
        bar.task(f"{len(rows)} rows × {len(omegas)} Ω")
        if isinstance(executor, str):
            n_workers, schedule = _pooled(tasks, out, n_workers, bar, fixed=pool == "fixed")
        elif executor is None:
            for i, args in enumerate(tasks):
                out[i] = _run_row(*args)
                bar.update()
        else:
            _submitted(executor, tasks, out, bar)
    return _assemble(rows, omegas, out, time.perf_counter() - t_start, n_workers, schedule)


def plan_pool(n_rows, max_workers, row_seconds=None):
    """Processes for ``n_rows`` rows: ``(n_workers, reason)``; 1 means serial.

    The pool gets the cores free to this process: those of its CPU affinity
    (``os.sched_getaffinity``) less the load of the others (the 1-minute load average, of which
    this running process is one), rounded, at least 1; at most ``max_workers`` and ``n_rows``.
    Given the seconds of one row (``row_seconds``, measured on the first), a pool of ``n`` is
    taken only when the rows it runs in parallel save at least twice :data:`WORKER_START`
    per worker: below that break-even a map runs serially.
    """
    total = _cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    free = max(1, min(total, int(math.floor(total - max(load - 1.0, 0.0) + 0.5))))
    n = max(1, min(free, int(max_workers), int(n_rows)))
    cores = f"{free} of {total} cores free (load {load:.2f})"
    if n == 1:
        return 1, f"serial: {cores}" if free == 1 else "serial: one row or max_workers=1"
    if row_seconds is not None:
        saved = row_seconds * n_rows * (1.0 - 1.0 / n)
        if saved < 2.0 * WORKER_START * n:
            return 1, (f"serial: {n_rows} rows of {row_seconds:.3g} s save {saved:.3g} s on {n} processes, "
                       f"below the break-even {2.0 * WORKER_START * n:.3g} s ({cores})")
    return n, f"{n} processes ({cores})"


def _cores():
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` where not known)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def _pooled(tasks, out, n_workers, bar, fixed=False):
    """The rows of ``executor='process'``: the first here (its time decides, :func:`plan_pool`),
    the rest in a pool or here (``fixed``: all in a pool of ``n_workers``).  Returns
    ``(n_workers, schedule)``."""
    if fixed:
        n, reason = n_workers, f"{n_workers} processes (pool='fixed')"
    else:
        n, reason = plan_pool(len(tasks), n_workers)
    first = 0
    if n > 1 and len(tasks) > 1 and not fixed:
        out[0] = _run_row(*tasks[0])
        bar.update()
        first = 1
        n, reason = plan_pool(len(tasks) - 1, n, row_seconds=out[0][1])
    if n == 1:
        for i in range(first, len(tasks)):
            out[i] = _run_row(*tasks[i])
            bar.update()
        return 1, reason
    bar.task(f"{len(tasks) - first} rows on {n} workers")
    with _RowPool(n) as pool:
        for i, result in pool.run(_run_row, tasks[first:]):
            out[first + i] = result
            bar.update()
    return n, reason


def _submitted(executor, tasks, out, bar):
    """The rows on a caller's executor (left running; pending rows cancelled on an interrupt)."""
    futures = {}
    try:
        for i, args in enumerate(tasks):
            futures[executor.submit(_run_row, *args)] = i
        for fut in as_completed(futures):
            out[futures[fut]] = fut.result()
            bar.update()
    except BaseException:  # KeyboardInterrupt included: the caller's pool keeps running
        n = sum(fut.cancel() for fut in futures)
        logger.info("response_map: interrupted; %d pending rows cancelled", n)
        raise


class TaskPool:
    """Independent tasks of one study (a scene's exact orbits, its checks) on the cores free to
    this process, in one set of workers for the whole study.

    The size is decided at the first :meth:`map`, as a map's (:func:`plan_pool`: the cores of the
    affinity less the others' load, at most ``max_workers`` and the tasks), and kept: the workers
    start then and serve every later :meth:`map` (a study whose later tasks depend on earlier
    answers pays for one start, not one a batch).  With one core free the tasks run here, in
    order.  Each task runs the same deterministic code on the same inputs wherever it runs, so
    the answers do not depend on the pool.  Use it as a context manager: leaving it by an
    exception (an interrupt included) terminates the workers at once (:class:`_RowPool`).

    Parameters
    ----------
    max_workers : int
        At most this many processes (1: always here).
    pool : {'auto', 'fixed'}
        ``'auto'``: as just said; ``'fixed'``: ``max_workers`` processes (at most one a task of the
        first :meth:`map`), whatever the load.

    Attributes
    ----------
    n_workers : int or None
        Processes chosen (1: serial), ``None`` before the first :meth:`map`.
    schedule : str
        What ran and why (for the study's metadata).
    """

    def __init__(self, max_workers, pool="auto"):
        self.max_workers = _validate.positive_int("max_workers", max_workers)
        self.fixed = _validate.one_of("pool", pool, ("auto", "fixed")) == "fixed"
        self.n_workers = None
        self.schedule = "no tasks"
        self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(stop=exc_type is not None)
        return False

    def map(self, fn, tasks, *, bar=None, units=None):
        """``[fn(*task) for task in tasks]``, in the workers or here.

        ``fn`` must be picklable (a module-level function), as every task's arguments and answer.
        ``bar`` (a :class:`~hbcore.ProgressBar`) advances by ``units[i]`` (default 1) as task
        ``i`` ends, in whatever order they end.
        """
        tasks = [tuple(t) for t in tasks]
        units = [1] * len(tasks) if units is None else list(units)
        if len(units) != len(tasks):
            raise ValueError(f"`units` must give one count a task ({len(tasks)}), got {len(units)}.")
        if self.n_workers is None and tasks:
            if self.fixed:
                n = min(self.max_workers, len(tasks))
                self.n_workers, self.schedule = n, f"{n} processes (pool='fixed')" if n > 1 else "serial: one task"
            else:
                self.n_workers, self.schedule = plan_pool(len(tasks), self.max_workers)
            if self.n_workers > 1:
                self._pool = _RowPool(self.n_workers)
        out = [None] * len(tasks)
        # (index, answer) as each task ends: here in order, or in whatever order the workers answer
        done = ((i, fn(*args)) for i, args in enumerate(tasks)) if self._pool is None else self._pool.run(fn, tasks)
        for i, value in done:
            out[i] = value
            if bar is not None:
                bar.update(units[i])
        return out

    def close(self, stop=False):
        """End the workers (``stop``: terminate them now); idempotent."""
        if self._pool is not None:
            self._pool.close(stop=stop)


def _call(fn, *args):
    return fn(*args)


def _row_worker(conn, fn, parent_ends=()):
    """Body of a :class:`_RowPool` worker: run ``fn(*args)`` for every task received, answer each.

    Answers ``(index, True, result)`` or ``(index, False, exception)``; ``None`` or a closed pipe
    ends the worker.  SIGINT is ignored (a Ctrl-C reaches the whole process group: the parent
    alone decides, and stops the workers) and SIGTERM kills at once (the parent's ``terminate``).
    ``parent_ends`` are the parent's ends of the pipes, inherited through fork: closed here so
    that a parent that dies leaves every worker an end-of-file, hence an exit.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for end in parent_ends:
        end.close()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        index, args = task
        try:
            answer = (index, True, fn(*args))
        except Exception as exc:
            answer = (index, False, _portable(exc))
        try:
            conn.send(answer)
        except Exception as exc:  # the result would not pickle: say so instead of dying
            conn.send((index, False, _portable(exc)))


def _portable(exc):
    """``exc`` with its formatted traceback attached, or a RuntimeError carrying its text if it will not pickle."""
    text = "".join(traceback.format_exception(exc))
    try:
        pickle.dumps(exc)
    except Exception:
        return RuntimeError(f"a map row raised an exception that does not pickle:\n{text}")
    exc.remote_traceback = text
    return exc


def _died(proc, index):
    # its pipe can report the end of file a moment before the process can be reaped: wait for
    # the exit code (the process is gone or going; the caller's close() kills it otherwise)
    proc.join(1.0)
    return BrokenProcessPool(f"worker {proc.name} died while running row {index} (exit code {proc.exitcode})")


class _RemoteTraceback(Exception):
    """The traceback of a row's exception in its worker (the ``__cause__`` of the re-raised exception)."""

    def __str__(self):
        return f"\n{self.args[0]}"


class _RowPool:
    """Worker processes for the rows of one map, driven entirely from the calling thread.

    Why not :class:`~concurrent.futures.ProcessPoolExecutor`: an interrupted map has to stop its
    workers at once (a row can run for seconds), and that executor (Python < 3.14) has no
    supported way to do it.  Killing its workers underneath it races with its manager thread,
    which reacts to the deaths concurrently: on Python 3.11 it sets ``BrokenProcessPool`` on
    futures the caller may just have cancelled (``InvalidStateError``, CPython gh-107219) and
    sends shutdown sentinels to workers that may be dead by the time its queue feeder thread
    writes them (``BrokenPipeError``); either prints a thread traceback.  This pool has no
    thread at all: each worker has its own pipe, the caller's thread hands out the tasks
    (a worker gets one only when idle, so sends never block on each other) and waits on the
    pipes and the process sentinels together.  Whatever interrupts it, :meth:`close` runs in
    the same thread, so the workers' death cannot race with anything.

    The workers start at the first :meth:`run` and serve every later one (a :class:`TaskPool`
    runs several batches); a batch left unfinished (an exception, an abandoned generator) ends
    them, and the next :meth:`run` starts new ones.

    Parameters
    ----------
    n_workers : int
        Processes (default multiprocessing start method).
    """

    def __init__(self, n_workers):
        self._ctx = multiprocessing.get_context()
        self.n_workers = int(n_workers)
        self._workers = []  # (process, parent end of its pipe)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(stop=exc_type is not None)
        return False

    def _start(self, fn):
        for _ in range(self.n_workers):
            parent, child = self._ctx.Pipe(duplex=True)
            inherited = [c for _, c in self._workers] + [parent] if self._ctx.get_start_method() == "fork" else []
            proc = self._ctx.Process(target=_row_worker, args=(child, fn, inherited), daemon=True,
                                     name=f"hbcore-map-worker-{len(self._workers)}")
            proc.start()
            self._workers.append((proc, parent))  # only started ones: close() joins what it holds
            child.close()

    def run(self, fn, tasks):
        """Yield ``(index, fn(*tasks[index]))`` as the rows finish (any order).

        A row's exception is raised here (the worker's traceback in its ``remote_traceback``);
        a worker that dies without answering raises
        :class:`~concurrent.futures.process.BrokenProcessPool`.
        """
        if not self._workers:
            self._start(_call)
        todo = deque(enumerate(tasks))
        idle = list(self._workers)
        busy = {}  # parent end -> (process, parent end, index)
        finished = False
        try:
            yield from self._serve(fn, todo, idle, busy)
            finished = True
        finally:
            if not finished:  # answers still under way would reach the next batch: end these workers
                self.close(stop=True)

    def _serve(self, fn, todo, idle, busy):
        while todo or busy:
            while idle and todo:
                proc, conn = idle.pop()
                index, args = todo.popleft()
                conn.send((index, (fn,) + tuple(args)))
                busy[conn] = (proc, conn, index)
            ready = multiprocessing.connection.wait(
                [c for c in busy] + [p.sentinel for p, _, _ in busy.values()])
            answered = [c for c in busy if c in ready]
            for conn in answered:
                proc, _, index = busy.pop(conn)
                try:
                    got, ok, value = conn.recv()
                except (EOFError, OSError):
                    raise _died(proc, index) from None
                if not ok:
                    text = getattr(value, "remote_traceback", None)
                    raise value from (_RemoteTraceback(text) if text else None)
                idle.append((proc, conn))
                yield got, value
            for proc, _, index in busy.values():
                if proc.sentinel in ready:  # died without an answer (an answer sent first was read above)
                    raise _died(proc, index)

    def close(self, stop=False):
        """End the workers: ask them to exit (``stop=False``), or terminate them now (``stop=True``).

        Terminated workers still alive after 1 s are killed.  Idempotent.
        """
        workers, self._workers = self._workers, []
        if not workers:
            return
        for proc, conn in workers:
            if stop:
                if proc.is_alive():
                    proc.terminate()
            else:
                try:
                    conn.send(None)
                except OSError:  # already gone: nothing to ask
                    pass
        deadline = time.monotonic() + 1.0
        for proc, _ in workers:
            proc.join(max(deadline - time.monotonic(), 0.0))
        stragglers = [proc for proc, _ in workers if proc.is_alive()]
        for proc in stragglers:
            proc.kill()
            proc.join(0.5)
        for proc, conn in workers:
            conn.close()
            if not proc.is_alive():  # a process that survived SIGKILL keeps its handle
                proc.close()
        if stop:
            logger.info("response_map: interrupted; %d workers stopped (%d killed)", len(workers), len(stragglers))


def _assemble(rows, omegas, out, wall, n_workers, schedule="serial"):
    frs = tuple(fr for fr, _ in out)
    conv = np.stack([fr.converged for fr in frs])
    rms = np.stack([np.asarray(fr.rms, dtype=float) for fr in frs])
    rms_ac = np.stack([np.asarray(fr.rms_ac, dtype=float) for fr in frs])
    mask = ~conv if rms.ndim == 2 else ~conv[..., None].repeat(rms.shape[-1], axis=-1)
    rms[mask] = np.nan
    rms_ac[mask] = np.nan
    n_fail = int(conv.size - conv.sum())
    if n_fail == 0:
        status, message = "CONVERGED", "all points converged"
    elif n_fail == conv.size:
        status, message = "FAILED", "no point converged (see `responses[i].status`)"
    else:
        status = "PARTIAL"
        message = f"{n_fail} of {conv.size} points did not converge (rms is nan there; see `converged`)"
    if n_fail:
        logger.warning("response_map: %s", message)
    return ResponseMap(
        rows=rows, omega=omegas.copy(), rms=rms, rms_ac=rms_ac, converged=conv,
        iterations=np.stack([fr.iterations for fr in frs]), times=np.stack([fr.times for fr in frs]),
        row_times=np.array([t for _, t in out]), responses=frs, status=status, message=message,
        wall_time=wall, n_workers=n_workers, schedule=schedule,
    )
