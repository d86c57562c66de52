r"""Van der Pol oscillator: limit cycles by harmonic balance with the frequency as an unknown.

    x'' − μ (1 − x²) x' + x = 0

No forcing: the period is part of the answer.  :func:`hbcore.limit_cycle` solves the harmonic
balance equations for the coefficients *and* ω, the time origin fixed by the phase condition
"the first harmonic's sine coefficient is zero" (docs/selfexcited.md).

Checks (all returned by :func:`main`):

* the period at μ = 1 and μ = 2 against a tight-tolerance time integration (DOP853,
  rtol = atol = 1e-13, spacing of zero up-crossings after the transient);
* geometric convergence of the period error with the harmonic count;
* the trivial Floquet multiplier 1 and the non-trivial one against Liouville's formula
  ``exp(∮ μ(1 − x²) dτ)``;
* the branch of cycles from the Hopf point of ``x'' − (μ − x²)x' + x = 0`` (amplitude 2√μ).

Run ``python examples/van_der_pol.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np
from scipy.integrate import solve_ivp

import hbcore

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def van_der_pol(mu):
    """The system of the module docstring."""
    return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0,
                         nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": mu})],
                         name=f"van der Pol μ={mu:g}")


def rayleigh(mu):
    """``x'' − (μ − x²) x' + x = 0``: a supercritical Hopf point at μ = 0."""
    return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**2*v")])


def reference_period(mu, t_end=100.0):
    """Period from DOP853 at rtol = atol = 1e-13 (spacing of the last two up-crossings of x = 0)."""
    def f(t, y):
        return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]

    def ev(t, y):
        return y[0]

    ev.direction = 1
    s = solve_ivp(f, (0, t_end), [2.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13, events=ev, dense_output=True)
    te = s.t_events[0]
    return float(te[-1] - te[-2]), s, te


def main(out_dir=None, fast=False):
    """Run the checks, save ``van_der_pol.png`` into ``out_dir`` and return the key numbers.

    Returns
    -------
    dict
        ``period`` and ``period_error`` per μ (HB at the largest Nh vs time integration),
        ``nh`` and ``errors`` (the convergence table at μ = 2), ``trivial_multiplier_error``,
        ``liouville_error``, ``hopf_amplitude_ratio`` (A/√μ on the branch, → 2), ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    out = {"period": {}, "period_error": {}}
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13, 4))
    for mu, nh in ((1.0, 25), (2.0, 40)):
        T_ref, ivp, te = reference_period(mu)
        sol = hbcore.limit_cycle(van_der_pol(mu), 1.0, hbcore.FourierBasis(nh), amplitude=2.0)
        out["period"][mu] = sol.period
        out["period_error"][mu] = abs(sol.period - T_ref)
        tau, x, v = sol.time_series(400)
        ax1.plot(x, v, label=f"HB μ={mu:g}, Nh={nh}")
        tt = np.linspace(te[-2], te[-1], 200)
        ax1.plot(ivp.sol(tt)[0], ivp.sol(tt)[1], "k:", lw=1)
    ax1.set_xlabel("x"), ax1.set_ylabel("x'"), ax1.legend(fontsize=8)
    ax1.set_title("cycles (dotted: DOP853)")

    T2 = reference_period(2.0)[0]
    nhs = [5, 10, 15, 20, 25, 30] if fast else [5, 10, 15, 20, 25, 30, 35, 40]
    errors = [abs(hbcore.limit_cycle(van_der_pol(2.0), 1.0, hbcore.FourierBasis(n), amplitude=2.0).period - T2)
              for n in nhs]
    out["nh"], out["errors"] = nhs, errors
    ax2.semilogy(nhs, np.maximum(errors, 1e-16), "o-")
    ax2.set_xlabel("Nh"), ax2.set_ylabel("|T_HB − T_ref|"), ax2.set_title("μ = 2: geometric convergence")

    sol = hbcore.limit_cycle(van_der_pol(1.0), 1.0, hbcore.FourierBasis(30), amplitude=2.0)
    st = hbcore.cycle_stability(sol)
    out["trivial_multiplier_error"] = st.trivial_error
    out["liouville_error"] = float(abs(st.nontrivial[0] - np.exp(sol.period * (1 - sol.rms ** 2))))

    (h,) = hbcore.find_hopf(rayleigh(0.0), (-0.5, 0.5), rayleigh)
    lam, start = hbcore.hopf_cycle(rayleigh(0.0), h, rayleigh, amplitude=0.1, basis=hbcore.FourierBasis(15))
    br = hbcore.continue_limit_cycle(rayleigh(lam), start, (lam, 1.0), rayleigh,
                                     arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.2))
    out["hopf_lambda"] = h.lam
    out["hopf_amplitude_ratio"] = float(br.amplitudes[0, 1] / np.sqrt(br.lam[0]))
    mus = np.linspace(0, 1, 100)
    ax3.plot(br.lam, br.amplitudes[:, 1], "o", ms=4, label="continuation from the Hopf point")
    ax3.plot(mus, 2 * np.sqrt(mus), "k--", lw=1, label="2√μ (averaging)")
    ax3.set_xlabel("μ"), ax3.set_ylabel("first-harmonic amplitude"), ax3.legend(fontsize=8)
    ax3.set_title("x'' − (μ − x²)x' + x = 0")
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "van_der_pol.png"), fig)
    plt.close(fig)
    out["elapsed"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>26}: {value}")
