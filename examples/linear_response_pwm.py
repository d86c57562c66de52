r"""The reference plugin's PWM-loaded steady state, probed: its harmonic transfer function.

    θ'' + 0.14 θ' + θ + N(τ)·sgn(θ') = sin(Ωτ) + ε Re(e^{iΩ_p τ}),     Ω = 0.45

with the exact rectangular normal-load pulse ``N = 0.6`` for half of each period (duty 0.5) and
exact Coulomb friction.  The steady state (harmonic balance with the plugin's DLFT element,
then :func:`hbcore.refine`: the exact stick-slip orbit, here sticking 45 % of the period) is
probed by :func:`hbcore.linear_response`, which linearises the *exact* orbit with its saltation
matrices (method ``'saltation'``).  The response is ``δθ = ε Re Σ_k H_k e^{i(Ω_p + kΩ)τ}``: the
stick phases hold the oscillator still, so the probe comes out strongly modulated at the orbit's
frequency — the sidebands ``k = ±1, ±2`` are as large as the direct response ``H_0``.

Checks (returned by :func:`main`):

* **high-frequency limit** — far above the resonance the inertia alone answers while the
  oscillator slips and nothing moves while it sticks, so ``−Ω_p² H_k → c_k``, the Fourier
  coefficients ``(1/T)∫_slip e^{−ikωτ} dτ`` of the slip indicator, taken from the orbit's event
  times (the relative gap falls like ``1/Ω_p``);
* **regularised harmonic balance** — the same load with the plugin's ``tanh`` law, whose steady
  state is smooth, probed by the Hill method: it differs from the exact linearisation where the
  regularised law cannot stick (about 10 %), which is why the exact orbit is linearised.

Run ``python examples/linear_response_pwm.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np

import hbcore
from hbcore_coulomb_pwm.model import make_load, torsional_oscillator

OMEGA = 0.45
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")
SIDEBANDS = (-2, -1, 0, 1, 2)


def slip_coefficients(solution, ks):
    """``c_k = (1/T)∫_slip e^{−ikωτ} dτ`` of the exact orbit (from its stick/stick-exit events)."""
    T = solution.period
    w = 2 * np.pi / T
    events = sorted(solution.events, key=lambda e: e["time"])
    stuck = []  # stick intervals (start, end) within one period
    start = None
    for e in events:
        if e["kind"] == "stick":
            start = e["time"]
        elif e["kind"] == "stick_exit":
            stuck.append((0.0 if start is None else start, e["time"]))
            start = None
    if start is not None:
        stuck.append((start, T))
    out = []
    for k in ks:
        whole = 1.0 if k == 0 else 0.0
        held = sum((b - a) / T if k == 0 else (np.exp(-1j * k * w * b) - np.exp(-1j * k * w * a)) / (-1j * k * w * T)
                   for a, b in stuck)
        out.append(whole - held)
    return np.array(out)


def main(out_dir=None, fast=False):
    """The transfer function of the exact PWM steady state, its checks, ``linear_response_pwm.png``.

    Returns
    -------
    dict
        ``stick_fraction``, ``max_sideband`` ({k: max |H_k|}), ``high_frequency_gap`` (max over k of
        ``|−Ω_p² H_k − c_k|`` at the top probe, relative to ``c_0``), ``top_probe``,
        ``regularised_gap`` (max |H_k^reg − H_k| / max |H_0|), ``n_probes``, ``method``, ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    load = make_load("pwm_exact", Q=0.6, alpha=0.5)
    seed = hbcore.solve(torsional_oscillator(load), OMEGA, hbcore.FourierBasis(25))
    exact = hbcore.refine(seed)
    assert exact.success, exact.message
    probes = np.linspace(0.02, 2.0, 40 if fast else 200) + 0.0037  # between the harmonics of Ω
    resp = hbcore.linear_response(exact, probes, sidebands=SIDEBANDS)
    top = 30.0 + 0.0037
    far = hbcore.linear_response(exact, [top], sidebands=SIDEBANDS)
    c = slip_coefficients(exact, SIDEBANDS)
    limit = np.array([-top**2 * far.transfer(k)[0] for k in SIDEBANDS])
    regular = hbcore.solve(torsional_oscillator(load, friction="regularized"), OMEGA,
                           hbcore.FourierBasis(25, n_samples=1024))
    reg = hbcore.linear_response(regular, probes, sidebands=SIDEBANDS)
    h0 = np.max(np.abs(resp.transfer(0)))
    gap = max(float(np.max(np.abs(reg.transfer(k) - resp.transfer(k)))) for k in SIDEBANDS) / h0

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    resp.plot(axes[0])
    axes[0].set_title(f"exact stick-slip orbit (saltation), Ω = {OMEGA}")
    for k in SIDEBANDS:
        axes[1].semilogy(probes, np.abs(reg.transfer(k)), label=f"$k = {k:+d}$" if k else "$k = 0$")
    axes[1].set_xlabel(r"probe frequency $\Omega_p$")
    axes[1].set_title("regularised (tanh) harmonic balance, Hill")
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "linear_response_pwm.png"), dpi=120)
    plt.close(fig)
    resp.to_csv(os.path.join(out_dir, "linear_response_pwm.csv"))
    return {
        "stick_fraction": float(exact.stick_fraction[0]),
        "max_sideband": {k: float(np.max(np.abs(resp.transfer(k)))) for k in SIDEBANDS},
        "high_frequency_gap": float(np.max(np.abs(limit - c)) / abs(c[SIDEBANDS.index(0)])),
        "top_probe": top,
        "regularised_gap": gap,
        "n_probes": int(probes.size),
        "method": resp.method,
        "elapsed": time.perf_counter() - t_start,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out-dir", default=None)
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    res = main(args.out_dir, args.fast)
    for key, value in res.items():
        print(f"{key}: {value}")
