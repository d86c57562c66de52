"""The evaluation kernel of small problems (issue 22): ``HBProblem.residual``, ``.jacobian``, ``.domega``.

Per case (Duffing 0.1x³; the friction laws 0.6·tanh(v/1e-2) and 0.6·tanh(v/1e-3) of
bench_peers.py and bench_core.py; a 2-DOF system with a law on each DOF) and Nh: the time of one
residual, of residual + Jacobian + ∂R/∂Ω at one point (what a Newton step of a continuation
asks), the same with Ω changing at every call (a continuation's corrector), and the bare-numpy
floor of one Newton step of that size (rfft + irfft + lu_factor/lu_solve + 2 mat-vecs).  Also
``--general``: the same problems on the general assembly path (the kernel switched off), for the
kernel's gain in one run.  Single-threaded BLAS; best of ``--repeats`` rounds of ``--number``
calls at random points.

    python benchmarks/bench_kernel.py [--nh 10 50 200] [--general] [--number 2000] [--repeats 7]

Timings are CPU-bound but the machine is shared: quote ``/proc/loadavg`` beside them (printed);
``valgrind --tool=callgrind`` instruction counts are the deterministic check.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import timeit

import numpy as np
import scipy.linalg

import hbcore


def cases():
    tanh = lambda eps: hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": eps})  # noqa: E731
    out = [("Duffing 0.1x³", hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}},
                                          nonlinearities=[hbcore.Nonlinearity("0.1*x**3")]))]
    for eps in (1e-2, 1e-3):
        out.append((f"tanh(v/{eps:g})", hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                                                      nonlinearities=[tanh(eps)])))
    M = np.diag([1.0, 2.0])
    K = np.array([[2.0, -1.0], [-1.0, 1.5]])
    out.append(("2-DOF cubic + tanh", hbcore.System(M, 0.02 * K, K, forcing={"cos": {1: [0.3, 0.1]}}, nonlinearities=[
        hbcore.Nonlinearity("0.5*x**3", direction=[0.0, 1.0]),
        hbcore.Nonlinearity("0.2*tanh(v/0.01)", direction=[1.0, 0.0])])))
    return out


def best(fn, number, repeats):
    """µs per call: the best of ``repeats`` rounds of ``number`` calls."""
    return min(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6


def floor(n, K, number, repeats):
    """µs of the bare-numpy Newton step of ``n`` unknowns on ``K`` samples."""
    x = np.random.default_rng(0).standard_normal(K)
    nh = (n - 1) // 2
    X = np.random.default_rng(1).standard_normal(n)
    M = np.random.default_rng(2).random((n, n)) + n * np.eye(n)

    def step():
        np.fft.rfft(x)
        np.fft.irfft(X[:nh + 1], K)
        scipy.linalg.lu_solve(scipy.linalg.lu_factor(M), X)
        M @ X
        M @ X

    return best(step, number, repeats)


def measure(system, nh, number, repeats, general=False):
    p = hbcore.HBProblem(system, hbcore.FourierBasis(nh))
    if general:
        p._fast = None
    rng = np.random.default_rng(0)
    points = [0.1 * rng.standard_normal(p.n_unknowns) for _ in range(256)]
    state = {"i": 0}

    def point():
        state["i"] += 1
        return points[state["i"] % 256]

    def residual():
        p.residual(point(), 1.1)

    def full():
        a = point()
        p.residual(a, 1.1)
        p.jacobian(a, 1.1)
        p.domega(a, 1.1)

    def moving():
        a = point()
        om = 1.1 + 1e-7 * state["i"]
        p.residual(a, om)
        p.jacobian(a, om)
        p.domega(a, om)

    return (p, best(residual, number, repeats), best(full, number, repeats), best(moving, number, repeats))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nh", type=int, nargs="+", default=[10, 50, 200])
    ap.add_argument("--general", action="store_true", help="also time the general assembly path")
    ap.add_argument("--number", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    with open("/proc/loadavg") as f:
        print("load before:", f.read().strip())
    print("| case | Nh | n | K | path | residual µs | R+J+∂R/∂Ω µs | same, Ω moving µs | floor step µs |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, system in cases():
        for nh in args.nh:
            number = max(50, args.number * 10 // max(nh, 10))
            paths = (False, True) if args.general else (False,)
            for general in paths:
                p, r, f, m = measure(system, nh, number, args.repeats, general)
                name = "general" if general or p._fast is None else "kernel"
                fl = floor(p.n_unknowns, p.basis.n_samples, number, args.repeats)
                print(f"| {label} | {nh} | {p.n_unknowns} | {p.basis.n_samples} | {name} | {r:.1f} | {f:.1f} | "
                      f"{m:.1f} | {fl:.1f} |")
    with open("/proc/loadavg") as f:
        print("load after:", f.read().strip())


if __name__ == "__main__":
    main()
