"""Issue 22's table in one run: every speed goal against its baseline, measured side by side.

Rows (each against a baseline run in this process, CPU time with BLAS on one thread, medians of
alternating rounds; the main job in a child process, wall and CPU):

* peers (``bench_peers.py``): ``harmonicbalance`` and pyHarm on the tanh friction sweep, the exact
  (DLFT) friction sweep, the Duffing continuation at Nh = 10 and 50 and the Jenkins chain; goal
  peer / hbcore ≥ 10×.  pyHarm's DLFT answer depends on its penalty (not the exact orbit hbcore
  computes: docs/benchmarks.md section 9), so that row is shown without a goal;
* a warm sweep's time per Newton step against the bare-numpy floor of a step (``_drivers``),
  goal ≤ 2×; a continuation point against its Newton steps, goal ≤ 3×;
* ``steady_states(stability=True)`` against ``continue_response(stability='hill')`` of the same
  branch, goal ≤ 3×, with the ``HBProblem`` builds of the call;
* Hill's multipliers per point against the point's warm Newton solve (``_drivers.HILL_CASES``),
  goal ≤ 1×;
* ``hbcore.refine`` per point from an Nh = 25 seed (``bench_refine.py``'s 25 cases), goal ≤ 20 ms;
  the Jenkins chain's refine (Nh = 7 seeds at 4 frequencies), goal ≤ 50 ms;
* the fig5 map (11 α rows × 200 Ω, ``bench_map.py``) with the default pool against serial: the
  pool must not lose (its wall time ≤ serial's + 5 %), the schedule it chose printed;
* the main job, ``hbcore run --no-progress`` into a temporary folder: wall time, goal ≤ 60 s
  (CPU time of the child and its workers beside it).

``/proc/loadavg`` is printed at the start, the end and beside each row: a loaded machine moves
every absolute figure (the ratios less so).

    python benchmarks/bench_issue22.py [--rounds 3] [--repeats 3] [--skip peers,map,main] [--json out.json]
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy (bench_peers does the same): CPU time is summed over threads

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import hbcore  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402

import _drivers  # noqa: E402
from _drivers import _loadavg  # noqa: E402

PARTS = ("peers", "drivers", "hill", "refine", "map", "main")


def _row(case, hbcore_fig, baseline, ratio, goal, met, load=None):
    return dict(case=case, hbcore=hbcore_fig, baseline=baseline, ratio=float(ratio), goal=goal,
                met=None if met is None else bool(met),
                load=load or _loadavg().split()[0])


def peer_rows(rounds):
    import bench_peers as P

    found = P.peers()
    results = P.measure(P.pairs([10, 50], ["tanh", "exact", "duffing", "jenkins"], found), rounds)
    rows = []
    for r in results:
        label = f"{r['case']}, Nh = {r['nh']}"
        same = "DLFT" not in r["case"]  # pyHarm's DLFT answer is its penalty's, not the exact orbit
        rows.append(_row(label, f"{r['hb_ms']:.1f} ms ({r['hb_pts']} points)",
                         f"{r['peer']} {r['peer_ms']:.1f} ms ({r['peer_pts']} points)", r["ratio"],
                         "≥ 10×" if same else "— (not the same answer)", (r["ratio"] >= 10.0) if same else None))
    return rows


def driver_rows(repeats):
    import bench_core as B

    def step_of(system, nh):
        return B.newton_step(system, nh, n_rep=3, clock=time.process_time)

    sw = _drivers.sweep_step_overhead(B.floor_step, B.newton_step, repeats)
    rows = [_row("warm sweep per Newton step, tanh(v/1e-3), Nh = 10, 91 points",
                 f"{sw['sweep_us']:.1f} µs ({sw['steps']} steps)", f"floor {sw['floor_us']:.1f} µs",
                 sw["ratio"], "≤ 2×", sw["ratio"] <= 2.0)]
    co = _drivers.continuation_point_vs_steps(step_of, repeats)
    rows.append(_row(f"continuation point, Duffing Nh = 10 ({co['points']} points, {co['steps']} steps)",
                     f"{co['point_us']:.1f} µs a point", f"its steps {co['step_us']:.1f} µs each",
                     co["ratio"], "≤ 3×", co["ratio"] <= 3.0))
    st = {r["case"]: r for r in _drivers.steady_vs_continuation(repeats)}
    s, c = st["steady_states(stability=True)"], st["continue_response(stability='hill')"]
    rows.append(_row(f"steady_states(stability=True), Duffing, 46 Ω, Nh = 15 ({s['builds']} HBProblem builds)",
                     f"{s['ms']:.0f} ms", f"continue_response(stability='hill') {c['ms']:.0f} ms", s["ratio"],
                     "≤ 3×", s["ratio"] <= 3.0))
    return rows


def hill_rows(repeats):
    rows = []
    for case in _drivers.HILL_CASES:
        h = _drivers.hill_vs_newton(repeats, case)
        rows.append(_row(f"Hill per point, {h['case']} Nh = {h['nh']} ({h['n']} unknowns, {h['points']} points; "
                         f"|Δμ| vs dense {h['worst']:.0e})", f"{h['nearest_ms']:.3f} ms",
                         f"Newton solve {h['newton_ms']:.3f} ms", h["ratio"], "≤ 1×", h["ratio"] <= 1.0))
        rows.append(_row(f"... at the solved point (the problem's evaluation cached, as along a branch)",
                         f"{h['after_ms']:.3f} ms", "its Newton solve", h["after_ratio"], "≤ 1×", h["after_ratio"] <= 1.0))
    return rows


def _cpu_median(fn, repeats):
    times = []
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        times.append(time.process_time() - c0)
    return statistics.median(times)


def refine_rows(repeats):
    import bench_refine
    from hbcore_contact import models
    from hbcore_coulomb_pwm.model import torsional_oscillator

    import _common as C

    warnings.simplefilter("ignore")
    with single_threaded_blas():
        seeds = [hbcore.solve(torsional_oscillator(load, zeta=C.ZETA), om, hbcore.FourierBasis(25))
                 for _, load, om in bench_refine.cases()]
        seeds = [s for s in seeds if s.success]
        hbcore.refine(seeds[0])
        ms = [1e3 * _cpu_median(lambda s=s: hbcore.refine(s), repeats) for s in seeds]
        chain, b7 = models.two_dof_jenkins(), hbcore.FourierBasis(7, n_samples=1024)
        jseeds = [hbcore.solve(chain, w, b7) for w in (24.5, 25.0, 26.0, 27.5)]
        hbcore.refine(jseeds[0])
        jms = [1e3 * _cpu_median(lambda s=s: hbcore.refine(s), max(1, repeats // 2)) for s in jseeds]
    m, j = statistics.median(ms), statistics.median(jms)
    return [_row(f"refine from an Nh = 25 seed, exact friction ({len(ms)} points; spread {min(ms):.1f}-{max(ms):.1f})",
                 f"{m:.1f} ms a point", "goal 20 ms", m / 20.0, "≤ 20 ms", m <= 20.0),
            _row(f"refine, Jenkins chain (4 points; spread {min(jms):.1f}-{max(jms):.1f})",
                 f"{j:.1f} ms a point", "goal 50 ms", j / 50.0, "≤ 50 ms", j <= 50.0)]


def map_rows(repeats):
    import bench_map

    alphas, omegas = bench_map.grid(quick=True)
    basis = hbcore.FourierBasis(bench_map.N_HARMONICS)
    hbcore.response_map(bench_map.build_row, alphas[:1], omegas[:5], basis)
    serial, pooled, schedule = [], [], ""
    for k in range(repeats):
        for ex in ((None, "process") if k % 2 == 0 else ("process", None)):
            m = hbcore.response_map(bench_map.build_row, alphas, omegas, basis, executor=ex, max_workers=2)
            (serial if ex is None else pooled).append(m.wall_time)
            if ex is not None:
                schedule = m.schedule
    s, p = statistics.median(serial), statistics.median(pooled)
    return [_row(f"fig5 map, {alphas.size} × {omegas.size}: default pool against serial (chose: {schedule})",
                 f"{p:.2f} s wall", f"serial {s:.2f} s", s / p, "pool ≤ serial + 5 %", p <= 1.05 * s)]


def main_job_rows():
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("OPENBLAS_NUM_THREADS", None)  # the job as a user runs it
    env.pop("OMP_NUM_THREADS", None)
    with tempfile.TemporaryDirectory(prefix="hbcore_issue22_") as out:
        r0, t0, l0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter(), _loadavg().split()[0]
        p = subprocess.run([sys.executable, "-m", "hbcore_cli", "run", "--out", out, "--no-progress"], env=env,
                           cwd=ROOT, capture_output=True, text=True)
        wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode:
        raise RuntimeError(f"hbcore run failed:\n{p.stderr[-3000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return [_row("the main job, hbcore run --no-progress", f"{wall:.1f} s wall ({cpu:.1f} s CPU)", "goal 60 s",
                 wall / 60.0, "≤ 60 s", wall <= 60.0, load=f"{l0}->{_loadavg().split()[0]}")]


def print_table(rows):
    print("| case | hbcore | baseline | ratio | goal | met | load |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        met = "—" if r["met"] is None else ("yes" if r["met"] else "**no**")
        print(f"| {r['case']} | {r['hbcore']} | {r['baseline']} | {r['ratio']:.2f}× | {r['goal']} | {met} | {r['load']} |")


def _write_json(path, payload):
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as fh:
        json.dump(payload, fh, indent=1)
    os.replace(tmp, path)  # an earlier file is replaced whole, never half-written


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of the peer cases")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the in-process cases")
    ap.add_argument("--skip", default="", help=f"comma list of parts to leave out, among {', '.join(PARTS)}")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)
    skip = {s for s in args.skip.split(",") if s}
    unknown = skip - set(PARTS)
    if unknown:
        ap.error(f"--skip got {sorted(unknown)}; allowed: {', '.join(PARTS)}")
    start = _loadavg()
    print(f"/proc/loadavg at start: {start}")
    print(f"hbcore {hbcore.__file__}; CPU time with one BLAS thread unless said; medians\n")
    parts = {"peers": lambda: peer_rows(args.rounds), "drivers": lambda: driver_rows(args.repeats),
             "hill": lambda: hill_rows(args.repeats), "refine": lambda: refine_rows(args.repeats),
             "map": lambda: map_rows(max(1, args.repeats // 2)), "main": main_job_rows}
    rows = []
    for name in PARTS:
        if name not in skip:
            t0 = time.perf_counter()
            rows.extend(parts[name]())
            print(f"  {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    print_table(rows)
    end = _loadavg()
    print(f"\n/proc/loadavg at end: {end}")
    if args.json:
        _write_json(args.json, dict(load_start=start, load_end=end, rows=rows))
    return rows


if __name__ == "__main__":
    main()
