"""Calibrate the exact stick-slip oracle against the paper's Fig. 3-5 claims.

Usage::

    PYTHONPATH=plugins/coulomb_pwm python plugins/coulomb_pwm/scripts/calibrate_oracle.py \
        [--levels 0.6 0.4 ...] [--kinds exact series series_raw] [--jobs 2] [--out FILE.json]

Prints a report to stdout; writes a JSON file only when ``--out`` is given
(refuses to overwrite an existing file unless ``--force``).

Defaults follow the paper: zeta = 0.07, Tp = 1, r*mu_s = 1, PWM with tau_g = 0,
50 harmonics for the series kinds.  Paper claims checked:

* Fig. 3: Gibbs overshoot / undershoot of the 50-harmonic series (alpha = 0.8).
* Fig. 4: theta_rms(alpha=0.4) < theta_rms(1) for Omega in 0.31-0.52;
  theta_rms(0.8) < theta_rms(1) for 0.24-0.65; ratio rms(1)/rms(0.8) = 1.5 at 0.45.
* Fig. 5b (load 0.6): theta_rms(Omega=0.53, alpha=0.8) = 0.591, 35 % below alpha = 1.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.optimize import brentq

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from hbcore_coulomb_pwm import loads, reference as R  # noqa: E402

DEFS = ("theta_rms", "theta_rms_ac")


def point(args):
    omega, level, duty, kind = args
    load = level if duty == 1.0 else R.pwm_load(level, duty, kind)
    r = R.solve_periodic(omega, load)
    return dict(omega=omega, level=level, duty=duty, kind=kind, theta_rms=r.theta_rms,
                theta_rms_ac=r.theta_rms_ac, stick=r.stick_fraction, status=r.status,
                time=r.time, e_fr=r.e_friction)


def rms(omega, level, duty, kind, which):
    return point((omega, level, duty, kind))[which]


def bands(grid, diff, refine):
    """Intervals of the grid where diff < 0, edges refined by ``refine(a, b)``."""
    neg = diff < 0
    out = []
    i = 0
    n = len(grid)
    while i < n:
        if neg[i]:
            j = i
            while j + 1 < n and neg[j + 1]:
                j += 1
            lo = refine(grid[i - 1], grid[i]) if i > 0 else grid[0]
            hi = refine(grid[j], grid[j + 1]) if j + 1 < n else grid[-1]
            out.append((round(float(lo), 4), round(float(hi), 4)))
            i = j + 1
        else:
            i += 1
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=float, nargs="+", default=[0.3, 0.4, 0.5, 0.6, 0.8])
    ap.add_argument("--series-levels", type=float, nargs="+", default=[0.6])
    ap.add_argument("--kinds", nargs="+", default=["exact", "series", "series_raw"])
    ap.add_argument("--omin", type=float, default=0.1)
    ap.add_argument("--omax", type=float, default=1.0)
    ap.add_argument("--dom", type=float, default=0.02)
    ap.add_argument("--series-omin", type=float, default=0.16,
                    help="series kinds are ~10x costlier: narrower grid, edges by interpolation")
    ap.add_argument("--series-omax", type=float, default=0.76)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-refine", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    if a.out and os.path.exists(a.out) and not a.force:
        ap.error(f"--out {a.out} exists; pass --force to overwrite")

    report = {}
    g = loads.gibbs_extremes(1.0, 0.8, 0.0, 50)
    print(f"Fig.3 Gibbs (Q=1, alpha=0.8, 50 harmonics): max N - Q = {g.overshoot:.6f}, "
          f"min N = {g.undershoot:.6f}")
    report["gibbs"] = dict(overshoot=g.overshoot, undershoot=g.undershoot)

    grid = np.round(np.arange(a.omin, a.omax + 1e-9, a.dom), 6)
    sgrid = np.round(np.arange(a.series_omin, a.series_omax + 1e-9, a.dom), 6)
    grids = {k: (grid if k == "exact" else sgrid) for k in a.kinds}
    tasks = []
    for kind in a.kinds:
        levels = a.levels if kind == "exact" else a.series_levels
        for level in levels:
            for duty in (0.4, 0.8):
                tasks += [(float(om), level, duty, kind) for om in grids[kind]]
    for level in sorted(set(a.levels) | set(a.series_levels)):
        tasks += [(float(om), level, 1.0, "const") for om in np.union1d(grid, sgrid)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as ex:
        results = list(ex.map(point, tasks, chunksize=8))
    print(f"{len(tasks)} grid points in {time.perf_counter() - t0:.1f} s wall ({a.jobs} jobs)")
    table = {(r["omega"], r["level"], r["duty"], r["kind"]): r for r in results}
    bad = [r for r in results if r["status"] < 0]
    print(f"  failed points: {len(bad)}" + "".join(
        f"\n    {r['kind']} load={r['level']} alpha={r['duty']} omega={r['omega']}" for r in bad))
    report["failed"] = bad
    for kind in ["const"] + a.kinds:
        ts = [r["time"] for r in results if r["kind"] == kind]
        if ts:
            print(f"  time/point {kind:10s}: median {np.median(ts)*1e3:.0f} ms, max {max(ts)*1e3:.0f} ms")
    report["timing_ms"] = {k: float(np.median([r["time"] for r in results if r["kind"] == k]) * 1e3)
                           for k in ["const"] + a.kinds}

    report["fig4"] = {}
    for kind in a.kinds:
        levels = a.levels if kind == "exact" else a.series_levels
        for level in levels:
            g_k = grids[kind]
            for which in DEFS:
                r1 = np.array([table[(float(om), level, 1.0, "const")][which] for om in g_k])
                line = [f"[{kind} load={level} {which}]"]
                entry = {}
                for duty in (0.4, 0.8):
                    rd = np.array([table[(float(om), level, duty, kind)][which] for om in g_k])
                    diff = dict(zip(g_k, rd - r1))

                    def refine(x0, x1, duty=duty, diff=diff):
                        if a.no_refine or kind != "exact":
                            # linear interpolation of the sign change (series kinds: cost)
                            d0, d1 = diff[x0], diff[x1]
                            return x0 + (x1 - x0) * d0 / (d0 - d1)
                        f = lambda om: rms(om, level, duty, kind, which) - rms(om, level, 1.0, "const", which)
                        return brentq(f, x0, x1, xtol=2e-4)

                    b = bands(g_k, rd - r1, refine)
                    entry[f"bands_alpha{duty}"] = b
                    line.append(f"alpha={duty}: {b}")
                ratio = rms(0.45, level, 1.0, "const", which) / rms(0.45, level, 0.8, kind, which)
                entry["ratio_045"] = ratio
                line.append(f"rms(1)/rms(0.8)@0.45 = {ratio:.4f}")
                report["fig4"][f"{kind}|{level}|{which}"] = entry
                print("  ".join(line))

    print("Fig.5b (load 0.6, Omega = 0.53):")
    report["fig5b"] = {}
    r1 = point((0.53, 0.6, 1.0, "const"))
    for kind in a.kinds:
        r8 = point((0.53, 0.6, 0.8, kind))
        for which in DEFS:
            red = 1 - r8[which] / r1[which]
            print(f"  {kind:10s} {which:12s}: rms(0.8) = {r8[which]:.6f}, rms(1) = {r1[which]:.6f}, "
                  f"reduction {100*red:.1f} %  ({r8['time']*1e3:.0f} ms)")
            report["fig5b"][f"{kind}|{which}"] = dict(rms08=r8[which], rms1=r1[which], reduction=red)
    # where along alpha does the paper's 0.591 sit, and where is the minimum?
    alphas = np.round(np.arange(0.70, 0.951, 0.01), 4)
    vals = np.array([rms(0.53, 0.6, al, "exact", "theta_rms") for al in alphas])
    k = int(np.argmin(vals))
    print(f"  exact pulse, alpha scan at 0.53: min rms {vals[k]:.4f} at alpha = {alphas[k]:.2f}")
    f = lambda al: rms(0.53, 0.6, al, "exact", "theta_rms") - 0.591
    if vals[0] > 0.591 > vals[k]:
        al = brentq(f, alphas[0], alphas[k], xtol=1e-4)
        print(f"  rms = 0.591 is reached at alpha = {al:.4f}")
        report["fig5b"]["alpha_at_0591"] = al
    report["fig5b"]["alpha_min"] = float(alphas[k])
    report["fig5b"]["rms_min"] = float(vals[k])
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(report, fh, indent=1, default=float)
    return report


if __name__ == "__main__":
    main()
