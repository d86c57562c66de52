"""Study: exact path following of the piecewise-linear Newton homotopy on exact (DLFT) friction.

The exact law is piecewise linear in the HB unknowns (affine for a fixed stick/slip partition of
the K samples).  The Newton homotopy ``R(x) = (1 − s)·R(x₀)``, s: 0 → 1, is then a polygonal
path: on each piece ``dx/ds = −J⁻¹R(x₀)``, and a piece ends where one sample's prediction
``B + εp·v`` (affine along the piece) reaches ``±F``.  This prototype walks that path from the
start the sweep's fine Newton gets (dense: a full Jacobian and LU at every pivot, so it is slow;
a real implementation would update the factorisation by one rank per pivot) and prints, for
every warm point of the stick-slip windows, the Newton steps the sweep needed from the same start
and the pivots (sample flips) of the path, the orientation flips (det J changing sign: a fold of
the homotopy, none measured), the end residual and the distance to Newton's root.

It reads the samples' predictions through a recording subclass of the plugin's element: a study
of the method, not library code (docs/benchmarks.md section 5, *Fewer Newton steps at stick-slip
points*).

    python benchmarks/study_path_following.py --nh 200
    python benchmarks/study_path_following.py --nh 500 --points 4
    python benchmarks/study_path_following.py --nh 1000 --warm 0.1 0.35 0.36   # one warm point
"""

import argparse
import copy
import os
import sys
import time

import numpy as np
import scipy.linalg

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _common as C  # noqa: E402
import hbcore  # noqa: E402
import hbcore.sweep as S  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402
from hbcore_coulomb_pwm.friction import ExactCoulomb  # noqa: E402


class _Recording(ExactCoulomb):
    """The plugin's law, keeping the last samples' prediction ``B + εp·v`` and limit ``F``."""

    def evaluate(self, x, v, grid, balance=None):
        self.last = (balance + self.penalty * v, self.limit(grid))
        return super().evaluate(x, v, grid, balance)


def _recording_system(system):
    els = []
    for e in system.nonlinearities:
        if isinstance(e, ExactCoulomb):
            e = copy.copy(e)
            e.__class__ = _Recording
        els.append(e)
    return system.replace(nonlinearities=tuple(els))


def follow(problem, omega, x0, max_pivots=5000):
    """Walk ``R(x) = (1 − s) R(x₀)`` from s = 0 to 1; returns ``(x, pivots, flips, |R(x)|∞)``."""
    law = next(e for e in problem.elements if isinstance(e, _Recording))
    scale = problem.residual_scale

    def R(x):
        return problem.residual(x, omega) / scale

    r0 = R(x0)
    x, s, orient, flips, sign_prev = x0.copy(), 0.0, 1.0, 0, None
    for pivots in range(max_pivots):
        lu, piv = scipy.linalg.lu_factor(problem.jacobian(x, omega) / scale)
        sign = np.prod(np.sign(np.diag(lu))) * (-1) ** int(np.sum(piv != np.arange(piv.size)))
        if sign_prev is not None and sign != sign_prev:
            orient, flips = -orient, flips + 1  # det J changed sign: the path turns back in s
        sign_prev = sign
        d = -scipy.linalg.lu_solve((lu, piv), r0) * orient
        R(x)
        p0, F = law.last
        p0 = p0.copy()
        R(x + d)
        dp = law.last[0] - p0
        with np.errstate(divide="ignore", invalid="ignore"):
            h = np.concatenate([(F - p0) / dp, (-F - p0) / dp])
        h = h[np.isfinite(h) & (h > 1e-12)]
        h = h.min() if h.size else np.inf
        to_end = (1.0 - s) * orient
        if 0 < to_end <= h:
            x = x + to_end * d
            return x, pivots, flips, float(np.abs(R(x)).max())
        x = x + h * (1 + 1e-9) * d  # just past the kink: the flipped sample in its new state
        s += h * orient
    return x, max_pivots, flips, float(np.abs(R(x)).max())


def main(nh=200, points=11):
    orig_point = S.PointSolver.point
    rows = []

    def point(self, omega, guesses, fallback_omega=None, fallback_x=None):
        res = orig_point(self, omega, guesses, fallback_omega, fallback_x)
        if self.problem.basis.n_harmonics == nh and len(guesses) > 1:
            t0 = time.perf_counter()
            x, piv, flips, rn = follow(self.problem, omega, np.asarray(guesses[0], dtype=float))
            err = float(np.abs(x - res[0].x).max())
            rows.append((res[1], piv))
            print(f"  Ω={omega:.3f}: Newton {res[1]} steps; path {piv} pivots, {flips} orientation flips, "
                  f"|R| {rn:.1e}, |x − Newton's root| {err:.1e} ({time.perf_counter() - t0:.2f} s dense)", flush=True)
        return res

    S.PointSolver.point = point
    try:
        with single_threaded_blas():
            for lab, load, alpha in C.LOADS:
                case = C.Case(lab, load, alpha, 0.4)
                print(case.name)
                system = _recording_system(C.build_system(case, "exact"))
                om = 0.4 + 0.01 * (np.arange(points) - points // 2)
                hbcore.frequency_response(system, om, hbcore.FourierBasis(nh))
    finally:
        S.PointSolver.point = orig_point
    steps, pivots = np.array(rows).T
    print(f"Nh = {nh}: {len(rows)} warm points, Newton steps {steps.sum()} (max {steps.max()}), "
          f"path pivots {pivots.sum()} (max {pivots.max()})")
    return rows


def warm_point(nh, load, omega0, omega1):
    """The path from the converged point at ``omega0`` to ``omega1`` (load ``load``, no predictor)."""
    from hbcore.residual import HBProblem
    from hbcore_coulomb_pwm import model

    system = _recording_system(model.torsional_oscillator(load, zeta=C.ZETA, friction="exact"))
    basis = hbcore.FourierBasis(nh)
    with single_threaded_blas():
        first = hbcore.solve(system, omega0, basis)
        ref = hbcore.solve(system, omega1, basis, x0=first, newton=hbcore.Newton(max_iter=300))
        t0 = time.perf_counter()
        x, piv, flips, rn = follow(HBProblem(system, basis), omega1, first.coefficients.ravel())
    print(f"Nh = {nh}, N = {load}, Ω = {omega0} -> {omega1}: Newton {ref.n_iter} steps; path {piv} pivots, "
          f"{flips} orientation flips, |R| {rn:.1e}, |x − Newton's root| {np.abs(x - ref.coefficients.ravel()).max():.1e} "
          f"({time.perf_counter() - t0:.0f} s dense)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nh", type=int, default=200)
    ap.add_argument("--points", type=int, default=11, help="points per window (ΔΩ = 0.01 around Ω = 0.4)")
    ap.add_argument("--warm", type=float, nargs=3, metavar=("LOAD", "OMEGA0", "OMEGA1"), default=None,
                    help="one warm point instead of the windows: constant load, from OMEGA0 to OMEGA1")
    a = ap.parse_args()
    if a.warm:
        warm_point(a.nh, *a.warm)
    else:
        main(a.nh, a.points)
