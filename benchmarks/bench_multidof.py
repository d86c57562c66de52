"""Time per frequency point vs number of DOFs: dense, sparse and condensed harmonic balance.

System: :func:`hbcore.models.duffing_chain` (fixed-free chain, CSR matrices) with ``n_nl`` cubic
springs at the free end, forced at DOF 0, ``Nh = 50`` harmonics (101 coefficients per DOF).
Per point: ``hbcore.solve`` (Newton from the linear response) on

* ``dense``     — the full HB problem with dense Jacobians (only where it fits: ``n_dof <= 10``);
* ``sparse``    — the full problem, CSR Jacobian, SuperLU (``HBProblem(sparse=True)``);
* ``condensed`` — :func:`hbcore.solve_condensed`: per-harmonic sparse LU of ``Z_k`` (cost linear
  in ``n_dof`` for a chain), Newton on ``n_nl·101`` unknowns, recovery of all DOFs.

Each cell is the median of ``--repeat`` runs over ``--points`` frequencies (ms per point); the
condensed and full solutions are checked to agree (max coefficient difference in the last
column).  Run: ``python benchmarks/bench_multidof.py [--repeat 5] [--nh 50]``.
"""

import argparse
import time

import numpy as np

import hbcore
from hbcore import models
from hbcore._threads import single_threaded_blas


def _time(fn, repeat):
    out = []
    res = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out)), res


def run(n_dofs=(2, 10, 50, 200), n_nls=(1, 3), nh=50, repeat=5, omegas=(0.45, 0.9, 1.35)):
    basis = hbcore.FourierBasis(nh)
    rows = []
    for n_nl in n_nls:
        for n in n_dofs:
            if n_nl > n:
                continue
            springs = list(range(n - n_nl, n))
            s = models.duffing_chain(n_dof=n, cubic_springs=springs, k3=0.3, force=0.05, damping=0.05)
            row = {"n_dof": n, "n_nl": n_nl, "unknowns": n * basis.n_coef}

            def per_point(solver):
                sols = [solver(om) for om in omegas]
                assert all(x.success for x in sols), [x.message for x in sols]
                return sols

            if n <= 10:
                sd = s.dense()
                t, _ = _time(lambda: per_point(lambda om: hbcore.solve(sd, om, basis)), repeat)
                row["dense"] = 1e3 * t / len(omegas)
            t, full = _time(lambda: per_point(lambda om: _solve_sparse(s, om, basis)), repeat)
            row["sparse"] = 1e3 * t / len(omegas)
            t, cond = _time(lambda: per_point(lambda om: hbcore.solve_condensed(s, om, basis)), repeat)
            row["condensed"] = 1e3 * t / len(omegas)
            row["max|Δa|"] = max(float(np.max(np.abs(f.coefficients - c.coefficients))) for f, c in zip(full, cond))
            rows.append(row)
    return rows


def _solve_sparse(system, omega, basis):
    p = hbcore.HBProblem(system, basis, sparse=True)
    scale = p.residual_scale
    res = hbcore.newton(lambda a: p.residual(a, omega) / scale, p.linear_solution(omega),
                        jac=lambda a: p.jacobian(a, omega) / scale)

    class _S:  # the two fields the table needs
        success = res.success
        message = res.message
        coefficients = p.unpack(res.x)

    return _S


def table(rows):
    head = f"{'n_dof':>6} {'n_nl':>5} {'unknowns':>9} {'dense ms':>10} {'sparse ms':>10} {'condensed ms':>13} {'max|Δa|':>9}"
    lines = [head, "-" * len(head)]
    for r in rows:
        dense = f"{r['dense']:10.1f}" if "dense" in r else f"{'—':>10}"
        lines.append(f"{r['n_dof']:6d} {r['n_nl']:5d} {r['unknowns']:9d} {dense} {r['sparse']:10.1f} "
                     f"{r['condensed']:13.1f} {r['max|Δa|']:9.1e}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--nh", type=int, default=50)
    ap.add_argument("--dofs", type=str, default="2,10,50,200")
    args = ap.parse_args(argv)
    with single_threaded_blas():
        rows = run(n_dofs=tuple(int(x) for x in args.dofs.split(",")), nh=args.nh, repeat=args.repeat)
    print(f"Duffing chain, Nh={args.nh} ({2 * args.nh + 1} coefficients/DOF), ms per frequency point "
          f"(median of {args.repeat}), single-threaded BLAS")
    print(table(rows))


if __name__ == "__main__":
    main()
