r"""Meissner's equation y'' + ω²(τ) y = 0, ω = ω1 on [0, π), ω2 on [π, 2π): exact trace vs Hill.

    tr(Φ)/2 = cos πω1 cos πω2 − (ω1² + ω2²)/(2ω1ω2) sin πω1 sin πω2

The rectangular modulation is a sampled callable ``q(φ)`` (discontinuous): the monodromy
(Magnus steps that end at the jumps) is exact to round-off; Hill converges only algebraically
because the Fourier coefficients of a jump decay like 1/n.  :func:`main` returns the errors and
the fitted convergence order.

Run ``python examples/meissner.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore


def exact_half_trace(w1, w2):
    return (np.cos(np.pi * w1) * np.cos(np.pi * w2)
            - (w1**2 + w2**2) / (2 * w1 * w2) * np.sin(np.pi * w1) * np.sin(np.pi * w2))


def problem(w1, w2, nh):
    def q(phi):
        out = np.where(phi < np.pi, w1**2, w2**2)
        return np.where(np.isclose(phi, 0.0) | np.isclose(phi, np.pi), 0.5 * (w1**2 + w2**2), out)

    s = hbcore.System(mass=1.0, damping=0.0, stiffness=0.0, forcing=None,
                      nonlinearities=[hbcore.Nonlinearity("x", q=q)])
    return hbcore.HBProblem(s, hbcore.FourierBasis(nh, n_samples=16 * (2 * nh + 1)))


def half_trace(w1, w2, nh, method):
    p = problem(w1, w2, nh)
    return float(np.sum(hbcore.floquet(p, np.zeros(p.n_unknowns), 1.0, method=method).multipliers).real / 2)


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    w1, w2 = 0.7, 1.3
    ref = exact_half_trace(w1, w2)
    hs = np.array([8, 16, 32] if fast else [8, 16, 32, 64, 128])
    err = np.array([abs(half_trace(w1, w2, h, "hill") - ref) for h in hs])
    order = float(-np.polyfit(np.log(hs), np.log(err), 1)[0])
    mono_err = abs(half_trace(w1, w2, 4, "monodromy") - ref)
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.loglog(hs, err, "o-", label=f"Hill, order ≈ {order:.2f}")
    ax.axhline(max(mono_err, 1e-16), color="k", ls=":", label="monodromy")
    ax.set_xlabel("harmonics Nh")
    ax.set_ylabel("|tr Φ/2 − exact|")
    ax.legend()
    path = os.path.join(out_dir, "meissner.png")
    hbcore.write_figure(path, fig, dpi=100)
    plt.close(fig)
    return {"hill_errors": dict(zip(hs.tolist(), err.tolist())), "order": order, "monodromy_error": mono_err,
            "png": path}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
