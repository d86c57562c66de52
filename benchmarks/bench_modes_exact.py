"""Cost of ``hbcore.refine`` of a nonlinear-mode point (exact EPMC) beside ``refine`` of a forced point.

Cases, each a mode point and a forced point of the same system refined from the same harmonic
count:

* the reference plugin's torsional oscillator under a constant load 0.3 (ζ = 0.07, exact DLFT law,
  Nh = 25; closed-form segments): modes at a = 0.6, 1.2, 3, 8; forced points (Tp = 1) at
  Ω = 0.5, 1.0, 1.5;
* the contact plugin's 2-DOF Jenkins chain (Nh = 7, 512 samples; the slider's hybrid law,
  ``solve_ivp`` with the variational equations): modes at a = 0.3, 1, 3; forced points (issue
  14's forcing 10) at Ω = 24.5, 25, 26.

Per point the HB solve is done once (not timed), then ``refine`` is timed (median of
``--repeats``, wall and CPU time); reported: the median per case and kind, Newton steps, and the error of the refined mode against the closed
form (torsional oscillator).  The mode refinement integrates per Newton step one period with the
variational equations and one without (the forward difference in c = 2ξω), plus one period to
place the phase section; the forced one a period per step.

    python benchmarks/bench_modes_exact.py [--repeats 3] [--quick]
"""

import argparse
import sys
import time

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402

import _common as C  # noqa: E402


def _timed(fun, repeats):
    """``(result, (wall ms, CPU ms))``: medians over ``repeats`` (CPU time: the process's own, the
    figure that does not depend on the machine's load)."""
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fun()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return out, (1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu)))


def torsional(repeats, quick):
    from hbcore_coulomb_pwm.mode_scene import coulomb_mode
    from hbcore_coulomb_pwm.model import torsional_oscillator

    forced = torsional_oscillator(0.3, zeta=C.ZETA)
    amps = [0.6, 3.0] if quick else [0.6, 1.2, 3.0, 8.0]
    curve = hbcore.nonlinear_mode(forced.replace(forcing=None), amps, hbcore.FourierBasis(25))
    rows = []
    for i, a in enumerate(amps):
        r, ms = _timed(lambda i=i: hbcore.refine(curve.solution(i)), repeats)
        w, xi, _ = coulomb_mode(a, 0.3, C.ZETA)
        rows.append(("mode", f"a={a:g}", ms, r.n_iter, r.status, max(abs(r.omega - w) / w, abs(r.damping_ratio - xi) / xi)))
    for om in ([1.0] if quick else [0.5, 1.0, 1.5]):
        sol = hbcore.solve(forced, om, hbcore.FourierBasis(25))
        r, ms = _timed(lambda: hbcore.refine(sol), repeats)
        rows.append(("forced", f"Ω={om:g}", ms, r.n_iter, r.status, float("nan")))
    return rows


def jenkins(repeats, quick):
    from hbcore_contact import models

    basis = hbcore.FourierBasis(7, n_samples=512)
    amps = [1.0] if quick else [0.3, 1.0, 3.0]
    curve = hbcore.nonlinear_mode(models.two_dof_jenkins(forcing=None), amps, basis)
    rows = []
    for i, a in enumerate(amps):
        r, ms = _timed(lambda i=i: hbcore.refine(curve.solution(i)), repeats)
        rows.append(("mode", f"a={a:g}", ms, r.n_iter, r.status, float("nan")))
    for om in ([25.0] if quick else [24.5, 25.0, 26.0]):
        sol = hbcore.solve(models.two_dof_jenkins(), om, basis)
        r, ms = _timed(lambda: hbcore.refine(sol), repeats)
        rows.append(("forced", f"Ω={om:g}", ms, r.n_iter, r.status, float("nan")))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    print(C.machine_line())
    for name, fn in (("torsional oscillator, load 0.3", torsional), ("2-DOF Jenkins chain", jenkins)):
        rows = fn(args.repeats, args.quick)
        print(name)
        for kind, lab, (ms, cpu), it, st, err in rows:
            e = "" if err != err else f"  vs closed form {err:.1e}"
            print(f"  {kind:<6} {lab:<8} refine {ms:8.1f} ms wall {cpu:7.1f} ms CPU  {it} Newton steps  {st}{e}")
        for kind in ("mode", "forced"):
            sel = [r[2] for r in rows if r[0] == kind]
            print(f"  median {kind}: {np.median([t[0] for t in sel]):.1f} ms wall, {np.median([t[1] for t in sel]):.1f} ms CPU")


if __name__ == "__main__":
    main()
