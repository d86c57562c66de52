"""Cost of ``hbcore.refine`` per point from an Nh = 25 harmonic-balance start (issue 10 target: <= 30 ms).

Cases (θ'' + 2ζθ' + θ + T_f = sin Ωτ, ζ = 0.07, exact friction): constant loads 0.1, 0.3, 0.6,
the exact pulse α = 0.8 at 0.6, and the issue's time-varying d-vector load
d = [0.6 0.2 0.1 0.3 −0.4], at Ω = 0.2, 0.5, 1.0, 1.5, 2.0.  Per point: the HB solve is done once
(not timed), then ``refine`` is timed (median of ``--repeats`` runs); reported are the median and
the spread over the points, and the largest |θ_rms − θ_rms,oracle| / θ_rms,oracle.

    python benchmarks/bench_refine.py [--repeats 3] [--quick]
"""

import argparse
import sys
import time

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402

import _common as C  # noqa: E402


def cases(quick=False):
    from hbcore_coulomb_pwm import loads, reference as R

    L = [("N=0.1", 0.1), ("N=0.3", 0.3), ("N=0.6", 0.6), ("pulse a=0.8", R.pwm_load(0.6, 0.8)),
         ("d-vector", loads.FourierLoad([0.6, 0.2, 0.1, 0.3, -0.4]))]
    omegas = (0.5, 1.5) if quick else (0.2, 0.5, 1.0, 1.5, 2.0)
    return [(lab, load, om) for lab, load in L for om in omegas]


def main(argv=None):
    from hbcore_coulomb_pwm import reference as R
    from hbcore_coulomb_pwm.model import torsional_oscillator

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    print(C.machine_line())
    rows = []
    for lab, load, om in cases(args.quick):
        sol = hbcore.solve(torsional_oscillator(load, zeta=C.ZETA), om, hbcore.FourierBasis(25))
        ref = R.solve_periodic(om, load, zeta=C.ZETA)
        if not sol.success:
            print(f"  {lab:<12} Ω={om:<4g} HB did not converge ({sol.status}); skipped")
            continue
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            r = hbcore.refine(sol)
            times.append(time.perf_counter() - t0)
        err = abs(r.orbit.rms[0] / ref.theta_rms - 1)
        hb_err = abs(sol.rms / ref.theta_rms - 1)
        rows.append((lab, om, 1e3 * float(np.median(times)), err, hb_err, r.n_iter, len(r.events), r.status))
        print(f"  {lab:<12} Ω={om:<4g} refine {rows[-1][2]:8.1f} ms  {r.n_iter} Newton steps  {len(r.events)} events"
              f"  err {err:.1e} (HB Nh=25: {hb_err:.1e})  {r.status}")
    ms = np.array([r[2] for r in rows])
    print(f"\nrefine from Nh = 25: median {np.median(ms):.1f} ms per point (min {ms.min():.1f}, max {ms.max():.1f}) "
          f"over {len(rows)} points; max rel. error vs oracle {max(r[3] for r in rows):.1e}")
    print(C.machine_line())


if __name__ == "__main__":
    main()
