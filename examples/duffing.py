r"""Duffing oscillator: one-term closed form vs hbcore (Nh = 1 and Nh = 9) vs time integration.

    x'' + 0.05 x' + x + 0.1 x³ = 0.18 cos(Ωt)

         F cos Ωt
           ──►
    ┌──/\/\/──┐      k = 1 (linear) + α x³ (hardening, α = 0.1)
  ──┤         ├─[ m = 1 ]
    └──[ c ]──┘      c = 0.05

The classical single-term harmonic balance ``x ≈ A cos(Ωt − θ)`` gives the amplitude implicitly,

    [(1 − Ω² + ¾ α A²)² + (c Ω)²] A² = F²,

a cubic in ``A²``.  Between the two folds (where the cubic has three positive roots) the curve is
multi-valued; a plain frequency sweep cannot follow it round the folds, which needs
continuation (docs/continuation.md).  This example therefore sweeps only the single-valued
parts: upwards below the lower fold, downwards above the upper one.

Checks (all returned by :func:`main`):

* hbcore with ``Nh = 1`` reproduces the closed form to Newton precision (the AFT of the cubic
  law is exact, so the only difference is round-off);
* hbcore with ``Nh = 9`` differs from the one-term formula by the effect of the higher
  harmonics (mainly 3Ω);
* the ``Nh = 9`` solution matches :func:`hbcore.simulate` (shooting on the period map) in the
  time domain.

Run ``python examples/duffing.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np
from scipy.optimize import brentq

import hbcore

C, ALPHA, F = 0.05, 0.1, 0.18
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def duffing_system():
    """The Duffing system of the module docstring."""
    cubic = hbcore.Nonlinearity("alpha*x**3", params={"alpha": ALPHA}, name="cubic spring")
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: F}},
                         nonlinearities=[cubic], name="Duffing")


def _cubic_in_s(omega):
    """Coefficients of the amplitude cubic in ``s = A²`` (highest power first)."""
    k = 1.0 - omega**2
    g = 0.75 * ALPHA
    return np.array([g * g, 2.0 * k * g, k * k + (C * omega) ** 2, -F * F])


def closed_form_amplitudes(omega):
    """All positive single-term amplitudes ``A`` at ``omega``, sorted (1 or 3 values)."""
    roots = np.roots(_cubic_in_s(omega))
    s = np.sort(roots[(np.abs(roots.imag) < 1e-9 * np.abs(roots).max()) & (roots.real > 0)].real)
    return np.sqrt(s)


def _discriminant(omega):
    a, b, c, d = _cubic_in_s(omega)
    return 18 * a * b * c * d - 4 * b**3 * d + b * b * c * c - 4 * a * c**3 - 27 * a * a * d * d


def fold_frequencies():
    """The two fold frequencies of the closed form (zeros of the cubic's discriminant)."""
    grid = np.linspace(0.5, 2.0, 3001)
    disc = np.array([_discriminant(w) for w in grid])
    idx = np.nonzero(np.diff(np.sign(disc)))[0]
    return tuple(brentq(_discriminant, grid[i], grid[i + 1], xtol=1e-13) for i in idx)



def main(out_dir=None, fast=False):
    """Run the comparison, save ``duffing.png`` into ``out_dir`` and return the key numbers.

    Returns
    -------
    dict
        ``fold_omegas`` (the two closed-form folds), ``nh1_vs_closed_form`` (max |A₁ − A|),
        ``nh9_vs_closed_form``, ``nh9_vs_simulate`` (max |x_HB(τ) − x_sim(τ)| over the check
        points), ``nh1_vs_simulate`` (the error of the one-term approximation itself),
        ``all_converged`` and ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    system = duffing_system()
    w_lo, w_hi = fold_frequencies()
    n = 25 if fast else 80
    margin = 0.01  # stay clear of the folds, where the Jacobian is singular
    below = np.linspace(0.5, w_lo - margin, n)           # swept upwards
    above = np.linspace(2.0, w_hi + margin, n)           # swept downwards
    parts = {}
    for nh in (1, 9):
        basis = hbcore.FourierBasis(nh)
        parts[nh] = [hbcore.frequency_response(system, om, basis) for om in (below, above)]
    closed = [np.array([closed_form_amplitudes(w)[0 if k == 0 else -1] for w in om])
              for k, om in enumerate((below, above))]
    # Above the upper fold only the small root exists; below the lower fold only one root too.
    dev1 = max(np.max(np.abs(fr.amplitudes[:, 1] - a)) for fr, a in zip(parts[1], closed))
    dev9 = max(np.max(np.abs(fr.amplitudes[:, 1] - a)) for fr, a in zip(parts[9], closed))
    converged = all(fr.success for nh in parts for fr in parts[nh])

    checks = [0.8, 1.05] if fast else [0.6, 0.9, 1.05, 1.35, 1.7]
    sim_dev9, sim_dev1, sims = 0.0, 0.0, []
    for w in checks:
        sim = hbcore.simulate(system, w, n_harmonics=9)
        sol9 = hbcore.solve(system, w, hbcore.FourierBasis(9), throw=True)
        sol1 = hbcore.solve(system, w, hbcore.FourierBasis(1), throw=True)
        sim_dev9 = max(sim_dev9, float(np.max(np.abs(sol9.displacement(sim.tau) - sim.x[0]))))
        sim_dev1 = max(sim_dev1, float(abs(sol1.amplitudes[1] - sim.amplitudes[1])))
        sims.append((w, sim.amplitudes[1], sim.max_displacement))

    # Closed-form curve through the fold band, all three branches (for the plot only).
    band = np.linspace(w_lo, w_hi, 200)
    roots = [closed_form_amplitudes(w) for w in band]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(band, [r[-1] for r in roots], "k-", lw=1, label="one-term closed form")
    ax.plot(band, [r[1] if r.size == 3 else np.nan for r in roots], "k--", lw=1,
            label="closed form, middle (unstable) branch")
    ax.plot(band, [r[0] for r in roots], "k-", lw=1)
    for k, (om, a) in enumerate(zip((below, above), closed)):
        ax.plot(om, a, "k-", lw=1)
        ax.plot(om, parts[1][k].amplitudes[:, 1], "o", ms=4, mfc="none", color="C0",
                label="hbcore Nh=1" if k == 0 else None)
        ax.plot(om, parts[9][k].amplitudes[:, 1], "+", ms=6, color="C1",
                label="hbcore Nh=9 (first harmonic)" if k == 0 else None)
    ax.plot([s[0] for s in sims], [s[1] for s in sims], "s", ms=8, mfc="none", color="C3",
            label="simulate (first harmonic)")
    for w in (w_lo, w_hi):
        ax.axvline(w, color="0.6", lw=0.8, ls=":")
    ax.text(1.32, 1.0, f"folds at Ω = {w_lo:.3f}, {w_hi:.3f}:\na sweep cannot pass them,\n"
            "continuation is needed", fontsize=8, color="0.3")
    ax.set_xlabel("Ω")
    ax.set_ylabel("first-harmonic amplitude")
    ax.set_title("Duffing x'' + 0.05x' + x + 0.1x³ = 0.18 cos Ωt")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "duffing.png"), fig)
    plt.close(fig)

    result = {
        "fold_omegas": (float(w_lo), float(w_hi)),
        "nh1_vs_closed_form": float(dev1),
        "nh9_vs_closed_form": float(dev9),
        "nh9_vs_simulate": float(sim_dev9),
        "nh1_vs_simulate": float(sim_dev1),
        "all_converged": bool(converged),
        "elapsed": time.perf_counter() - t_start,
    }
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>22}: {value}")
