r"""Exact stick-slip orbits and their stability: harmonic balance refined by event-driven shooting.

    θ'' + 2ζθ' + θ + T_f = sin Ωτ,   T_f ∈ load·N(τ)·Sgn(θ')   (set-valued Coulomb law, ζ = 0.07)

The paper's default law is the exact (DLFT) one: harmonic balance converges only as ~C/Nh for
it, and Hill/monodromy cannot linearise it.  ``hbcore.refine`` takes the HB solution as the seed
of Newton on the exact period map (Filippov event-driven integration, saltation matrices at every
switch), so every point of a sweep gets

* the exact θ_rms (checked here against the plugin's independent oracle,
  ``hbcore_coulomb_pwm.reference``),
* the Floquet multipliers of the exact orbit (one is 0 whenever the orbit sticks: a perturbation
  off the sliding surface is absorbed), hence its stability,
* the switching events and the stick fraction.

A load above the lock threshold (load 1.5 > Tp = 1) gives a fully stuck orbit: a continuum;
``solve`` and ``refine`` return its defined member (least offset, here θ ≡ 0) with status
``STUCK_CONTINUUM``.

Run ``python examples/refine_exact_friction.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os

import numpy as np

import hbcore
from hbcore_coulomb_pwm import reference as R
from hbcore_coulomb_pwm.model import make_load, torsional_oscillator


def main(out_dir=None, fast=False):
    """Sweep, refine every point, compare with the oracle; write ``refine_exact_friction.png``.

    Returns
    -------
    dict
        ``max_err_hb`` / ``max_err_refined`` (relative θ_rms errors against the oracle at the
        check points), ``all_stable``, ``max_mu``, ``stick_fraction_err``, ``stuck_status``,
        ``stuck_max_coefficient``, ``median_refine_ms``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")
    os.makedirs(out_dir, exist_ok=True)
    load = make_load("pwm_exact", Q=0.6, alpha=0.8)  # the exact rectangular pulse
    system = torsional_oscillator(load)
    omegas = np.linspace(0.3, 1.8, 6 if fast else 31)
    basis = hbcore.FourierBasis(25)
    fr = hbcore.frequency_response(system, omegas, basis, x0=np.zeros(basis.n_coef))
    exact = hbcore.refine(fr)  # every point of the sweep
    checks = omegas[:: 1 if fast else 5]
    err_hb, err_ref, err_stick = [], [], []
    for om in checks:
        i = int(np.argmin(np.abs(omegas - om)))
        ref = R.solve_periodic(om, load)
        err_hb.append(abs(fr.rms[i] / ref.theta_rms - 1))
        err_ref.append(abs(exact[i].orbit.rms[0] / ref.theta_rms - 1))
        err_stick.append(abs(exact[i].stick_fraction[0] - ref.stick_fraction))
    mu = np.array([np.max(np.abs(r.multipliers)) for r in exact])
    stuck = hbcore.solve(torsional_oscillator(1.5), 0.8, hbcore.FourierBasis(10))
    stuck_r = hbcore.refine(stuck)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(omegas, fr.rms, "--", label="HB, exact DLFT law, Nh = 25")
    ax[0].plot(omegas, [r.orbit.rms[0] for r in exact], "-", label="refined: exact orbit")
    ax[0].set(xlabel="Ω", ylabel="θ_rms", title="PWM pulse α = 0.8, load 0.6")
    ax[0].legend()
    ax[1].plot(omegas, mu, "o-", label="max |μ| (saltation monodromy)")
    ax[1].plot(omegas, [r.stick_fraction[0] for r in exact], "s--", label="stick fraction")
    ax[1].axhline(1.0, color="k", lw=0.5)
    ax[1].set(xlabel="Ω", title="stability of the exact orbit")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "refine_exact_friction.png"), dpi=120)
    plt.close(fig)
    return {
        "max_err_hb": float(max(err_hb)),
        "max_err_refined": float(max(err_ref)),
        "stick_fraction_err": float(max(err_stick)),
        "all_stable": all(r.stable for r in exact),
        "all_converged": all(r.success for r in exact),
        "max_mu": float(mu.max()),
        "stuck_status": (stuck.status, stuck_r.status),
        "stuck_max_coefficient": float(np.max(np.abs(stuck.coefficients))),
        "median_refine_ms": float(1e3 * np.median([r.time for r in exact])),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    a = ap.parse_args()
    for k, v in main(a.out_dir, a.fast).items():
        print(f"{k}: {v}")
