r"""The hysteresis region of a Duffing oscillator in the (F, Ω) plane, by one fold curve.

    x'' + 0.1 x' + x + 0.3 x³ = F cos(Ωt)

One frequency response at F = 0.5 has two folds; :func:`hbcore.bifurcation_curve` follows the
first in the forcing amplitude F, through the cusp (where the two folds merge, the end of the
hysteresis) and back along the other fold.  Checks returned by :func:`main`: the folds of
frequency responses at three values of F lie on the curve; the cusp.  The figure draws the
curve over those responses' fold frequencies.

Run ``python examples/bifurcation_curves.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore


def duffing(F):
    return hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: F}},
                         nonlinearities=[hbcore.Nonlinearity("0.3*x**3")])


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    basis = hbcore.FourierBasis(5 if fast else 9)
    branch = hbcore.continue_response(duffing(0.5), (0.5, 3.0), basis)
    values = (0.2, 0.4, 0.8)
    curve = hbcore.bifurcation_curve(duffing, branch.folds[0], (0.05, 1.0), lam0=0.5, grid=values)
    ax = curve.plot()
    worst = 0.0
    for F in values:  # the folds a frequency response finds at F are the curve's points at F
        folds = [p.omega for p in hbcore.continue_response(duffing(F), (0.5, 3.0), basis).folds]
        ax.plot([F] * len(folds), folds, "o", color="tab:red", mfc="none",
                label="folds of continue_response" if F == values[0] else None)
        here = np.sort(curve.omega[curve.on_grid & np.isclose(curve.values, F, rtol=0, atol=1e-12)])
        worst = max(worst, float(np.max(np.abs(here - np.sort(folds)))))
    ax.legend(fontsize="small")
    ax.set_title("Duffing: hysteresis region (between the two folds)")
    path = os.path.join(out_dir, "bifurcation_curves.png")
    hbcore.write_figure(path, ax.figure, dpi=100)
    plt.close(ax.figure)
    (cusp,) = curve.cusps
    return {"cusp_F": cusp.value, "cusp_omega": cusp.omega, "n_points": len(curve), "status": str(curve.status),
            "sweep_folds_vs_curve": worst,
            "png": path}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
