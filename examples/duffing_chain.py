"""A chain of Duffing oscillators: frequency response, condensation, time-domain check.

Model :func:`hbcore.models.duffing_chain` (diagram in its docstring): ``n`` unit masses in a
fixed-free chain, unit springs with stiffness-proportional damping, a cubic spring ``k3·x³`` on
the relative coordinate of selected springs, ``F cos Ωτ`` on the first mass.  The script

1. sweeps Ω with :func:`hbcore.frequency_response` (full problem, sparse Jacobian),
2. repeats the points with :func:`hbcore.solve_condensed` (exact condensation onto the cubic
   springs' coordinates) and prints the largest difference,
3. checks one point against :func:`hbcore.simulate` (shooting on the time-domain ODE).

Run: ``python examples/duffing_chain.py [--n-dof 20] [--nh 7]``.
"""

import argparse
import time

import numpy as np

import hbcore


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-dof", type=int, default=20)
    ap.add_argument("--nh", type=int, default=7)
    args = ap.parse_args(argv)
    n = args.n_dof
    system = hbcore.models.duffing_chain(n_dof=n, cubic_springs=[0, n // 2], k3=0.5, force=0.05, damping=0.05)
    basis = hbcore.FourierBasis(args.nh)
    omegas = np.linspace(0.05, 0.4, 36)
    t0 = time.perf_counter()
    fr = hbcore.frequency_response(system, omegas, basis)
    t_full = time.perf_counter() - t0
    t0 = time.perf_counter()
    x0, diff = None, 0.0
    for i, om in enumerate(omegas):
        c = hbcore.solve_condensed(system, om, basis, x0=x0)
        x0 = c.problem.reduce(c.coefficients) if c.problem is not None else None
        diff = max(diff, float(np.max(np.abs(c.coefficients - fr.coefficients[i]))))
    t_cond = time.perf_counter() - t0
    print(f"{system!r}, Nh={args.nh}: {fr.converged.sum()}/{omegas.size} points converged")
    print(f"full sweep {1e3 * t_full / omegas.size:.1f} ms/point, condensed {1e3 * t_cond / omegas.size:.1f} ms/point, "
          f"max |condensed − full| = {diff:.1e}")
    rms_last = fr.rms[:, -1] if np.ndim(fr.rms) == 2 else fr.rms
    k = int(np.argmax(rms_last))
    print(f"peak rms of the last mass {rms_last[k]:.4f} at Ω = {omegas[k]:.3f}")
    om = float(omegas[k])
    sol = hbcore.solve(system.dense(), om, basis)
    sim = hbcore.simulate(system.dense(), om)
    print(f"time-domain check at Ω = {om:.3f}: max |rms_HB − rms_sim| = {np.max(np.abs(basis.rms(sol.coefficients) - sim.rms)):.1e}")


if __name__ == "__main__":
    main()
