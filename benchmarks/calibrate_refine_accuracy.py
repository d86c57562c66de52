"""Check ``hbcore.estimate_error`` against exact orbits (``hbcore.refine``) on a case set it was not tuned on.

The estimate was calibrated on constant loads 0.1/0.3/0.6 and the PWM series α = 0.8 at 0.6,
ζ = 0.07, Ω = 0.3…1.8 (``docs/accuracy.md``).  Here the truth is the exact periodic orbit of
every case (event-driven shooting seeded by the HB solution, itself checked against the plugin's
oracle to 1e-6 in ``tests/test_refine.py``), over a different and wider set:

* loads: constant 0.2, 0.45, 0.8, 0.95; exact pulses α = 0.3, 0.5 at 0.4 and 0.8; the issue's
  time-varying d-vector ``[0.6 0.2 0.1 0.3 −0.4]``;
* ζ = 0.03 and 0.15; Ω = 0.25, 0.55, 0.85, 1.15, 1.6, 1.95; Nh = 10, 20, 40.

Printed: the distribution of ratio = estimate / true error (min, 5 %, median, max) per Nh and
overall, the worst cases, and the safety factor that would put the minimum at 2/3.

    python benchmarks/calibrate_refine_accuracy.py [--quick]
"""

import argparse
import sys
import time

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402
from hbcore import accuracy  # noqa: E402

import _common as C  # noqa: E402


def case_set(quick=False):
    from hbcore_coulomb_pwm import loads, reference as R

    L = [("N=0.2", 0.2), ("N=0.45", 0.45), ("N=0.8", 0.8), ("N=0.95", 0.95),
         ("pulse 0.4 a=0.3", R.pwm_load(0.4, 0.3)), ("pulse 0.8 a=0.3", R.pwm_load(0.8, 0.3)),
         ("pulse 0.4 a=0.5", R.pwm_load(0.4, 0.5)), ("pulse 0.8 a=0.5", R.pwm_load(0.8, 0.5)),
         ("d-vector", loads.FourierLoad([0.6, 0.2, 0.1, 0.3, -0.4]))]
    zetas = (0.03, 0.15)
    omegas = (0.55, 1.6) if quick else (0.25, 0.55, 0.85, 1.15, 1.6, 1.95)
    return [(lab, load, z, om) for lab, load in (L[::3] if quick else L) for z in zetas for om in omegas]


def study(quick=False, nhs=(10, 20, 40), log=print):
    from hbcore_coulomb_pwm.model import torsional_oscillator

    rows = []
    for lab, load, zeta, om in case_set(quick):
        system = torsional_oscillator(load, zeta=zeta)
        exact = None
        for nh in nhs:
            sol = hbcore.solve(system, om, hbcore.FourierBasis(nh), x0=np.zeros(2 * nh + 1))
            if not sol.success:
                log(f"  {lab:<16} ζ={zeta} Ω={om} Nh={nh}: HB failed ({sol.status})")
                continue
            if exact is None or exact.status != "CONVERGED":
                exact = hbcore.refine(sol)
                if not exact.success:
                    log(f"  {lab:<16} ζ={zeta} Ω={om}: refine {exact.status}")
                    break
            true = abs(sol.rms - exact.orbit.rms[0])
            est = accuracy.estimate_error(sol)
            if not est.success or true == 0:
                continue
            rows.append(dict(case=lab, zeta=zeta, omega=om, nh=nh, true=true, est=float(est.value),
                             ratio=float(est.value) / true, rel_true=true / exact.orbit.rms[0],
                             stick=float(exact.stick_fraction[0])))
    return rows


def summary(rows, log=print):
    r = np.array([x["ratio"] for x in rows])
    log(f"all: {r.size} points, ratio estimate/true: min {r.min():.3f}, 5% {np.percentile(r, 5):.3f}, "
        f"median {np.median(r):.2f}, max {r.max():.3g}; below 2/3: {int(np.sum(r < 2 / 3))}")
    for nh in sorted({x["nh"] for x in rows}):
        rr = np.array([x["ratio"] for x in rows if x["nh"] == nh])
        log(f"  Nh={nh:<3}: min {rr.min():.3f}, 5% {np.percentile(rr, 5):.3f}, median {np.median(rr):.2f}, "
            f"max {rr.max():.3g} ({rr.size} points)")
    worst = sorted(rows, key=lambda x: x["ratio"])[:6]
    for x in worst:
        log(f"  worst: {x['case']:<16} ζ={x['zeta']} Ω={x['omega']} Nh={x['nh']}: ratio {x['ratio']:.3f} "
            f"(true rel. error {x['rel_true']:.2e}, stick fraction {x['stick']:.2f})")
    s_needed = accuracy.SAFETY * (2 / 3) / r.min()
    log(f"safety factor for min ratio 2/3: {s_needed:.2f} (current SAFETY = {accuracy.SAFETY})")
    return r


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    print(C.machine_line())
    t0 = time.perf_counter()
    rows = study(a.quick)
    summary(rows)
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
