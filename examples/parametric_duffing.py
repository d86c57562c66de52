r"""Parametrically excited Duffing: period doubling of x = 0 near Ω = 2 and the ν = 2 branch.

    x'' + c x' + (1 + ε cos Ωt) x + γ x³ = 0,   c = 0.02, ε = 0.2, γ = 0.5

The trivial solution is continued in Ω with Hill stability; it loses stability by period
doubling at the edges of the first tongue, Ω ≈ 2 ∓ ε/2 (first order:
(1 − w²)² = ε²/4 − c²w², w = Ω/2).  :func:`hbcore.switch_branch` starts the ν = 2 branch at the
lower PD point; its amplitude follows the first-order backbone
¾γR² = w² − 1 + sqrt(ε²/4 − c²w²).

Run ``python examples/parametric_duffing.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore

CP, EPS, GAM = 0.02, 0.2, 0.5


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    nl = hbcore.Nonlinearity("eps*cos(phi)*x + gamma*x**3", params={"eps": EPS, "gamma": GAM})
    s = hbcore.System(mass=1.0, damping=CP, stiffness=1.0, forcing=None, nonlinearities=[nl])
    nh = 3 if fast else 5
    opts = hbcore.PseudoArclength(ds=0.02, ds_max=0.05)
    trivial = hbcore.continue_response(s, (1.7, 2.4), hbcore.FourierBasis(nh), x0=np.zeros(2 * nh + 1),
                                       stability="hill", arclength=opts)
    pd = sorted(trivial.points("period_doubling"), key=lambda p: p.value)
    doubled = hbcore.switch_branch(trivial, pd[0], span=(1.7, 2.4), arclength=opts)
    w = doubled.omega / 2
    backbone = np.sqrt(np.maximum(4 / (3 * GAM) * (w**2 - 1 + np.sqrt(EPS**2 / 4 - CP**2 * w**2)), 0))
    amp = np.hypot(doubled.coefficients[:, 0, 1], doubled.coefficients[:, 0, 2])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    hbcore.plot_response(trivial, a1, label="x = 0 (ν = 1)")
    hbcore.plot_response(doubled, a1, label="ν = 2 branch")
    a1.plot(doubled.omega, backbone / np.sqrt(2), ":", color="gray", label="first-order backbone")
    a1.set_xlabel("Ω")
    a1.legend()
    hbcore.plot_multipliers(trivial.multipliers, a2)
    path = os.path.join(out_dir, "parametric_duffing.png")
    hbcore.write_figure(path, fig, dpi=100)
    plt.close(fig)
    far = doubled.omega > pd[0].value + 0.02
    return {"pd_points": [p.value for p in pd], "first_order_edges": [2 - EPS / 2, 2 + EPS / 2],
            "max_rel_dev_backbone": float(np.max(np.abs(amp[far] / backbone[far] - 1))),
            "doubled_stable": bool(doubled.stable.all()), "png": path}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
