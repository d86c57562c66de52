"""The Nh = 1000 exact-friction sweep with every option at its default (issue 23).

Exact (DLFT) Coulomb friction on the paper's oscillator, PWM load 0.6, α = 0.8 (benchmarks/_common
case "PWM a=0.8 N=0.6"), 20 points Ω = 0.1 … 2.0, ``hbcore.frequency_response(system, omegas,
FourierBasis(nh))``: one line per point (converged, Newton steps, CPU so far), then the total CPU
and the load (docs/benchmarks.md, section 5, "A sweep at Nh = 1000 with the default options").

    python benchmarks/bench_high_nh_sweep.py               # Nh = 1000, 20 points
    python benchmarks/bench_high_nh_sweep.py --nh 500 --points 40
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _common as C  # noqa: E402
import hbcore  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nh", type=int, default=1000)
    ap.add_argument("--points", type=int, default=20)
    args = ap.parse_args(argv)
    case = next(c for c in C.cases() if c.label.startswith("PWM"))
    system = C.build_system(case, "exact")
    omegas = np.linspace(0.1, 2.0, args.points)
    print(f"load {os.getloadavg()[0]:.1f}; {case.label}, Nh = {args.nh}, {args.points} points", flush=True)
    t0 = time.process_time()

    def report(i, sol):
        print(f"  {i:3d}  Ω = {sol.omega:.4f}  {sol.status.name:10s} {sol.n_iter:5d} steps"
              f"  CPU so far {time.process_time() - t0:7.1f} s", flush=True)

    with single_threaded_blas():
        fr = hbcore.frequency_response(system, omegas, hbcore.FourierBasis(args.nh), callback=report)
    print(f"total CPU {time.process_time() - t0:.1f} s; {int(fr.converged.sum())} of {fr.n_points} converged; "
          f"load {os.getloadavg()[0]:.1f}")
    print(fr.message)


if __name__ == "__main__":
    main()
