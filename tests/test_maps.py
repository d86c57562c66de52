"""hbcore.response_map: closed forms, serial == parallel (processes and Dask), clean errors."""

import concurrent.futures
import pickle
import sys

import numpy as np
import pytest

import hbcore
from hbcore.analysis import maps


def linear_row(c):
    """Linear oscillator x'' + c x' + x = sin Ωτ (module level: it is pickled to workers)."""
    return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 1.0}})


def duffing_row(c, k3=0.5):
    cubic = hbcore.Nonlinearity("k3*x**3", params={"k3": k3})
    return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 0.1}}, nonlinearities=[cubic])


OMEGAS = np.linspace(0.5, 1.6, 12)

RAN_IN = []  # (row, thread id) of every row built by recording_row (threads share it)


def recording_row(c):
    import threading

    RAN_IN.append((c, threading.get_ident()))
    return linear_row(c)


class CountingExecutor(concurrent.futures.Executor):
    """A caller's executor that counts the rows submitted to it (and runs them on its own threads)."""

    def __init__(self, inner):
        self.inner, self.submitted = inner, 0

    def submit(self, fn, *args, **kwargs):
        self.submitted += 1
        return self.inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait=True, **kwargs):
        self.inner.shutdown(wait=wait)


def test_linear_map_matches_closed_form():
    rows = [0.05, 0.1, 0.3]
    m = hbcore.response_map(linear_row, rows, OMEGAS, hbcore.FourierBasis(2))
    assert m.success and m.status == "CONVERGED" and m.shape == (3, OMEGAS.size)
    c = np.array(rows)[:, None]
    amp = 1.0 / np.abs(1 - OMEGAS**2 + 1j * c * OMEGAS)
    np.testing.assert_allclose(m.rms, amp / np.sqrt(2), rtol=1e-10)
    np.testing.assert_allclose(m.rms_ac, m.rms, rtol=1e-12)  # no mean
    assert m.iterations.shape == m.times.shape == m.converged.shape
    assert m.row_times.shape == (3,) and np.all(m.row_times > 0)
    assert "3 rows" in repr(m)


def test_rows_are_the_serial_sweeps():
    """Each row equals hbcore.frequency_response of the built system (warm-started sweep)."""
    basis = hbcore.FourierBasis(5)
    m = hbcore.response_map(duffing_row, [0.1, 0.2], OMEGAS, basis)
    for i, c in enumerate([0.1, 0.2]):
        fr = hbcore.frequency_response(duffing_row(c), OMEGAS, basis)
        np.testing.assert_array_equal(m.responses[i].coefficients, fr.coefficients)
        np.testing.assert_array_equal(m.converged[i], fr.converged)
        np.testing.assert_array_equal(m.rms[i], np.where(fr.converged, fr.rms, np.nan))
    # the scene helpers iterate (FrequencyResponse, row time) pairs
    pairs = list(m)
    assert len(pairs) == len(m) == 2 and pairs[1][0] is m.responses[1]


def test_dict_rows_are_keyword_arguments():
    m = hbcore.response_map(duffing_row, [{"c": 0.1, "k3": 0.0}], OMEGAS, hbcore.FourierBasis(3))
    amp = 0.1 / np.abs(1 - OMEGAS**2 + 0.1j * OMEGAS)
    np.testing.assert_allclose(m.rms[0], amp / np.sqrt(2), rtol=1e-9)


def _free(monkeypatch, n, load=0.0):
    """Make ``n`` cores free to this process (affinity n, load average ``load``), no break-even."""
    monkeypatch.setattr(maps.os, "sched_getaffinity", lambda pid: set(range(n)), raising=False)
    monkeypatch.setattr(maps.os, "getloadavg", lambda: (load, load, load))


def test_process_pool_is_identical_to_serial(monkeypatch):
    basis = hbcore.FourierBasis(7)
    rows = [0.05, 0.1, 0.2, 0.4]
    serial = hbcore.response_map(duffing_row, rows, OMEGAS, basis)
    _free(monkeypatch, 2)
    monkeypatch.setattr(maps, "WORKER_START", 0.0)
    par = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor="process", max_workers=2)
    assert par.n_workers == 2 and par.schedule.startswith("2 processes (2 of 2 cores free"), par.schedule
    np.testing.assert_array_equal(par.rms, serial.rms)
    np.testing.assert_array_equal(par.converged, serial.converged)
    for a, b in zip(par.responses, serial.responses):
        np.testing.assert_array_equal(a.coefficients, b.coefficients)
    # a caller-owned executor is used as is and left open
    with concurrent.futures.ProcessPoolExecutor(2) as ex:
        own = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor=ex)
        assert ex.submit(abs, -1).result() == 1
    np.testing.assert_array_equal(own.rms, serial.rms)


def test_pool_size_follows_the_free_cores_and_the_break_even(monkeypatch):
    """The pool takes the cores others leave (affinity less their load) and runs serially where
    the rows are too short to pay for its workers; the same numbers either way."""
    rows = [0.05, 0.1, 0.2]
    basis = hbcore.FourierBasis(3)
    serial = hbcore.response_map(duffing_row, rows, OMEGAS, basis)
    _free(monkeypatch, 2, load=2.6)  # 1.6 cores busy elsewhere: 0.4 free, one core at best
    m = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor="process")
    assert m.n_workers == 1 and m.schedule == "serial: 1 of 2 cores free (load 2.60)", m.schedule
    np.testing.assert_array_equal(m.rms, serial.rms)
    assert maps.plan_pool(8, 8)[0] == 1
    _free(monkeypatch, 4, load=1.0)  # only this process runs: every core free
    assert maps.plan_pool(8, 8) == (4, "4 processes (4 of 4 cores free (load 1.00))")
    assert maps.plan_pool(8, 3)[0] == 3 and maps.plan_pool(2, 8)[0] == 2
    # 8 rows of 0.01 s save 0.06 s on 4 processes, below twice 4 workers' start: serial
    n, why = maps.plan_pool(8, 8, row_seconds=0.01)
    assert n == 1 and "break-even 0.4 s" in why, why
    assert maps.plan_pool(8, 8, row_seconds=0.1)[0] == 4  # 0.6 s saved
    fixed = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor="process", max_workers=2, pool="fixed")
    assert fixed.n_workers == 2 and fixed.schedule == "2 processes (pool='fixed')"
    np.testing.assert_array_equal(fixed.rms, serial.rms)
    with pytest.raises(ValueError, match="pool"):
        hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor="process", pool="always")
    monkeypatch.setattr(maps, "WORKER_START", 60.0)  # rows far shorter than a worker's start
    m = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor="process")
    assert m.n_workers == 1 and "break-even" in m.schedule, m.schedule
    np.testing.assert_array_equal(m.rms, serial.rms)


def test_result_pickles():
    m = hbcore.response_map(linear_row, [0.1], OMEGAS[:3], hbcore.FourierBasis(1))
    back = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(back.rms, m.rms)


def test_unconverged_points_are_nan_and_reported():
    # one Newton step and a linear start cannot solve a strongly nonlinear row
    opts = hbcore.Newton(max_iter=1, ftol=1e-14)
    m = hbcore.response_map(lambda c: duffing_row(c, k3=50.0), [0.1], OMEGAS, hbcore.FourierBasis(5), newton=opts)
    assert not m.success and m.status in ("PARTIAL", "FAILED")
    assert np.all(np.isnan(m.rms[~m.converged])) and (~m.converged).any()
    assert "did not converge" in m.message or "no point" in m.message


def test_bad_arguments_are_rejected():
    with pytest.raises(TypeError, match="picklable"):
        hbcore.response_map(lambda c: linear_row(c), [0.1], OMEGAS, executor="process")
    with pytest.raises(ValueError, match="`executor`"):
        hbcore.response_map(linear_row, [0.1], OMEGAS, executor="threads")
    with pytest.raises(TypeError, match="`executor`"):
        hbcore.response_map(linear_row, [0.1], OMEGAS, executor=3)
    with pytest.raises(ValueError, match="`rows`"):
        hbcore.response_map(linear_row, [], OMEGAS)
    with pytest.raises(ValueError, match="`omegas`"):
        hbcore.response_map(linear_row, [0.1], [-1.0, 1.0])
    with pytest.raises(ValueError, match="max_workers"):
        hbcore.response_map(linear_row, [0.1], OMEGAS, executor="process", max_workers=0)


def test_a_callers_executor_runs_every_row():
    """Every row is submitted to the caller's executor, once, and runs there (not in this thread)."""
    import threading

    rows = [0.05, 0.1, 0.3]
    RAN_IN.clear()
    with CountingExecutor(concurrent.futures.ThreadPoolExecutor(2)) as ex:
        m = hbcore.response_map(recording_row, rows, OMEGAS, hbcore.FourierBasis(2), executor=ex)
    assert ex.submitted == len(rows)
    assert sorted(c for c, _ in RAN_IN) == rows
    assert threading.get_ident() not in {t for _, t in RAN_IN}
    serial = hbcore.response_map(linear_row, rows, OMEGAS, hbcore.FourierBasis(2))
    np.testing.assert_array_equal(m.rms, serial.rms)


def test_dask_local_cluster_is_identical_to_serial():
    # No importorskip: `distributed` is in the test extra, so the Dask path runs wherever the suite
    # runs (a missing extra fails here instead of skipping silently).
    import distributed

    basis = hbcore.FourierBasis(5)
    rows = [0.1, 0.3]
    serial = hbcore.response_map(duffing_row, rows, OMEGAS, basis)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        ex = CountingExecutor(client.get_executor())
        m = hbcore.response_map(duffing_row, rows, OMEGAS, basis, executor=ex)
        assert ex.submitted == len(rows)  # the rows went to the cluster, not a serial loop here
    np.testing.assert_array_equal(m.rms, serial.rms)
    np.testing.assert_array_equal(m.converged, serial.converged)


@pytest.mark.slow
def test_parallel_map_example_runs(tmp_path):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "examples" / "parallel_map.py"
    spec = importlib.util.spec_from_file_location("parallel_map_example", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # the row builder is pickled by module name (fork inherits it)
    spec.loader.exec_module(mod)
    m = mod.main(["--out", str(tmp_path / "map.png")])
    assert m.shape == (21, 120) and m.converged.mean() > 0.99 and (tmp_path / "map.png").exists()


def test_one_response_map_under_every_spelling():
    """hbcore.response_map, hbcore.scenes.response_map and the plugin's response_map (issue 12): one
    implementation, one return type, the same numbers; the scene helper's old list-of-pairs use
    (iterate, index, len) keeps working on the map."""
    from hbcore import scenes

    plugin = pytest.importorskip("hbcore_coulomb_pwm.scenes")

    omegas = np.linspace(0.5, 1.6, 5)
    basis = hbcore.FourierBasis(3)
    public = hbcore.response_map(duffing_row, [{"c": 0.1}, {"c": 0.2}], omegas, basis)
    helper = scenes.response_map(duffing_row, [{"c": 0.1}, {"c": 0.2}], omegas, basis)
    assert type(public) is type(helper) is hbcore.ResponseMap
    np.testing.assert_array_equal(public.rms, helper.rms)
    pairs = list(helper)
    assert len(helper) == 2 and helper[1][0] is pairs[1][0]
    for (fr, seconds), c in zip(helper, (0.1, 0.2)):
        ref = hbcore.frequency_response(duffing_row(c), omegas, basis)
        np.testing.assert_allclose(fr.rms, ref.rms, rtol=1e-12)
        assert seconds > 0
    pbasis = hbcore.FourierBasis(4)
    job = plugin._system_kwargs(plugin.FRF().resolve({"load_harmonics": "8"}), load=0.6, alpha=0.8)
    pm = plugin.response_map([job], np.array([0.5, 0.9]), pbasis)
    direct = hbcore.response_map(plugin.build_system, [job], np.array([0.5, 0.9]), pbasis)
    assert type(pm) is hbcore.ResponseMap
    np.testing.assert_array_equal(pm.rms, direct.rms)


def _sleep_row(markers, seconds, *_):
    """A row task that announces its worker in ``markers``, then waits (module level: pickled)."""
    import os
    import time

    open(os.path.join(markers, str(os.getpid())), "w").close()
    time.sleep(seconds)
    return seconds


def _failing_row(kind, *_):
    import os

    if kind == "raise":
        raise ZeroDivisionError("row 1 divided by zero")
    if kind == "die":
        os._exit(7)
    return kind


def _pool_pids(pool):
    return [proc.pid for proc, _ in pool._workers]


def _gone(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGALRM and /proc")
def test_interrupted_pool_stops_its_workers_at_once_without_any_thread(tmp_path):
    # response_map's own pool runs in the caller's thread alone: no manager or feeder thread
    # exists to race with the workers' death (Python 3.11's ProcessPoolExecutor manager thread
    # died with InvalidStateError there, see maps._RowPool).  Interrupted (a signal handler
    # raising, as in `hbcore run`) while both workers run 30 s rows, it terminates them at once.
    import signal
    import threading
    import time

    from hbcore import maps

    threads_before = threading.active_count()
    seen = {}
    deadline = time.monotonic() + 60

    def interrupt(signum, frame):
        # every 0.1 s: interrupt once both workers run a row (however slowly a loaded machine forks)
        if len(list(tmp_path.iterdir())) < 2 and time.monotonic() < deadline:
            return
        signal.setitimer(signal.ITIMER_REAL, 0)
        seen["pids"] = _pool_pids(pool)
        seen["threads"] = threading.active_count()
        seen["t0"] = time.monotonic()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.1, 0.1)
        with pytest.raises(KeyboardInterrupt):
            with maps._RowPool(2) as pool:
                for _ in pool.run(_sleep_row, [(str(tmp_path), 30)] * 5):
                    pass
        elapsed = time.monotonic() - seen["t0"]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert sorted(int(p.name) for p in tmp_path.iterdir()) == sorted(seen["pids"]) and len(seen["pids"]) == 2
    assert seen["threads"] == threads_before
    assert all(_gone(pid) for pid in seen["pids"]), seen
    assert elapsed < 3.0, elapsed  # terminated (measured 0.02 s at load 2.4), not waited for: the rows take 30 s
    assert pool._workers == []


def test_a_failing_row_raises_its_own_error_and_stops_the_pool():
    from concurrent.futures.process import BrokenProcessPool

    from hbcore import maps

    with pytest.raises(ZeroDivisionError, match="row 1 divided by zero") as info:
        with maps._RowPool(2) as pool:
            dict(pool.run(_failing_row, [("ok",), ("raise",), ("ok",)]))
    assert "_failing_row" in str(info.value.__cause__)  # the worker's traceback travels along
    assert pool._workers == []
    with pytest.raises(BrokenProcessPool, match="died while running row 0 .exit code 7"):
        with maps._RowPool(1) as pool:
            dict(pool.run(_failing_row, [("die",), ("ok",)]))
    with maps._RowPool(3) as pool:  # more workers than rows, every answer in its place
        assert dict(pool.run(_failing_row, [("a",), ("b",)])) == {0: "a", 1: "b"}


def _pid_and_sweep(c):
    """A task: this process's id and a Duffing sweep (module level: pickled to the workers)."""
    import os

    fr = hbcore.frequency_response(duffing_row(c), OMEGAS, hbcore.FourierBasis(5))
    return os.getpid(), fr.rms


def test_task_pool_is_serial_on_a_busy_machine_and_one_set_of_workers_otherwise(monkeypatch):
    """A study's independent tasks (issue 22): the pool is sized at the first map by the free
    cores, as a map's, and its workers serve every later map; the answers are the serial ones."""
    import os

    rows = [(0.05,), (0.1,), (0.2,), (0.4,)]
    _free(monkeypatch, 2, load=2.6)
    with maps.TaskPool(2) as pool:
        serial = pool.map(_pid_and_sweep, rows)
    assert pool.n_workers == 1 and pool.schedule == "serial: 1 of 2 cores free (load 2.60)", pool.schedule
    assert {pid for pid, _ in serial} == {os.getpid()}
    _free(monkeypatch, 2)
    ticks = []

    class Bar:
        def update(self, n=1):
            ticks.append(n)

    with maps.TaskPool(2) as pool:
        first = pool.map(_pid_and_sweep, rows, bar=Bar(), units=[1, 2, 3, 4])
        second = pool.map(_pid_and_sweep, rows[::-1])
        workers = _pool_pids(pool._pool)
    assert pool.n_workers == 2 and pool.schedule.startswith("2 processes (2 of 2 cores free"), pool.schedule
    assert sorted(ticks) == [1, 2, 3, 4]
    pids = {pid for pid, _ in first + second}
    assert pids <= set(workers) and os.getpid() not in pids and len(workers) == 2  # one start for both maps
    for (_, a), (_, b) in zip(first + second[::-1], serial + serial):
        np.testing.assert_array_equal(a, b)
    assert pool._pool._workers == []  # ended with the block
    with maps.TaskPool(3, pool="fixed") as pool:
        assert [v for _, v in pool.map(_pid_and_sweep, rows[:2])][1].tolist() == serial[1][1].tolist()
    assert pool.schedule == "2 processes (pool='fixed')"
    with pytest.raises(ValueError, match="units"):
        maps.TaskPool(1).map(_pid_and_sweep, rows, units=[1])
    with pytest.raises(ValueError, match="pool"):
        maps.TaskPool(2, pool="always")


def test_task_pool_raises_a_tasks_error_and_restarts_after_it():
    from hbcore import maps

    with maps.TaskPool(2, pool="fixed") as pool:
        with pytest.raises(ZeroDivisionError, match="row 1 divided by zero"):
            pool.map(_failing_row, [("ok",), ("raise",), ("ok",)])
        assert pool._pool._workers == []  # an unfinished batch ends its workers ...
        assert pool.map(_failing_row, [("a",), ("b",)]) == ["a", "b"]  # ... and the next starts new ones
