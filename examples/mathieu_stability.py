r"""Ince-Strutt chart of the Mathieu equation from Hill multipliers, checked against A&S ch. 20.

    y'' + c y' + (a − 2q cos 2t) y = 0,   declared at Ω = 2 so that φ = Ωτ = 2t.

The transition curves are where tr(Φ)/2 = (μ1 + μ2)/2 = ±1 (ν = 1, period π: −1 for the
tongues of odd n, whose solutions have period 2π; with ν = 2 every curve has multiplier +1).
They are compared with ``scipy.special.mathieu_a``/``mathieu_b``.

Run ``python examples/mathieu_stability.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

import hbcore

LAW = hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": 1.0})


def multipliers(a, q, c=0.0, nu=1, nh=12, method="hill"):
    s = hbcore.System(mass=1.0, damping=c, stiffness=a, forcing=None, nonlinearities=[LAW.with_params(q=q)])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(nh, nu))
    return hbcore.floquet(p, np.zeros(p.n_unknowns), 2.0, method=method).multipliers


def transition(q, n, kind):
    an, bn = mathieu_a(n, q), mathieu_b(n, q)
    mid, half = 0.5 * (an + bn), 0.5 * (an - bn) + 0.1  # bracket only: the root comes from Hill
    g = lambda a: float(np.sum(multipliers(a, q)).real / 2) - (-1.0) ** n
    return brentq(g, *((mid, mid + half) if kind == "a" else (mid - half, mid)), xtol=1e-13)


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    qs = np.linspace(0.05, 3.0, 8 if fast else 30)
    errors = []
    fig, ax = plt.subplots(figsize=(6, 5))
    for n in (1, 2, 3):
        for kind, ref in (("a", mathieu_a), ("b", mathieu_b)):
            curve = np.array([transition(q, n, kind) for q in qs])
            errors.append(np.max(np.abs(curve - ref(n, qs))))
            ax.plot(qs, curve, "k-" if kind == "a" else "k--")
    a_grid = np.linspace(-1, 10, 45 if fast else 120)
    qq, aa = np.meshgrid(qs, a_grid)
    unstable = np.vectorize(lambda a, q: np.max(np.abs(multipliers(a, q, nh=8))) > 1 + 1e-6)(aa, qq)
    ax.contourf(qq, aa, unstable, levels=[0.5, 1.5], colors=["0.85"])
    ax.set_xlabel("q")
    ax.set_ylabel("a")
    ax.set_title("Mathieu: unstable tongues (grey), transition curves from Hill")
    path = os.path.join(out_dir, "mathieu_stability.png")
    hbcore.write_figure(path, fig, dpi=100)
    plt.close(fig)
    mono = hbcore.stability.match_multipliers(multipliers(1.5, 1.0), multipliers(1.5, 1.0, method="monodromy"))
    return {"max_error_vs_scipy": float(max(errors)), "hill_vs_monodromy": float(np.max(np.abs(mono[0] - mono[1]))),
            "png": path}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
