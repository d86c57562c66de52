"""Quasi-periodic benchmark: one torus point with 10 × 10 harmonics (441 coefficients).

Case: Duffing x'' + 0.2x' + x + 0.1x³ = 0.3 cos ω1τ + 0.3 cos ω2τ, ω = (1, √2), on
``TorusBasis(10)`` (64 × 64 AFT samples).  Figures (medians over ``--repeats`` runs, min..max):

* ``cold``: ``solve_quasiperiodic`` without a start: the half box (5 × 5) from the linear
  response, then the full box from it (Newton steps of both counted);
* ``warm``: ms per point of a 21-point ``quasiperiodic_response`` sweep in ω1 (the way torus
  points are computed in practice: warm start, secant predictor);
* baseline in the same process: a 1-D ``hbcore.solve`` with the same number of unknowns
  (``FourierBasis(220)``, 441 coefficients) of the single-tone Duffing, so the ratio isolates
  the cost of the 2-D AFT and the denser torus Jacobian.

Target of issue 13: a torus point with 10 × 10 harmonics in <= 50 ms.

    python benchmarks/bench_torus.py [--repeats 7]
"""

import argparse
import platform
import statistics
import time

import numpy as np

import hbcore


def duffing(two_tone=True):
    forcing = {"cos": {(1, 0): 0.3, (0, 1): 0.3}} if two_tone else {"cos": {1: 0.3}}
    return hbcore.System(mass=1.0, damping=0.2, stiffness=1.0, forcing=forcing,
                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])


def _median(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts), max(ts), out


def main(repeats=7):
    basis = hbcore.TorusBasis(10)
    w = (1.0, np.sqrt(2.0))
    sys2 = duffing()
    hbcore.solve_quasiperiodic(sys2, w, basis)  # warm the caches (compiled law, FFT plans)
    cold = _median(lambda: hbcore.solve_quasiperiodic(sys2, w, basis), repeats)
    omegas = np.linspace(0.9, 1.1, 21)
    sweep = _median(lambda: hbcore.quasiperiodic_response(sys2, omegas, w[1], basis), max(3, repeats // 2))
    fr = sweep[3]
    warm_ms = [1e3 * t / omegas.size for t in sweep[:3]]
    b1 = hbcore.FourierBasis(220)
    sys1 = duffing(False)
    hbcore.solve(sys1, 1.0, b1)
    base = _median(lambda: hbcore.solve(sys1, 1.0, b1), repeats)
    print(f"# bench_torus  python {platform.python_version()}  numpy {np.__version__}  repeats={repeats}")
    print(f"torus 10x10: n_coef={basis.n_coef}, samples={basis.n_samples}")
    print(f"cold point : {1e3 * cold[0]:7.1f} ms  ({1e3 * cold[1]:.1f}..{1e3 * cold[2]:.1f})  "
          f"{cold[3].n_iter} Newton steps, |R| = {cold[3].residual_norms[-1]:.1e}")
    print(f"warm point : {warm_ms[0]:7.1f} ms  ({warm_ms[1]:.1f}..{warm_ms[2]:.1f})  "
          f"median {np.median(fr.iterations):.0f} Newton steps/point, all converged: {fr.success}")
    print(f"1-D Nh=220 : {1e3 * base[0]:7.1f} ms  ({1e3 * base[1]:.1f}..{1e3 * base[2]:.1f})  "
          f"{base[3].n_iter} Newton steps (same unknown count)")
    print(f"ratio cold torus / 1-D: {cold[0] / base[0]:.2f}")
    print(f"target <= 50 ms: cold {'met' if cold[0] <= 0.05 else 'NOT met'}, "
          f"warm {'met' if warm_ms[0] <= 50 else 'NOT met'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    main(parser.parse_args().repeats)
