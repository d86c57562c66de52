"""Memory elements and exact orbits (issue 22): this tree against an older revision, back to back.

Cases:

* ``jenkins sweep``: the 2-DOF Jenkins chain of issue 14 (``hbcore_contact.models.two_dof_jenkins``),
  ``frequency_response`` over 134 frequencies Ω = 24-28, Nh = 7, 1024 samples (the play operator);
* ``jenkins continuation``: the same chain followed by ``continue_response`` over Ω = 24-28;
* ``refine friction``: ``hbcore.refine`` from an Nh = 25 seed of the reference case
  (θ'' + 2ζθ' + θ + T_f = sin Ωτ, ζ = 0.07, exact friction: the pulse load α = 0.8 at 0.6 and the
  constant load 0.6) at Ω = 0.2, 0.5, 1.0, 1.5, 2.0 (``benchmarks/bench_refine.py``'s cases);
* ``refine jenkins``: ``hbcore.refine`` of the Jenkins chain from Nh = 7 seeds at Ω = 24.5, 25, 26, 27.5.

Each round starts one child process per revision, the old one (``git archive`` of ``--old``)
then this tree; each child times every case (CPU time of this process, BLAS on one thread,
median of ``--repeats``) and records its answers (every point's coefficients and Newton
residual history; the refined coefficients, RMS and multipliers).  Printed per case: the median
over the rounds of each side's time, the median of the per-round ratios old / new, and the
largest difference of the answers (``0`` = bit-identical).  ``/proc/loadavg`` before and after.

    python benchmarks/bench_memory_exact.py [--old REV] [--rounds 3] [--repeats 3]
"""

import functools
import os
import pickle
import subprocess
import sys
import time
import warnings

import numpy as np

from _revisions import old_and_new

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OLD = "cd531a3"
FRICTION_OMEGAS = (0.2, 0.5, 1.0, 1.5, 2.0)
JENKINS_OMEGAS = (24.5, 25.0, 26.0, 27.5)


def _cpu(fn, repeats):
    """``(median CPU seconds, last result)`` of ``repeats`` calls of ``fn``."""
    times, out = [], None
    for _ in range(repeats):
        c0 = time.process_time()
        out = fn()
        times.append(time.process_time() - c0)
    return float(np.median(times)), out


def _points(curve):
    """Every point's coefficients and Newton residual history (a branch: its coefficients and steps)."""
    if not hasattr(curve, "solution"):
        return [np.asarray(curve.values), np.asarray(curve.coefficients), np.asarray(curve.newton_iterations)]
    return [(np.asarray(curve.solution(i).coefficients), np.asarray(curve.solution(i).residual_norms))
            for i in range(len(curve.omega))]


def _refined(r):
    return (np.asarray(r.coefficients), np.asarray(r.orbit.rms), np.asarray(r.multipliers), r.status)


def _refine_case(seeds, repeats):
    """Median CPU time of refining each seed, summed; the answers."""
    import hbcore

    total, answers = 0.0, []
    for s in seeds:
        t, r = _cpu(lambda s=s: hbcore.refine(s), repeats)
        total += t
        answers.append(_refined(r))
    return total, answers


def record(path, repeats):
    """Time and record every case with whichever ``hbcore`` is on the path; pickle to ``path``."""
    import hbcore
    from hbcore._threads import single_threaded_blas
    from hbcore_contact import models
    from hbcore_coulomb_pwm import reference as R
    from hbcore_coulomb_pwm.model import torsional_oscillator

    warnings.simplefilter("ignore")
    chain = models.two_dof_jenkins()
    b7 = hbcore.FourierBasis(7, n_samples=1024)
    om = np.linspace(24.0, 28.0, 134)
    out = {}
    with single_threaded_blas():
        hbcore.frequency_response(chain, om[:5], b7)  # imports and compiled laws out of the timing
        t, fr = _cpu(lambda: hbcore.frequency_response(chain, om, b7), repeats)
        out["jenkins sweep"] = (t, len(om), _points(fr))
        t, cr = _cpu(lambda: hbcore.continue_response(chain, (24.0, 28.0), b7), repeats)
        out["jenkins continuation"] = (t, len(cr.omega), _points(cr))
        seeds = [hbcore.solve(torsional_oscillator(load, zeta=0.07), w, hbcore.FourierBasis(25))
                 for load in (R.pwm_load(0.6, 0.8), 0.6) for w in FRICTION_OMEGAS]
        t, ans = _refine_case(seeds, repeats)
        out["refine friction"] = (t, len(seeds), ans)
        seeds = [hbcore.solve(chain, w, b7) for w in JENKINS_OMEGAS]
        t, ans = _refine_case(seeds, max(1, repeats // 2))
        out["refine jenkins"] = (t, len(seeds), ans)
    with open(path, "wb") as fh:
        pickle.dump(out, fh)


def _child(tree, path, repeats):
    plugins = [os.path.join(tree, "plugins", p) for p in ("coulomb_pwm", "contact")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([tree, *plugins]), MPLBACKEND="Agg")
    subprocess.run([sys.executable, os.path.abspath(__file__), "--record", path, "--repeats", str(repeats)],
                   env=env, check=True)


def _largest_difference(a, b):
    """Largest absolute difference of two recorded answers (nested tuples/lists of arrays)."""
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return np.inf
        return max([_largest_difference(x, y) for x, y in zip(a, b)], default=0.0)
    if isinstance(a, str):
        return 0.0 if a == b else np.inf
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return np.inf
    return float(np.max(np.abs(a - b), initial=0.0))


def main(old, rounds, repeats):
    with open("/proc/loadavg") as fh:
        print(f"load before: {fh.read().strip()}")
    runs = {"old": [], "new": []}
    for _ in range(rounds):  # old then new, back to back, every round
        before, after = old_and_new(ROOT, old, functools.partial(_child, repeats=repeats), ["hbcore", "plugins"])
        runs["old"].append(before)
        runs["new"].append(after)
    print(f"old = {old}, new = this tree; CPU time, medians of {repeats} repeats and of {rounds} rounds")
    print("| case | points | old ms | new ms | new ms a point | old / new | largest answer difference |")
    print("|---|---|---|---|---|---|---|")
    for case in runs["new"][0]:
        to = [r[case][0] for r in runs["old"]]
        tn = [r[case][0] for r in runs["new"]]
        ratio = float(np.median(np.array(to) / np.array(tn)))
        n_old, n_new = runs["old"][0][case][1], runs["new"][0][case][1]
        diff = _largest_difference(runs["old"][0][case][2], runs["new"][0][case][2]) if n_old == n_new else np.inf
        print(f"| {case} | {n_old} -> {n_new} | {1e3 * np.median(to):.1f} | {1e3 * np.median(tn):.1f} | "
              f"{1e3 * np.median(tn) / n_new:.2f} | {ratio:.2f} | {diff:.1e} |")
    with open("/proc/loadavg") as fh:
        print(f"load after: {fh.read().strip()}")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", default=OLD, help=f"revision to compare against (default {OLD}, main before issue 22)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--record", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.record:
        record(args.record, args.repeats)
    else:
        main(args.old, args.rounds, args.repeats)
