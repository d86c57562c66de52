"""The 2-DOF Jenkins sweep of issue 14: 134 points over Ω = 24-28, Nh = 7, 1024 samples.

    python benchmarks/bench_contact.py [--repeats 5]

Prints the median (min..max) wall time of the whole sweep and its Newton steps, for the exact
Jenkins element (consistent tangent) and, in the same process as the baseline, the memoryless
law with the same backbone, ``5·tanh(40x)``; the ratio is the cost of the memory.  Target of
the issue: the Jenkins sweep in <= 0.5 s.

Wall against CPU time: the sweep runs serially in this process (no pool) with BLAS limited to
one thread (``hbcore._threads``), so on a quiet machine wall = CPU; the column ``CPU / wall`` is
the share of a core the process got.  Measured: load 0.7 -> wall 0.195 s = CPU 0.195 s (share
1.00); load 5 -> wall 0.47 s, CPU 0.24 s (share 0.50); load 8 (last session) -> 0.73 / 0.21 s.
The excess wall time is the wait for a core on the shared 2-core machine, not threads (their CPU
would count in the process time and make CPU > wall), I/O or a pool.  The per-sample-diagonal variant (what a custom
element without the consistent tangent gives) is run once with ``--diagonal`` (slow: it does
not converge, every point runs to the iteration cap and the sweep's retries).
"""

import argparse
import os
import sys
import threading
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _common as C  # noqa: E402


def _sweep(system):
    import hbcore

    om = np.linspace(24.0, 28.0, 134)
    return hbcore.frequency_response(system, om, hbcore.FourierBasis(7, n_samples=1024))


def main(argv=None):
    import hbcore
    from hbcore_contact import models
    from hbcore_contact.jenkins import Jenkins

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--diagonal", action="store_true")
    args = ap.parse_args(argv)
    cases = {
        "jenkins (consistent tangent)": models.two_dof_jenkins(),
        "tanh backbone (memoryless)": models.two_dof_jenkins(
            element=hbcore.Nonlinearity("5*tanh(40*x)", direction=[1.0, 0.0])),
    }
    if args.diagonal:
        class Diagonal(Jenkins):
            def evaluate(self, x, v, grid, balance=None):
                f = super().evaluate(x, v, grid)
                return hbcore.ElementForces(force=f.force, d_x=f.d_x)

        cases["jenkins (per-sample diagonal only)"] = models.two_dof_jenkins(
            element=Diagonal(200.0, 5.0, direction=[1.0, 0.0]))
    print(C.machine_line())
    rows = []
    medians = {}
    for name, system in cases.items():
        reps = 1 if "diagonal" in name else args.repeats
        cpu = []
        times = []
        for _ in range(reps):  # wall and CPU time: on a loaded machine the wall time waits for cores
            c0, t0 = time.process_time(), time.perf_counter()
            fr = _sweep(system)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        med, lo, hi = C.spread(times)
        medians[name] = med
        steps = np.array([fr.solution(i).n_iter for i in range(len(fr.omega))])
        share = float(np.median(np.array(cpu) / np.array(times)))
        rows.append([name, C.fmt_ms(med, lo, hi), C.fmt_ms(*C.spread(cpu)), f"{share:.2f}", int(fr.converged.sum()),
                     f"{steps.mean():.2f}", int(steps.max())])
    print(C.markdown_table(["element", "sweep wall time, s: median (min..max)", "CPU time, s", "CPU / wall",
                            "converged of 134", "Newton steps mean", "max"], rows))
    print(f"threads alive: {threading.active_count()}; load average after: {os.getloadavg()[0]:.2f}")
    a, b = list(medians)[:2]
    print(f"ratio {a} / {b}: {medians[a] / medians[b]:.2f}")
    return medians


if __name__ == "__main__":
    main()
