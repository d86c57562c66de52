"""The drivers' cases of ``benchmarks/bench_core.py --drivers`` (issue 22): each against a baseline run in this process.

* ``steady_states(stability=True)`` against one ``continue_response`` of the same branch with
  Hill stability (and without), Duffing c = 0.1, k₃ = 0.1, F = 0.3, 46 grid points in [0.5, 2.5],
  Nh = 15, with the ``HBProblem`` builds of each call counted;
* Hill's multipliers at a point (``spectrum='nearest'``, the default, and ``'full'``, the dense
  companion eigenproblem) against the point's Newton solve (warm from the branch's previous point);
* a warm sweep's CPU time per Newton step against the bare-numpy floor of a step (tanh(v/1e-3),
  Nh = 10, 91 points, as ``--step``) and against hbcore's own step;
* a continuation point against the Newton steps it took (Duffing Nh = 10, CPU time of the
  branch over the steps' count times the cost of one step).

CPU time (``time.process_time``), alternating repeats, medians; ``/proc/loadavg`` printed.
"""

import statistics
import time

import numpy as np

import hbcore
from hbcore._threads import single_threaded_blas
from hbcore.stability import Hill


def _loadavg():
    try:
        with open("/proc/loadavg") as fh:
            return fh.read().strip()
    except OSError:
        return "n/a"


def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _duffing(c=0.1, k3=0.1, f=0.3):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: f}},
                         nonlinearities=[hbcore.Nonlinearity(f"{k3}*x**3")])


class _Builds:
    """Counts HBProblem constructions while active."""

    def __enter__(self):
        from hbcore.orbit import harmonic

        self.cls, self.n = harmonic.HBProblem, 0
        self.init = self.cls.__init__
        outer = self

        def counted(obj, *a, **k):
            outer.n += 1
            outer.init(obj, *a, **k)

        self.cls.__init__ = counted
        return self

    def __exit__(self, *exc):
        self.cls.__init__ = self.init
        return False


def steady_vs_continuation(repeats=5):
    """``steady_states`` against ``continue_response`` of the branch, with and without stability."""
    system, grid, basis = _duffing(), np.linspace(0.5, 2.5, 46), hbcore.FourierBasis(15)
    calls = {
        "steady_states(stability=True)": lambda: hbcore.steady_states(system, grid, basis),
        "continue_response(stability='hill')": lambda: hbcore.continue_response(system, (0.5, 2.5), basis,
                                                                                stability="hill"),
        "continue_response()": lambda: hbcore.continue_response(system, (0.5, 2.5), basis),
    }
    for fn in calls.values():
        fn()
    times = {k: [] for k in calls}
    builds = {}
    for _ in range(repeats):
        for name, fn in calls.items():
            with _Builds() as count:
                dt, out = _cpu(fn)
            times[name].append(dt)
            builds[name] = count.n
            points = sum(b.n_points for b in out.branches) if hasattr(out, "branches") else out.n_points
            builds[name + " points"] = points
    med = {k: statistics.median(v) for k, v in times.items()}
    rows = [dict(case=k, ms=1e3 * med[k], points=builds[k + " points"], builds=builds[k],
                 ratio=med[k] / med["continue_response(stability='hill')"]) for k in calls]
    return rows


def _chain():
    """A 2-DOF chain, the cubic spring on the first mass (tests/test_hill_nearest.py's case)."""
    return hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                         forcing={"cos": {1: [0.3, 0.0]}},
                         nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])


#: Hill against Newton: (label, system, Ω span, Nh), the branch's points.
HILL_CASES = (("Duffing", _duffing, (0.5, 2.5), 5), ("Duffing", _duffing, (0.5, 2.5), 15),
              ("Duffing", _duffing, (0.5, 2.5), 50), ("2-DOF chain", _chain, (0.6, 1.8), 15))


def hill_vs_newton(repeats=5, case=HILL_CASES[1]):
    """Per point of a branch: Hill (nearest, full) against a warm Newton solve (Duffing Nh = 15 by default)."""
    label, make, span, nh = case
    system, basis = make(), hbcore.FourierBasis(nh)
    br = hbcore.continue_response(system, span, basis)
    prob = hbcore.HBProblem(system, basis)
    pts = [(br.coefficients[i].ravel(), float(br.omega[i])) for i in range(br.n_points)]
    scale = prob.residual_scale
    try:
        fast, full = Hill(), Hill(spectrum="full")
    except TypeError:  # a revision before the nearest-eigenvalue path: the dense solver only
        fast = full = Hill()

    def newton_all():
        for (a0, _), (_, om) in zip(pts[:-1], pts[1:]):
            hbcore.newton(lambda a: prob.residual(a, om) / scale, a0, jac=lambda a: prob.jacobian(a, om) / scale)

    def hill_all(method):
        for a, om in pts:
            prob._cache_key = None  # a new point: Hill evaluates the orbit afresh, as along a branch
            method.analyse(prob, a, om)

    def solve_then_hill():
        # As along a branch: Hill at the branch's point with its evaluation (the orbit's samples
        # and partials) in the problem's cache, as the continuation leaves it (the residual there,
        # untimed; Newton in Ω from the previous point may land on another branch near a fold);
        # each timed apart.
        tn = th = 0.0
        for (a0, _), (a1, om) in zip(pts[:-1], pts[1:]):
            t0 = time.process_time()
            hbcore.newton(lambda a: prob.residual(a, om) / scale, a0, jac=lambda a: prob.jacobian(a, om) / scale)
            tn += time.process_time() - t0
            prob.residual(a1, om)
            t1 = time.process_time()
            fast.analyse(prob, a1, om)
            th += time.process_time() - t1
        return tn / (len(pts) - 1), th / (len(pts) - 1)

    t = {"newton": [], "nearest": [], "full": [], "after": [], "newton_after": []}
    worst = 0.0
    with single_threaded_blas():
        for a, om in pts:
            worst = max(worst, float(np.max(np.abs(fast.analyse(prob, a, om).multipliers
                                                   - full.analyse(prob, a, om).multipliers))))
        for _ in range(repeats):
            t["newton"].append(_cpu(newton_all)[0] / (len(pts) - 1))
            t["nearest"].append(_cpu(lambda: hill_all(fast))[0] / len(pts))
            t["full"].append(_cpu(lambda: hill_all(full))[0] / len(pts))
            tn, th = solve_then_hill()
            t["newton_after"].append(tn)
            t["after"].append(th)
    med = {k: 1e3 * statistics.median(v) for k, v in t.items()}
    return dict(case=label, nh=nh, points=len(pts), n=prob.n_unknowns, newton_ms=med["newton"],
                nearest_ms=med["nearest"], full_ms=med["full"], ratio=med["nearest"] / med["newton"],
                full_ratio=med["full"] / med["newton"], after_ms=med["after"],
                after_ratio=med["after"] / med["newton_after"], worst=worst)


def sweep_step_overhead(floor_step, newton_step, repeats=5, nh=10):
    """CPU µs per Newton step of a warm 91-point sweep against the floor and hbcore's step."""
    tanh = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-3})
    system = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[tanh])
    omegas, basis = np.linspace(0.2, 2.0, 91), hbcore.FourierBasis(nh)
    hbcore.frequency_response(system, omegas, basis, folds="ignore")
    fl, st, sw = [], [], []
    with single_threaded_blas():
        for _ in range(repeats):
            fl.append(floor_step(nh, clock=time.process_time))
            st.append(newton_step(system, nh, n_rep=3, clock=time.process_time))
            dt, fr = _cpu(lambda: hbcore.frequency_response(system, omegas, basis, folds="ignore"))
            sw.append(dt / fr.iterations.sum())
    f, s, w = (1e6 * statistics.median(v) for v in (fl, st, sw))
    return dict(nh=nh, floor_us=f, step_us=s, sweep_us=w, ratio=w / f, step_ratio=w / s,
                steps=int(fr.iterations.sum()))


def continuation_point_vs_steps(newton_step_of, repeats=5, nh=10):
    """CPU time of a continuation point against the Newton steps it took (Duffing, Nh = 10)."""
    system, basis = _duffing(0.05, 0.1, 0.18), hbcore.FourierBasis(nh)
    hbcore.continue_response(system, (0.5, 2.5), basis)
    br_t, step_t = [], []
    with single_threaded_blas():
        for _ in range(repeats):
            dt, br = _cpu(lambda: hbcore.continue_response(system, (0.5, 2.5), basis))
            br_t.append(dt)
            step_t.append(newton_step_of(system, nh))
    steps = int(np.sum(br.newton_iterations))
    t_br, t_step = statistics.median(br_t), statistics.median(step_t)
    per_point = t_br / br.n_points
    steps_per_point = steps / br.n_points
    return dict(nh=nh, points=br.n_points, ms=1e3 * t_br, steps=steps, step_us=1e6 * t_step,
                point_us=1e6 * per_point, ratio=per_point / (steps_per_point * t_step))


def hill_table(repeats=5):
    """Print the Hill-against-Newton table (``bench_core.py --hill``; part of ``--drivers``)."""
    print("Hill's multipliers per point against the point's warm Newton solve (Duffing c 0.1, k₃ 0.1, F 0.3 "
          "on [0.5, 2.5]; the 2-DOF chain on [0.6, 1.8]; CPU ms, medians):\n")
    print("| case | Nh | unknowns | points | Newton solve | Hill 'nearest' (default) | Hill 'full' (dense) | "
          "nearest / Newton | full / Newton | Hill at the solved point | / its Newton solve | "
          "largest |Δμ| nearest vs full |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case in HILL_CASES:
        h = hill_vs_newton(repeats, case)
        print(f"| {h['case']} | {h['nh']} | {h['n']} | {h['points']} | {h['newton_ms']:.3f} | {h['nearest_ms']:.3f} | "
              f"{h['full_ms']:.3f} | {h['ratio']:.2f}× | {h['full_ratio']:.2f}× | {h['after_ms']:.3f} | "
              f"**{h['after_ratio']:.2f}×** | {h['worst']:.1e} |")
    print("\n('nearest' and 'full': Hill alone at each branch point, the orbit evaluated afresh (the "
          "problem's cache cleared); 'at the solved point': right after the point's Newton solve, as along "
          "a branch, where the problem holds the point's evaluation and Hill's Jacobian is its assembly only.)")


def overheads(floor_step, newton_step, repeats=5):
    """The two overhead ratios of this tree: ``{'sweep': ..., 'continuation': ...}`` (the rows of
    :func:`sweep_step_overhead` and :func:`continuation_point_vs_steps`)."""

    def step_of(system, nh):
        return newton_step(system, nh, n_rep=3, clock=time.process_time)

    return dict(sweep=sweep_step_overhead(floor_step, newton_step, repeats),
                continuation=continuation_point_vs_steps(step_of, repeats))


def overheads_ab(old, rounds=3, repeats=3):
    """The two overhead ratios of revision ``old`` (``git archive``) and of this tree, ``rounds``
    child processes each, alternating (old first in odd rounds, this tree first in even ones):
    ``{'before': [rows], 'after': [rows]}``, one row dict per child."""
    import json
    import os
    import subprocess
    import sys
    import tempfile

    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    out = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="hbcore_old_") as tmp:
        archive = subprocess.run(["git", "-C", root, "archive", old, "hbcore", "plugins"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        trees = [("before", tmp), ("after", root)]
        for r in range(rounds):
            for name, tree in (trees if r % 2 == 0 else trees[::-1]):
                paths = [tree, os.path.join(tree, "plugins", "coulomb_pwm"), os.path.join(tree, "plugins", "contact")]
                env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths + [here]), MPLBACKEND="Agg")
                code = ("import json, bench_core, _drivers; "
                        f"print(json.dumps(_drivers.overheads(bench_core.floor_step, bench_core.newton_step, {repeats})))")
                run = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
                out[name].append(json.loads(run.stdout.strip().splitlines()[-1]))
    return out


def print_overheads_ab(old, rounds=3, repeats=3):
    """The table of :func:`overheads_ab`: medians over the children of each side."""
    print(f"/proc/loadavg: {_loadavg()}\n")
    res = overheads_ab(old, rounds, repeats)
    med = lambda rows, case, key: statistics.median(r[case][key] for r in rows)  # noqa: E731
    print(f"Around the step, {old} (before) against this tree (after): {rounds} child processes a side, "
          f"alternating, each the median of {repeats} repeats (CPU time):\n")
    print("| case | before | after |")
    print("|---|---|---|")
    for label, case, key, fmt in (
            ("floor step, Nh = 10 (µs)", "sweep", "floor_us", "{:.1f}"),
            ("hbcore step, tanh(v/1e-3) (µs)", "sweep", "step_us", "{:.1f}"),
            ("warm sweep, 91 points (µs per Newton step)", "sweep", "sweep_us", "{:.1f}"),
            ("**warm sweep per step / floor**", "sweep", "ratio", "**{:.2f}×**"),
            ("warm sweep per step / hbcore step", "sweep", "step_ratio", "{:.2f}×"),
            ("Duffing continuation, Nh = 10 (ms)", "continuation", "ms", "{:.1f}"),
            ("... its Newton step (µs)", "continuation", "step_us", "{:.1f}"),
            ("... a point (µs)", "continuation", "point_us", "{:.1f}"),
            ("**continuation point / its Newton steps**", "continuation", "ratio", "**{:.2f}×**")):
        print(f"| {label} | {fmt.format(med(res['before'], case, key))} | {fmt.format(med(res['after'], case, key))} |")
    steps = {k: (res[k][0]["sweep"]["steps"], res[k][0]["continuation"]["points"], res[k][0]["continuation"]["steps"])
             for k in res}
    print(f"\n(sweep Newton steps, continuation points and steps: before {steps['before']}, after {steps['after']})")
    print(f"\n/proc/loadavg: {_loadavg()}")


def report(floor_step, newton_step, repeats=5):
    """Print the four tables (the step functions are bench_core's, passed in)."""
    print(f"/proc/loadavg: {_loadavg()}\n")
    print("steady_states against one continuation of the branch (CPU ms, medians of "
          f"{repeats} alternating repeats; HBProblem builds per call):\n")
    print("| call | CPU ms | points | HBProblem builds | / continuation with Hill |")
    print("|---|---|---|---|---|")
    for r in steady_vs_continuation(repeats):
        print(f"| {r['case']} | {r['ms']:.1f} | {r['points']} | {r['builds']} | **{r['ratio']:.2f}×** |")
    print()
    hill_table(repeats)
    s = sweep_step_overhead(floor_step, newton_step, repeats)
    print(f"\nWarm sweep per Newton step, everything outside the step included (tanh(v/1e-3), Nh = {s['nh']}, "
          "91 points, CPU µs, medians):\n")
    print("| floor step | hbcore step | sweep per step | sweep / floor | sweep / step | sweep Newton steps |")
    print("|---|---|---|---|---|---|")
    print(f"| {s['floor_us']:.1f} | {s['step_us']:.1f} | {s['sweep_us']:.1f} | **{s['ratio']:.2f}×** | "
          f"{s['step_ratio']:.2f}× | {s['steps']} |")

    def step_of(system, nh):
        return newton_step(system, nh, n_rep=3, clock=time.process_time)

    c = continuation_point_vs_steps(step_of, repeats)
    print(f"\nA continuation point against its Newton steps (Duffing c 0.05, k₃ 0.1, F 0.18, Nh = {c['nh']}, "
          "CPU, medians):\n")
    print("| branch ms | points | Newton steps | step µs | point µs | point / its steps |")
    print("|---|---|---|---|---|---|")
    print(f"| {c['ms']:.1f} | {c['points']} | {c['steps']} | {c['step_us']:.1f} | {c['point_us']:.1f} | "
          f"**{c['ratio']:.2f}×** |")
    print(f"\n/proc/loadavg: {_loadavg()}")
