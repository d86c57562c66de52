"""Run every benchmark and write one report: Markdown tables + PNG plots under a directory, atomically.

    python benchmarks/run_all.py OUT_DIR            # full (~10-15 min on a busy 2-core machine)
    python benchmarks/run_all.py OUT_DIR --quick    # fewer settings/repeats, a sub-map (~3-4 min)

Writes ``OUT_DIR/report.md``, ``OUT_DIR/pareto.png``, ``OUT_DIR/fig5_map.png`` and
``OUT_DIR/results.json``; each file goes through a temporary file in ``OUT_DIR`` and
``os.replace``, so a reader never sees a half-written report.  Benchmarks:

1. ``bench_core``   — FFT vs the paper's explicit Δ⁺ assembly, same sweep (ratio);
2. ``bench_pareto`` — run time vs error against the exact oracle, with the peer
   ``harmonicbalance`` and the time-domain alternatives, and the recommended setting per target;
3. ``bench_map``    — the fig5 map end to end, serial / process pool / Dask.

(``bench_multidof.py`` belongs to the multi-DOF work and runs on its own.)
"""

import argparse
import io
import json
import logging
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _common as C  # noqa: E402


def _atomic(path, data):
    from hbcore.scenes import atomic_write

    path = atomic_write(path, data)
    os.chmod(path, 0o644)  # mkstemp creates 0600; a report is meant to be read
    return path


def _figure(path, fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    return _atomic(path, buf.getvalue())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--skip", default="", help="comma-separated benchmarks to skip: core,pareto,map")
    args = ap.parse_args(argv)
    # failed points are counted in the tables; their per-point warnings would bury the output
    logging.getLogger("hbcore").setLevel(logging.ERROR)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    os.makedirs(args.out_dir, exist_ok=True)
    t_start = time.perf_counter()
    md = [f"# hbcore benchmark report{' (quick)' if args.quick else ''}", "",
          f"Command: `python benchmarks/run_all.py {args.out_dir}{' --quick' if args.quick else ''}`", "",
          f"Start: {C.machine_line()}", "",
          "Every time is the median of repeated runs with (min..max); ratios are measured in this run.", ""]
    summary = {"machine_start": C.machine_line(), "quick": args.quick}

    if "core" not in skip:
        import bench_core

        print("bench_core ...", flush=True)
        reps = args.repeats or (3 if args.quick else 5)
        rows = bench_core.run([10, 50] if args.quick else [10, 50, 100], reps)
        tab = C.markdown_table(
            ["load", "law", "Nh", "K", "fft ms/pt median (min..max)", "it/pt", "conv", "Δ⁺ cached ms/pt",
             "Δ⁺ / fft", "Δ⁺ per Ω ms/pt", "Δ⁺(Ω) / fft"],
            [[r["load"], r["law"], r["nh"], r["K"], C.fmt_ms(r["fft"], r["fft_min"], r["fft_max"]), f"{r['it']:.1f}",
              f"{100 * r['conv']:.0f}%", f"{r['explicit']:.3g}", f"{r['ratio']:.1f}x", f"{r['explicit_omega']:.3g}",
              f"{r['ratio_omega']:.1f}x"] for r in rows])
        md += ["## 1. Assembly: FFT vs the paper's explicit Δ⁺ (bench_core)", "",
               f"91-point warm sweep Ω ∈ [0.2, 2], tanh friction ε = 1e-3 (absolute) and the exact DLFT law, "
               f"{reps} repeats.", "", tab, ""]
        summary["core"] = [{k: (v if isinstance(v, (str, int)) else float(v)) for k, v in r.items()} for r in rows]

    if "pareto" not in skip:
        import bench_pareto

        print("bench_pareto ...", flush=True)
        S, refs, reps = bench_pareto.run(args.quick, args.repeats)
        sums, t1, t2, t3, t4 = bench_pareto.tables(S, refs, reps)
        _figure(os.path.join(args.out_dir, "pareto.png"), bench_pareto.plot(S))
        md += ["## 2. Run time vs error (bench_pareto)", "", bench_pareto.__doc__.split("\n\n", 1)[1].split("    python")[0].strip(),
               "", f"HB settings: {reps} repeats; time-domain settings: fewer (seconds each).", "",
               "![Pareto](pareto.png)", "", "### All settings", "", t1, "",
               "### Recommendation: fastest setting per target error", "", t2, "",
               "### Baselines in the same run (ratios)", "", t4, "",
               "### Per-case relative error of the exact-law Nh ladder", "", t3, ""]
        summary["pareto"] = sums
        summary["references"] = refs

    if "map" not in skip:
        import bench_map

        print("bench_map ...", flush=True)
        results, maps, identical, g, reps = bench_map.run(args.quick, args.repeats)
        _figure(os.path.join(args.out_dir, "fig5_map.png"), bench_map.plot(maps, g))
        md += ["## 3. Throughput: the fig5 map end to end (bench_map)", "",
               f"{len(g[0])} α × {len(g[1])} Ω at Nh = {bench_map.N_HARMONICS}, load {bench_map.LOAD}, exact friction, "
               f"{reps} repeats.", "", bench_map.table(results, maps, identical), "", "![fig5 map](fig5_map.png)", ""]
        summary["map"] = {k: v for k, v in results.items()}

    md += [f"End: {C.machine_line()}", "", f"Total benchmark time {time.perf_counter() - t_start:.0f} s.", ""]
    summary["machine_end"] = C.machine_line()
    from hbcore.scenes import _jsonable

    _atomic(os.path.join(args.out_dir, "results.json"), json.dumps(_jsonable(summary), indent=2) + "\n")
    path = _atomic(os.path.join(args.out_dir, "report.md"), "\n".join(md))
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main()
