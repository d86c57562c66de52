"""Stress the interrupted-map path: run the CLI signal test many times next to busy loops.

``tests/test_cli.py::test_signal_stops_workers_and_publishes_nothing`` sends SIGTERM (or SIGINT)
to ``hbcore run slow`` while its :func:`hbcore.response_map` process pool is busy, and checks
that the command exits 143 (130), stops its workers at once, publishes nothing and prints no
traceback.  The pool shutdown it exercises was racy on Python 3.11 (the pool's manager thread
could die with ``InvalidStateError`` or its queue feeder thread print a ``BrokenPipeError``), a
race that shows only under load.  This script runs that test function ``--runs`` times while
``--busy`` processes spin on the CPU, and prints the failure count and the first failures'
stderr.  It is not part of the default test suite (it takes minutes).

Usage::

    python benchmarks/stress_signal_cancel.py --runs 40 --busy 2            # this checkout
    python benchmarks/stress_signal_cancel.py --runs 40 --busy 2 --root DIR  # another checkout

``--root`` is a checkout (e.g. ``git archive main | tar -x -C DIR``) whose ``tests/test_cli.py``
and ``hbcore`` are run; the exit status is 1 when any run failed.

``--delay-manager S`` widens the race window the way a loaded machine does, deterministically:
in the command under test, a ``sitecustomize`` makes the ProcessPoolExecutor's manager thread
sleep ``S`` seconds when it finds a dead worker, before it marks the pending futures broken
(a thread descheduled that long).  It changes nothing in a checkout whose map does not use
``concurrent.futures.ProcessPoolExecutor``.
"""

import argparse
import multiprocessing
import os
import signal
import sys
import subprocess
import tempfile
import time
import types
from pathlib import Path


DELAY_HOOK = """
import time
from concurrent.futures import process as _process

_terminate_broken = _process._ExecutorManagerThread.terminate_broken


def terminate_broken(self, cause):
    time.sleep({delay})
    return _terminate_broken(self, cause)


_process._ExecutorManagerThread.terminate_broken = terminate_broken
"""


class _RecordingPopen(subprocess.Popen):
    """``Popen`` that keeps the last ``communicate()`` stderr (the test asserts on it silently)."""

    last_stderr = ""

    def communicate(self, *args, **kwargs):
        out, err = super().communicate(*args, **kwargs)
        _RecordingPopen.last_stderr = err or ""
        return out, err


_Recording = types.SimpleNamespace(**{k: getattr(subprocess, k) for k in dir(subprocess) if not k.startswith("__")})
_Recording.Popen = _RecordingPopen


def _spin():
    # A busy loop in pure Python: competes for the CPU like another helper's test run.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    while True:
        sum(i * i for i in range(1000))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes next to the test")
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--signal", choices=["SIGTERM", "SIGINT"], default="SIGTERM")
    ap.add_argument("--delay-manager", type=float, default=0.0, metavar="S",
                    help="the pool manager thread sleeps S s before marking futures broken")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    # The checkout under test first on the path, here and in the CLI subprocess the test starts.
    paths = [str(root), str(root / "plugins" / "coulomb_pwm"), str(root / "plugins" / "contact"), str(root / "tests")]
    sys.path[:0] = paths
    env_paths = paths[:3]
    hook_dir = None
    if args.delay_manager > 0:
        hook_dir = tempfile.TemporaryDirectory()
        Path(hook_dir.name, "sitecustomize.py").write_text(DELAY_HOOK.format(delay=args.delay_manager))
        env_paths = [hook_dir.name] + env_paths
    os.environ["PYTHONPATH"] = os.pathsep.join(env_paths)
    os.chdir(root)  # the test runs `python -m hbcore.cli`: the current directory comes first on its path
    os.environ.setdefault("MPLBACKEND", "Agg")
    import test_cli  # noqa: E402  (from root/tests)

    assert Path(test_cli.__file__).resolve().is_relative_to(root), test_cli.__file__
    test_cli.subprocess = _Recording  # the same subprocess module, keeping the command's stderr
    sig = signal.Signals[args.signal]
    code = 128 + int(sig)
    spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.busy)]
    for p in spinners:
        p.start()
    failures = []
    t0 = time.monotonic()
    try:
        for i in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    test_cli.test_signal_stops_workers_and_publishes_nothing(Path(tmp), sig, code)
                    outcome = "ok"
                except AssertionError as exc:
                    failures.append((i, f"{exc!r}\n--- the command's stderr ---\n{_RecordingPopen.last_stderr}"))
                    outcome = "FAILED"
            print(f"run {i + 1:3d}/{args.runs}: {outcome}  load {os.getloadavg()[0]:.2f}", flush=True)
    finally:
        for p in spinners:
            p.terminate()
        for p in spinners:
            p.join()
        if hook_dir is not None:
            hook_dir.cleanup()
    print(f"\n{args.signal}: {len(failures)} failures in {args.runs} runs, {args.busy} busy loops, "
          f"manager delay {args.delay_manager} s, "
          f"root {root}, Python {sys.version.split()[0]}, {time.monotonic() - t0:.0f} s, "
          f"load {os.getloadavg()}")
    for i, text in failures[:3]:
        print(f"\n--- run {i + 1} ---\n{text[-3000:]}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
