r"""The torsional oscillator with a free-running PWM carrier: a quasi-periodic frequency response.

    θ'' + 2ζθ' + θ + r·μs·N(ω_c τ)·sgn(θ') = Tp sin Ωτ,     N: the paper's PWM series (α = 0.8)

In the paper the load is locked to the forcing (its phase is Ωτ/κ).  Here the carrier runs at its
own angular frequency ω_c = 0.7 while Ω is swept: the response has two base frequencies and is
computed on the torus (``hbcore run frf --set load_omega=0.7``; docs/quasiperiodic.md) with the
exact DLFT friction law.  The locked response (carrier = Ω) is drawn for comparison.

Checks (returned by :func:`main`): every torus point converged except Ω = ω_c (not a torus,
reported as such); the exact and regularised laws agree on the torus; the locked-ratio case
ω_c = Ω/2 (κ = 2) agrees with the periodic ν = 2 solution along the line θ = (Ωτ, Ωτ/2).

Run ``python examples/pwm_free_carrier.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import sys
import time

import numpy as np

import hbcore

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "plugins", "coulomb_pwm"))  # uninstalled plugin

from hbcore_coulomb_pwm.carrier import torus_sweep  # noqa: E402
from hbcore_coulomb_pwm.scenes import build_system  # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "output")
CARRIER = 0.7


def main(out_dir=None, fast=False):
    """Run the sweep, save ``pwm_free_carrier.png`` and return the key numbers.

    Returns
    -------
    dict
        ``n_points``, ``n_converged``, ``equal_frequency_points``, ``exact_vs_regularized``
        (max |Δθ_rms| over the sweep), ``locked_ratio_error`` (max |θ_torus − θ_periodic| on the
        line), ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    omegas = np.linspace(0.2, 2.0, 13 if fast else 46)
    exact = torus_sweep(build_system(load=0.6, alpha=0.8), omegas, CARRIER)
    reg = torus_sweep(build_system(load=0.6, alpha=0.8, friction="regularized"), omegas, CARRIER)
    locked = hbcore.frequency_response(build_system(load=0.6, alpha=0.8), omegas, hbcore.FourierBasis(25),
                                       x0=np.zeros(hbcore.FourierBasis(25).n_coef))
    both = [(e, r) for e, r in zip(exact, reg) if e["converged"] and r["converged"]]

    fourier = build_system(load_model="fourier", d=[0.5, 0.1, 0.25], kappa=2, friction="regularized", eps=0.05)
    per = hbcore.solve(fourier, 1.2, hbcore.FourierBasis(40, subharmonic=2))
    tor = hbcore.solve_quasiperiodic(fourier, (1.2, 0.6), hbcore.TorusBasis((20, 10)))
    tt = np.linspace(0.0, 4 * np.pi / 1.2, 400)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = [r for r in exact if r["converged"]]
    ax.plot([r["omega"] for r in ok], [r["theta_rms"] for r in ok], "o-", ms=3, label=f"carrier free at ω_c = {CARRIER} (torus, exact)")
    ax.plot(omegas, locked.rms, "k--", lw=1, label="carrier locked to Ω (periodic, exact)")
    ax.axvline(CARRIER, color="0.6", ls=":", lw=1)
    ax.set(xlabel="Ω", ylabel="θ_rms", title="PWM normal load α = 0.8, load 0.6")
    ax.legend(fontsize=8)
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "pwm_free_carrier.png"), fig)
    plt.close(fig)
    return {
        "n_points": len(exact),
        "n_converged": sum(r["converged"] for r in exact),
        "equal_frequency_points": sum(r["status"] == "EQUAL_FREQUENCIES" for r in exact),
        "exact_vs_regularized": max(abs(e["theta_rms"] - r["theta_rms"]) for e, r in both),
        "locked_ratio_error": float(np.max(np.abs(tor.displacement(tt) - per.displacement(tt)))),
        "elapsed": time.perf_counter() - t0,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>24}: {value}")
