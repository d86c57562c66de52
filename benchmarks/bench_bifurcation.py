"""What a fold curve costs against the sweeps that locate the same folds (issue 21).

Case: the Duffing oscillator x'' + 0.1x' + x + 0.3x³ = F cos Ωt (Nh = 9), F from 0.05 to 1.0:
the hysteresis region of the (F, Ω) plane between its two folds, ending in the cusp at
F = 0.0937765.  The fold curve, ``hbcore.bifurcation_curve`` from the first fold at F = 0.5
through the cusp and back along the other fold, once with the forcing amplitude as the pair
``(system, 'forcing_scale')`` (analytic ∂R/∂λ, one HB problem for every F) and once as a
callable ``F -> System`` (∂R/∂λ by differences, a problem built per F); against the sweeps at
the curve's own values of F that locate the same folds:

* one ``continue_response`` (pseudo-arclength in Ω, folds located by Brent) per value;
* one dense ``frequency_response`` (400 values of Ω, folds followed and located) per value:
  the sweeps a map of the plane is made of.

Every curve point is checked against the nearest fold the sweep at its F located.  Prints
CPU-time medians of ``--repeat`` runs, the ratios and the load.  Run under
``flock /work/bench.lock`` on a shared machine:

    python benchmarks/bench_bifurcation.py [--repeat 3]
"""

import argparse
import os
import sys
import time

import numpy as np

import hbcore

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _common import timed  # noqa: E402

BASE = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.5}},
                     nonlinearities=[hbcore.Nonlinearity("0.3*x**3")])
BASIS = hbcore.FourierBasis(9)
OMEGAS = (0.5, 3.0)


def duffing(F):
    return BASE.replace(forcing={"cos": {1: F}})


def _cpu(run, repeat):
    out, times = timed(run, repeat, clock=time.process_time)
    return float(np.median(times)), out


def _nearest(folds, omega):
    return min((abs(f - omega) for f in folds), default=float("inf"))


def main(repeat=3):
    start = hbcore.continue_response(duffing(0.5), OMEGAS, BASIS).folds[0]
    curves = {
        "curve, (system, 'forcing_scale')": lambda: hbcore.bifurcation_curve(
            (duffing(1.0), "forcing_scale"), start, (0.05, 1.0), lam0=0.5),
        "curve, callable F -> System": lambda: hbcore.bifurcation_curve(duffing, start, (0.05, 1.0), lam0=0.5),
    }
    results = {name: _cpu(run, repeat) for name, run in curves.items()}
    values = results["curve, (system, 'forcing_scale')"][1].values  # the sweeps at the curve's own λ values
    sweeps = {
        "continue_response at each λ": lambda: [hbcore.continue_response(duffing(F), OMEGAS, BASIS) for F in values],
        "frequency_response (400 Ω) at each λ": lambda: [
            hbcore.frequency_response(duffing(F), np.linspace(*OMEGAS, 400), BASIS) for F in values],
    }
    results.update({name: _cpu(run, repeat) for name, run in sweeps.items()})
    print(f"Duffing fold curve over F in [0.05, 1.0] through the cusp, Nh = {BASIS.n_harmonics}; sweeps at the "
          f"curve's {len(values)} values of F; CPU medians of {repeat}; load {os.getloadavg()[0]:.2f} (1 min) "
          f"on {os.cpu_count()} cores")
    for name, (t, _) in results.items():
        print(f"  {name:40s} {t:8.3f} s")
    curve = results["curve, (system, 'forcing_scale')"][1]
    for name in sweeps:
        found = [[p.omega for p in r.folds] for r in results[name][1]]
        diffs = np.array([_nearest(f, om) for f, om in zip(found, curve.omega)])
        located = np.isfinite(diffs) & (diffs < 1e-6)
        print(f"  vs {name}: the sweeps locate {int(located.sum())}/{len(values)} of the curve's folds, largest "
              f"difference {np.max(diffs[located]):.1e} in Ω; CPU sweeps / curve: "
              + ", ".join(f"{results[name][0] / results[c][0]:.1f}x ({c[7:]})" for c in curves))
    print(f"  cusp: F = {curve.cusps[0].value:.10f}, Ω = {curve.cusps[0].omega:.10f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    main(args.repeat)
