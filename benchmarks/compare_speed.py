"""Speed of this tree against an older revision, back to back in one run: the Newton step, the peer windows, the map.

The three measurements issue 20 holds a redesign to ("no speed lost: within 5 %"), each in CPU
time (``time.process_time``: what other processes' load leaves out, their cache pollution
stays in), BLAS on one thread, on an older revision (``git archive`` of ``hbcore``, ``plugins``
and ``benchmarks`` into a temporary folder, :func:`_revisions.extract`) and on this tree:

* ``step``: ``bench_core.py --step``'s two figures per law (tanh(v/1e-3), exact DLFT friction)
  and Nh (10, 50): one more Newton iteration (``bench_core.newton_step``: the difference of
  solves of exactly 10 and 30 iterations, medians of 15) and a 91-point ``frequency_response``
  (``folds='ignore'``, problem build included) divided by its Newton steps;
* ``peer``: hbcore's half of ``bench_core.py --peer``: the 11-point windows of the 8 paper cases
  on the regularised law at the peer's settings (Nh, ε) = (10, 1e-2) (20, 1e-2) (50, 1e-2)
  (20, 1e-3) (50, 1e-3), system build included, summed over the cases (the peer's own time is
  the same on both sides, so it is left out: the peer need not be installed);
* ``map``: ``bench_map.py``'s serial map, θ_rms(α, Ω) end to end (41 α × 200 Ω, exact friction,
  Nh = 50), ms per point.

Each tree runs in a worker process of its own, started once with that tree first on
``PYTHONPATH`` (its plugins too), measuring with the tree's own benchmark functions (unchanged
since 1ea0ec0).  The parent asks the two workers for the same measurement one after the other,
case by case, the order turned round every time (old, new; new, old; ...), so that the machine's
load, which drifts over seconds on a shared machine, falls on both sides alike; a first round
warms both up (compiled laws, caches) and is not counted.  Each figure is the median over the
rounds; the spread is the range of the per-round ratios new/old (the quartiles beside it).
Prints ``/proc/loadavg`` at the start and the end.

    python benchmarks/compare_speed.py [--old REV] [--new REV] [--rounds N] [--only step,peer,map]

``--new REV`` measures a ``git archive`` of REV instead of the working tree (so that edits made
while it runs do not leak into the figures).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from _revisions import extract

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ("hbcore", "plugins", "benchmarks")
PEER_SETTINGS = ((10, 1e-2), (20, 1e-2), (50, 1e-2), (20, 1e-3), (50, 1e-3))
#: solves of 10 and of 30 iterations behind one step figure (bench_core's 5 are too few on a loaded
#: machine: a difference of two medians of about a millisecond each)
STEP_REPEATS = 15
#: measurement -> the part of ``--only`` it belongs to
UNITS = {**{f"step {law} {nh}": "step" for nh in (10, 50) for law in (0, 1)},
         **{f"peer {nh} {eps:g}": "peer" for nh, eps in PEER_SETTINGS},
         "map": "map"}


# ------------------------------------------------------------------------------ the worker side

def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


class _Measure:
    """The measurements, with whatever ``hbcore`` is first on the path (a worker's tree)."""

    def __init__(self, tree):
        sys.path.insert(0, os.path.join(tree, "benchmarks"))
        import _common
        import bench_core
        import bench_map

        self.core, self.map_bench, self.cases = bench_core, bench_map, _common.cases()
        self.systems = bench_core._step_systems()

    def __call__(self, unit):
        import hbcore
        import numpy as np

        kind, *args = unit.split()
        with self.core.single_threaded_blas():
            if kind == "step":
                label, system = self.systems[int(args[0])]
                nh = int(args[1])
                step = self.core.newton_step(system, nh, n_rep=STEP_REPEATS, clock=time.process_time)
                cpu, fr = _cpu(lambda: self.core._plain_sweep(system, np.linspace(0.2, 2.0, 91), hbcore.FourierBasis(nh)))
                return {f"step µs: {label}, Nh {nh}": 1e6 * step,
                        f"sweep µs/step: {label}, Nh {nh}": 1e6 * cpu / int(fr.iterations.sum())}
            if kind == "peer":
                nh, eps = int(args[0]), float(args[1])
                total = sum(_cpu(lambda: self.core._hb_window(case, nh, eps))[0] for case in self.cases)
                return {f"peer windows ms (8 cases): Nh {nh}, ε {eps:g}": 1e3 * total}
            alphas, omegas = self.map_bench.grid(quick=False)
            basis = hbcore.FourierBasis(self.map_bench.N_HARMONICS)
            cpu, m = _cpu(lambda: hbcore.response_map(self.map_bench.build_row, alphas, omegas, basis, executor=None))
            return {f"map ms/point (serial, {alphas.size} × {omegas.size})": 1e3 * cpu / m.converged.size}


def serve(tree):
    """Answer one measurement a line of stdin (a key of ``UNITS``) with one JSON line on stdout."""
    import warnings

    warnings.simplefilter("ignore")
    measure = _Measure(tree)
    out = sys.stdout
    sys.stdout = sys.stderr  # nothing the library or a benchmark prints may reach the protocol
    for line in sys.stdin:
        out.write(json.dumps(measure(line.strip())) + "\n")
        out.flush()


# ------------------------------------------------------------------------------ the parent side

class _Worker:
    def __init__(self, tree):
        plugins = [os.path.join(tree, "plugins", p) for p in ("coulomb_pwm", "contact")]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([tree, *plugins]), MPLBACKEND="Agg")
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--serve", tree], env=env, cwd=tree,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def __call__(self, unit):
        self.proc.stdin.write(unit + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker died measuring {unit!r} (exit code {self.proc.wait()})")
        return json.loads(line)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def _loadavg():
    try:
        with open("/proc/loadavg") as fh:
            return fh.read().strip()
    except OSError:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _describe(rev):
    return subprocess.run(["git", "-C", ROOT, "log", "-1", "--format=%h %s", rev], check=True,
                          capture_output=True, text=True).stdout.strip()[:72]


def _quartiles(values):
    q = statistics.quantiles(values, n=4) if len(values) > 1 else [values[0]] * 3
    return q[0], q[2]


def compare(old, new, rounds, parts, log=print):
    """``{case: (old figures, new figures)}`` over ``rounds`` counted rounds (one more to warm up)."""
    units = [u for u, part in UNITS.items() if part in parts]
    figures = {}
    t_start = time.time()
    with tempfile.TemporaryDirectory(prefix="hbcore_speed_") as tmp:
        trees = {"old": extract(ROOT, old, PATHS, os.path.join(tmp, "old")),
                 "new": extract(ROOT, new, PATHS, os.path.join(tmp, "new")) if new else ROOT}
        workers = {side: _Worker(tree) for side, tree in trees.items()}
        try:
            flip = False
            for r in range(rounds + 1):
                for unit in units:
                    got = {}
                    for side in ("new", "old") if flip else ("old", "new"):
                        got[side] = workers[side](unit)
                    flip = not flip
                    if r == 0:
                        continue
                    for case in got["old"]:
                        o, n = figures.setdefault(case, ([], []))
                        o.append(got["old"][case])
                        n.append(got["new"][case])
                log(f"  round {r}/{rounds} {'(warm-up, not counted) ' if r == 0 else ''}done "
                    f"({time.time() - t_start:.0f} s, load {_loadavg()})")
        finally:
            for w in workers.values():
                w.close()
    return figures


def main(old, new, rounds, parts):
    print(f"load (/proc/loadavg) at the start: {_loadavg()}   {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    print(f"old: {_describe(old)}")
    print(f"new: {_describe(new) if new else 'this working tree, ' + ROOT}", flush=True)
    t0 = time.time()
    figures = compare(old, new, rounds, parts, log=lambda s: print(s, flush=True))
    print(f"\n{rounds} rounds, each case old and new back to back (order alternating), CPU time, medians; "
          "spread = min..max (quartiles) of the per-round ratios new/old\n")
    print("| case | old | new | new/old | spread (quartiles) | verdict |")
    print("|---|---|---|---|---|---|")
    for case, (o, n) in figures.items():
        ratios = [b / a for a, b in zip(o, n)]
        ratio = statistics.median(n) / statistics.median(o)
        q1, q3 = _quartiles(ratios)
        # slower beyond the noise: more than 5 % slower even at the lower quartile of the rounds
        verdict = ("slower: > 5 % beyond the spread" if q1 > 1.05 else
                   "within 5 %" if ratio <= 1.05 else "over 5 %, within the spread")
        print(f"| {case} | {statistics.median(o):.4g} | {statistics.median(n):.4g} | **{ratio:.3f}** | "
              f"{min(ratios):.2f}..{max(ratios):.2f} ({q1:.3f}..{q3:.3f}) | {verdict} |")
    print(f"\nload (/proc/loadavg) at the end: {_loadavg()}   ({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="1ea0ec0", help="revision to compare against (default 1ea0ec0: main before "
                                                     "issue 20's redesign)")
    ap.add_argument("--new", default=None, help="revision to measure instead of the working tree")
    ap.add_argument("--rounds", type=int, default=5, help="counted rounds (default 5; one more warms up)")
    ap.add_argument("--only", default="step,peer,map", help="comma-separated subset of step,peer,map")
    ap.add_argument("--serve", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve)
        sys.exit(0)
    chosen = tuple(p for p in args.only.split(",") if p)
    if not chosen or any(p not in ("step", "peer", "map") for p in chosen):
        ap.error(f"--only takes a comma-separated subset of step,peer,map, got {args.only!r}")
    if args.rounds < 1:
        ap.error(f"--rounds must be at least 1, got {args.rounds}")
    main(args.old, args.new, args.rounds, chosen)
