"""2-DOF torsional driveline with a dry-friction clutch under a harmonically varying normal load.

Model :func:`hbcore.models.driveline_2dof` (diagram and equations in its docstring)::

    J1 θ1'' + c1 θ1' + k1 θ1 + T_f = T_p sin Ωτ,     J2 θ2'' + c2 θ2' + k2 θ2 − T_f = 0,
    T_f ∈ μN(τ) Sgn(θ1' − θ2'),   μN(τ) = F0 (1 + β cos Ωτ)

with J1 = 1, J2 = 0.5, k1 = 1, k2 = 2, c1 = c2 = 0.05, T_p = 1, F0 = 0.3, β = 0.5.
The clutch is the reference plugin's exact (DLFT) Coulomb element acting along w = [1, −1].
Harmonic balance (Nh harmonics) is compared at a few frequencies with the exact event-driven
stick-slip reference (``hbcore_coulomb_pwm.reference_ndof``); both the condensed and the full
HB problem are solved.  Run: ``python examples/driveline_2dof.py [--nh 40]``.
"""

import argparse
import os
import sys
import time

import numpy as np

import hbcore

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "plugins", "coulomb_pwm"))  # uninstalled plugin

from hbcore_coulomb_pwm import loads  # noqa: E402
from hbcore_coulomb_pwm.friction import ExactCoulomb  # noqa: E402
from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof  # noqa: E402

PARAMS = {"F0": 0.3, "beta": 0.5}
PENALTY = 10.0  # DLFT penalty ~ the dynamic stiffness scale of the coupled system


def clutch(limit, direction, kappa):
    return ExactCoulomb(loads.FourierLoad(limit, kappa), r_mu=1.0, penalty=PENALTY, direction=direction)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nh", type=int, default=40)
    ap.add_argument("--omegas", type=str, default="0.3,0.5,0.7,1.0,1.2,1.6")
    args = ap.parse_args(argv)
    system = hbcore.models.driveline_2dof(friction=clutch, **PARAMS)
    F0, beta = PARAMS["F0"], PARAMS["beta"]
    basis = hbcore.FourierBasis(args.nh, n_samples=8 * 2 ** int(np.ceil(np.log2(args.nh))))
    print(f"2-DOF driveline, exact Coulomb clutch, μN = {F0}(1 + {beta} cos Ωτ), Nh = {args.nh}")
    print(f"{'Ω':>5} {'stick ref':>9} {'stick HB':>8} {'rms θ1 HB':>10} {'rms θ1 ref':>10} "
          f"{'rms θ2 HB':>10} {'rms θ2 ref':>10} {'max rel err':>11} {'|cond−full|':>11} {'t_HB ms':>8} {'t_ref s':>7}")
    for om in (float(x) for x in args.omegas.split(",")):
        t0 = time.perf_counter()
        sol = hbcore.solve(system, om, basis)
        t_hb = time.perf_counter() - t0
        cond = hbcore.solve_condensed(system, om, basis)
        t0 = time.perf_counter()
        ref = solve_periodic_ndof(system, om, [1.0, -1.0], lambda t, om=om: F0 * (1 + beta * np.cos(om * t)),
                                  n_harmonics=2 * args.nh)
        t_ref = time.perf_counter() - t0
        rms = basis.rms(sol.coefficients)
        stick_hb = float(np.mean(sol.problem.element_samples(sol.coefficients.ravel(), om)[0][2].d_balance))
        err = float(np.max(np.abs(rms - ref.rms) / ref.rms))
        dc = float(np.max(np.abs(sol.coefficients - cond.coefficients)))
        flag = "" if sol.success and ref.success else "  (not converged)"
        print(f"{om:5.2f} {ref.stick_fraction:9.3f} {stick_hb:8.3f} {rms[0]:10.5f} {ref.rms[0]:10.5f} "
              f"{rms[1]:10.5f} {ref.rms[1]:10.5f} {err:11.2e} {dc:11.1e} {1e3 * t_hb:8.1f} {t_ref:7.2f}{flag}")


if __name__ == "__main__":
    main()
