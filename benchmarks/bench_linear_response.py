"""Cost of hbcore.linear_response (issue 25): 100 probes by Hill and by the exact (saltation) path.

    python benchmarks/bench_linear_response.py [--repeats 5]

Cases: the damped Mathieu oscillator of docs/linear_response.md at Nh = 16 (Hill: one dense
solve of size 33 a probe), the same orbit refined (the exact path on a smooth orbit: A(τ)
evaluated at the Gauss points), and the reference plugin's exact PWM stick-slip orbit at
Ω = 0.45 (the exact path with constant A in each mode).  Prints the median (min..max) wall and
CPU time of each call and ``/proc/loadavg`` (timings on the shared machine are noisy: quote the
load beside them).
"""

import argparse
import os
import statistics
import time

import numpy as np


def _time(fn, repeats):
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), min(walls), max(walls), statistics.median(cpus), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    import hbcore
    from hbcore_coulomb_pwm.model import make_load, torsional_oscillator

    mathieu = hbcore.System(1.0, 0.2, 1.0, forcing={"cos": {1: 0.3}},
                            nonlinearities=[hbcore.Nonlinearity("0.4*x*cos(phi)")])
    sol = hbcore.solve(mathieu, 1.3, hbcore.FourierBasis(16))
    smooth = hbcore.refine(sol)
    pwm = hbcore.refine(hbcore.solve(torsional_oscillator(make_load("pwm_exact", Q=0.6, alpha=0.5)), 0.45,
                                     hbcore.FourierBasis(25)))
    cases = [("Mathieu, Nh = 16, hill", sol, np.linspace(0.05, 3.0, 100) + 0.0123),
             ("Mathieu refined, saltation", smooth, np.linspace(0.05, 3.0, 100) + 0.0123),
             ("PWM stick-slip (plugin), saltation", pwm, np.linspace(0.02, 2.0, 100) + 0.0037)]
    for _, s, probes in cases:  # warm-up: imports, compiled kernels
        hbcore.linear_response(s, probes[:2])
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    print(f"load {' '.join(load)} (cores: {os.cpu_count()})")
    for name, s, probes in cases:
        med, lo, hi, cpu, resp = _time(lambda: hbcore.linear_response(s, probes), args.repeats)
        print(f"{name}: 100 probes wall {med:.3f} s ({lo:.3f}..{hi:.3f}), CPU {cpu:.3f} s, "
              f"{resp.n_steps} Magnus steps, {resp.n_fev} evaluations")


if __name__ == "__main__":
    main()
