r"""Duffing response around both folds by continuation, with Floquet stability.

    x'' + 0.05 x' + x + 0.1 x³ = 0.18 cos(Ωt)

Pseudo-arclength continuation in Ω passes both folds; Hill's method gives the multipliers at
every point.  Checks returned by :func:`main`: two folds; stability changes at them with a
multiplier at +1; ``Π μ = exp(−cT)`` (Liouville) along the branch; Hill agrees with monodromy.

Run ``python examples/duffing_continuation.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore

C = 0.05


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    system = hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: 0.18}},
                           nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    br = hbcore.continue_response(system, (0.5, 2.5), hbcore.FourierBasis(5 if fast else 9), stability="hill")
    T = 2 * np.pi / br.omega
    liouville = float(np.max(np.abs(np.prod(br.multipliers, axis=1) - np.exp(-C * T))))
    i = int(np.argmax(br.rms_ac))
    dev, _, _ = hbcore.compare_methods(br.problem(i), br.coefficients[i], br.omega[i])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    hbcore.plot_response(br, a1, label="Nh = %d" % br.basis.n_harmonics)
    a1.legend()
    hbcore.plot_multipliers(br.multipliers, a2)
    path = os.path.join(out_dir, "duffing_continuation.png")
    hbcore.write_figure(path, fig, dpi=100)
    plt.close(fig)
    return {"folds": [p.value for p in br.folds], "fold_multipliers": [p.multiplier for p in br.folds],
            "liouville_error": liouville, "hill_vs_monodromy": dev, "n_points": br.n_points, "png": path}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
