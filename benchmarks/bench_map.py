"""Throughput: the fig5 map θ_rms(α, Ω) end to end, serial and in parallel (hbcore.response_map).

Map: 41 duty ratios α ∈ [0, 1] × 200 frequencies Ω ∈ [0.1, 2], load level 0.6 (the heavy panel of
Fig. 5), PWM Eq. (10) series (50 harmonics, clipped), exact DLFT friction, Nh = 50 (default K).
Every row is a warm-started sweep; rows run serially, in a 2-process pool, and (if installed)
on a local Dask cluster through ``client.get_executor()``.  End to end = system build, sweeps,
result assembly, process start-up included.  Median of ``--repeats`` maps, spread printed.

    python benchmarks/bench_map.py            # full map, 3 repeats
    python benchmarks/bench_map.py --quick    # 11 α rows, 1 repeat
"""

import argparse
import sys

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402

import _common as C  # noqa: E402

LOAD = 0.6
N_HARMONICS = 50


def build_row(alpha):
    """System of one map row (module level: it is pickled to the workers)."""
    from hbcore_coulomb_pwm import loads, model

    return model.torsional_oscillator(loads.FourierLoad.pwm(LOAD, float(alpha), 0.0, 50), zeta=C.ZETA,
                                      friction="exact")


def grid(quick=False):
    return np.linspace(0.0, 1.0, 11 if quick else 41), np.linspace(0.1, 2.0, 200)


def dask_available():
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def run(quick=False, repeats=None, workers=2, use_dask=True, log=print):
    repeats = repeats or (1 if quick else 3)
    alphas, omegas = grid(quick)
    basis = hbcore.FourierBasis(N_HARMONICS)
    modes = [("serial", None), (f"process pool ({workers})", "process")]
    results = {}
    maps = {}
    for label, ex in modes:
        times = []
        for _ in range(repeats):
            m = hbcore.response_map(build_row, alphas, omegas, basis, executor=ex, max_workers=workers)
            times.append(m.wall_time)
        maps[label] = m
        results[label] = times
        log(f"  {label:<24} {np.median(times):7.2f} s  ({1e3 * np.median(times) / m.converged.size:.3f} ms/pt, "
            f"{int(m.converged.sum())}/{m.converged.size} converged)")
    if use_dask and dask_available():
        from distributed import Client, LocalCluster

        label = f"dask LocalCluster ({workers})"
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            ex = client.get_executor()
            times = []
            for _ in range(repeats):
                m = hbcore.response_map(build_row, alphas, omegas, basis, executor=ex)
                times.append(m.wall_time)
        maps[label] = m
        results[label] = times
        log(f"  {label:<24} {np.median(times):7.2f} s  ({int(m.converged.sum())}/{m.converged.size} converged)")
    ref = maps["serial"]
    identical = {k: bool(np.array_equal(ref.rms, v.rms, equal_nan=True)) for k, v in maps.items()}
    return results, maps, identical, (alphas, omegas), repeats


def breakdown(maps, workers):
    """Where a map's time goes, per mode: points (inside the sweeps), rows (build + sweep), the rest.

    ``points`` = Σ of the per-point times the sweeps measured, ``rows`` = Σ row times (system
    build, problem set-up, start, sweep), ``rest`` = wall − rows/workers (pool start-up, pickling,
    result assembly, idle workers at the end).  Newton steps per point and the cost per step
    come from the same maps.
    """
    out = []
    for label, m in maps.items():
        n_w = workers if label.startswith("process") else (1 if label == "serial" else workers)
        pts = float(np.sum(m.times))
        rows = float(np.sum(m.row_times))
        out.append(dict(mode=label, wall=m.wall_time, points=pts, rows=rows, rest=m.wall_time - rows / n_w,
                        it_pt=float(np.mean(m.iterations)), ms_pt=1e3 * pts / m.times.size,
                        us_step=1e6 * pts / max(int(np.sum(m.iterations)), 1)))
    return out


def row_profile(maps):
    """Per α row of the serial map: ms per point and Newton steps per point (which rows cost)."""
    m = maps["serial"]
    return [dict(alpha=float(a), ms_pt=1e3 * float(np.mean(m.times[i])), it_pt=float(np.mean(m.iterations[i])))
            for i, a in enumerate(m.rows)]


def print_breakdown(maps, workers):
    print("| mode | wall s | Σ point times s | Σ row times s | rest s | Newton steps/pt | ms/pt in sweeps | µs/step |")
    print("|---|---|---|---|---|---|---|---|")
    for r in breakdown(maps, workers):
        print(f"| {r['mode']} | {r['wall']:.2f} | {r['points']:.2f} | {r['rows']:.2f} | {r['rest']:.2f} | "
              f"{r['it_pt']:.2f} | {r['ms_pt']:.3f} | {r['us_step']:.0f} |")
    prof = row_profile(maps)
    pick = prof[:: max(1, len(prof) // 10)]
    print("\nSerial map, per α row: " + ", ".join(f"α={r['alpha']:.2f}: {r['ms_pt']:.2f} ms/pt, {r['it_pt']:.2f} it/pt"
                                                for r in pick))


def table(results, maps, identical):
    serial = np.median(results["serial"])
    rows = []
    for label, times in results.items():
        med, lo, hi = C.spread(times)
        m = maps[label]
        rows.append([label, f"{med:.2f} ({lo:.2f}..{hi:.2f})", f"{1e3 * med / m.converged.size:.3f}",
                     f"{serial / med:.2f}x", f"{int(m.converged.sum())}/{m.converged.size}",
                     "yes" if identical[label] else "NO"])
    return C.markdown_table(["mode", "map wall time s median (min..max)", "ms/point", "speed-up vs serial",
                             "converged", "identical to serial"], rows)


def plot(maps, grid_):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alphas, omegas = grid_
    m = maps["serial"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cs = ax.contourf(omegas, alphas, m.rms, levels=24, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="θ_rms")
    ax.set(xlabel="Ω", ylabel="α", title=f"fig5 map, load {LOAD}, Nh={N_HARMONICS} ({m.converged.sum()}/{m.converged.size} converged)")
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args(argv)
    print(C.machine_line())
    results, maps, identical, g, repeats = run(args.quick, args.repeats, args.workers, not args.no_dask)
    print(f"\n{len(g[0])} α × {len(g[1])} Ω, {repeats} repeats\n")
    print(table(results, maps, identical))
    print("\nWhere the time goes (last repeat of each mode):\n")
    print_breakdown(maps, args.workers)
    print(C.machine_line())


if __name__ == "__main__":
    main()
