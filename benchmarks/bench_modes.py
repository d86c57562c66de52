"""Issue 25's cost goal: a 100-point backbone of the 2-DOF Jenkins chain at Nh = 7 in under 1 s.

    python benchmarks/bench_modes.py [--repeats 5]

The contact plugin's chain (``hbcore_contact.models.two_dof_jenkins`` without its forcing:
masses 0.02 and 1, the Jenkins element kt = 200, Fs = 5 on the light mass, C = 0.002 K),
``hbcore.nonlinear_mode`` over 100 modal amplitudes ``a = 1e-3 .. 10`` (full stick to
macro-slip), at the default AFT sample count (32) and at the 1024 samples of the issue-14
forced sweep.  Prints the median (min..max) wall and CPU time of the whole curve, the Newton
steps, and ``/proc/loadavg`` (timings on the shared machine are noisy: quote the load beside them).
"""

import argparse
import os
import statistics
import time

import numpy as np


def _run(system, amplitudes, basis):
    import hbcore

    t0, c0 = time.perf_counter(), time.process_time()
    curve = hbcore.nonlinear_mode(system, amplitudes, basis)
    return time.perf_counter() - t0, time.process_time() - c0, curve


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    import hbcore
    from hbcore_contact.models import two_dof_jenkins

    system = two_dof_jenkins().replace(forcing=None)
    amplitudes = np.geomspace(1e-3, 10.0, 100)
    _run(system, amplitudes[:3], hbcore.FourierBasis(7))  # warm-up: imports, compiled kernels
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    print(f"load {' '.join(load)} (cores: {os.cpu_count()})")
    for samples in (None, 1024):
        basis = hbcore.FourierBasis(7, n_samples=samples)
        walls, cpus = [], []
        for _ in range(args.repeats):
            wall, cpu, curve = _run(system, amplitudes, basis)
            walls.append(wall)
            cpus.append(cpu)
        print(f"Nh=7, n_samples={basis.n_samples:5d}: 100-point backbone wall {statistics.median(walls):.3f} s "
              f"({min(walls):.3f}..{max(walls):.3f}), CPU {statistics.median(cpus):.3f} s, "
              f"{int(curve.iterations.sum())} Newton steps, {int(curve.converged.sum())}/100 converged, "
              f"ω {curve.omega[0]:.4f} -> {curve.omega[-1]:.4f}, ξ max {np.nanmax(curve.damping_ratio):.4f}")
    with open("/proc/loadavg") as fh:
        print(f"load after {' '.join(fh.read().split()[:3])}")


if __name__ == "__main__":
    main()
