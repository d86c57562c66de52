"""What following folds costs an adaptive sweep: ``adaptive_response(folds='follow')`` (the
default since issue 12: its lowest level is the fold-following ``frequency_response``) against
``folds='ignore'`` (the plain ladder it was), in the same process.

Cases: the exact friction law of the reference plugin (θ'' + 0.14θ' + θ + N·sgn(θ') = sin Ωτ,
constant loads 0.6 and 0.1 and PWM α = 0.8 at 0.6; Ω = 0.3 … 1.8, 16 points, rtol = 1e-2,
Nh ≤ 64): no folds, so the two must give the same levels, statuses and rms, at the same cost;
and issue 12's Duffing (x'' + 0.02x' + x + 0.1x³ = 0.2 cos Ωt, Ω 0.5 … 2.5 up, 81 points,
rtol = 1e-8, Nh 3 … 48), where the plain ladder loses every point past the upper fold.

Prints the median of ``--repeat`` runs per setting, the ratio follow/ignore, and the load.
Run under ``flock /work/bench.lock`` on a shared machine:

    python benchmarks/bench_adaptive_folds.py [--repeat 3]

Last run (2026-12-17, ``--repeat 7``, load 4.5, 2 shared cores): friction follow/ignore 1.02x,
1.11x, 1.01x (identical levels and rms, 16/16 answers each); Duffing 0.47x (1.24 s vs 2.64 s:
the plain ladder spends its time failing), 81/81 answers with folds followed, 53/81 without.
"""

import argparse
import logging
import os
import time

import numpy as np

import hbcore


def _median_time(run, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def _friction_cases():
    from hbcore_coulomb_pwm import loads, model

    for load, alpha in ((0.6, 1.0), (0.1, 1.0), (0.6, 0.8)):
        law = load if alpha >= 1 else loads.FourierLoad.pwm(load, alpha, 0.0, 50)
        yield f"friction N={load} α={alpha}", model.torsional_oscillator(law, zeta=0.07, friction="exact"), \
            np.linspace(0.3, 1.8, 16), dict(rtol=1e-2, n_max=64)


def _duffing_case():
    system = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                           nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    return "Duffing (issue 12)", system, np.linspace(0.5, 2.5, 81), dict(rtol=1e-8, n_min=3, n_max=48)


def main(repeat=3):
    logging.getLogger("hbcore").setLevel(logging.ERROR)  # the plain ladder's failures are expected
    print(f"load average {os.getloadavg()}")
    print(f"{'case':<26} {'ignore s':>9} {'follow s':>9} {'ratio':>6}  answers ignore/follow  same levels+rms")
    for name, system, omegas, kw in list(_friction_cases()) + [_duffing_case()]:
        t_ig, a = _median_time(lambda: hbcore.adaptive_response(system, omegas, folds="ignore", **kw), repeat)
        t_fo, b = _median_time(lambda: hbcore.adaptive_response(system, omegas, folds="follow", **kw), repeat)
        ok_a = sum(s.ok for s in a.point_status)
        ok_b = sum(s.ok for s in b.point_status)
        same = np.array_equal(a.n_harmonics, b.n_harmonics) and np.array_equal(a.rms, b.rms, equal_nan=True)
        print(f"{name:<26} {t_ig:9.3f} {t_fo:9.3f} {t_fo / t_ig:6.2f}  {ok_a:>5}/{ok_b:<5} of {omegas.size:<3}      {same}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    main(parser.parse_args().repeat)
