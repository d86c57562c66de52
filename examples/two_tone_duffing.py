r"""Two-tone Duffing oscillator: a quasi-periodic response by harmonic balance on the torus.

    x'' + 0.2 x' + x + 0.1 x³ = 0.3 cos(ω1 t) + 0.3 cos(ω2 t),     ω2/ω1 = √2

The response has two base frequencies; :func:`hbcore.solve_quasiperiodic` writes it as
``X(ω1 t, ω2 t)`` on the 2-D Fourier basis :class:`hbcore.TorusBasis` (docs/quasiperiodic.md).

Checks (returned by :func:`main`):

* pointwise against a long DOP853 run started from rest (transient e^{−0.1 t} gone by t = 300);
* the torus rms against a Hann-window time average (T = 500 and 1000, converged to < 1e-6);
* a sweep in ω1 with ω2 fixed: the first-harmonic amplitudes of both tones and the combination
  tone 2ω1 − ω2.

Run ``python examples/two_tone_duffing.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np
from scipy.integrate import solve_ivp

import hbcore

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")
F1, F2, C, ALPHA = 0.3, 0.3, 0.2, 0.1


def system():
    """The two-tone Duffing system: forcing keys (k1, k2) are the torus harmonics."""
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {(1, 0): F1, (0, 1): F2}},
                         nonlinearities=[hbcore.Nonlinearity(f"{ALPHA}*x**3")], name="two-tone Duffing")


def main(out_dir=None, fast=False):
    """Run the checks, save ``two_tone_duffing.png`` and return the key numbers.

    Returns
    -------
    dict
        ``pointwise_error``, ``rms_torus``, ``rms_time`` (Hann average, T = 1000),
        ``rms_window_change`` (T = 500 vs 1000), ``sweep_converged``, ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    w = (1.0, np.sqrt(2.0))
    sol = hbcore.solve_quasiperiodic(system(), w, hbcore.TorusBasis(8))

    def f(t, y):
        return [y[1], F1 * np.cos(w[0] * t) + F2 * np.cos(w[1] * t) - C * y[1] - y[0] - ALPHA * y[0] ** 3]

    r = solve_ivp(f, (0.0, 1300.0), [0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    tt = np.linspace(300.0, 400.0, 4001)
    pointwise = float(np.max(np.abs(r.sol(tt)[0] - sol.displacement(tt))))
    rms = {}
    for T in (500.0, 1000.0):
        ts = np.linspace(300.0, 300.0 + T, int(40 * T) + 1)
        wgt = np.sin(np.pi * (ts - 300.0) / T) ** 2
        rms[T] = float(np.sqrt(np.sum(wgt * r.sol(ts)[0] ** 2) / np.sum(wgt)))

    omegas = np.linspace(0.5, 2.0, 16 if fast else 61)
    fr = hbcore.quasiperiodic_response(system(), omegas, w[1], hbcore.TorusBasis(6))

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4))
    ax1.plot(tt, r.sol(tt)[0], "k-", lw=1, label="DOP853 from rest")
    ax1.plot(tt[::40], sol.displacement(tt[::40]), "o", ms=3, mfc="none", label="torus HB, N = 8")
    ax1.set_xlabel("t"), ax1.set_ylabel("x"), ax1.legend(fontsize=8)
    ax1.set_title(f"ω2/ω1 = √2: pointwise error {pointwise:.1e}")
    ax2.plot(fr.omega1, fr.amplitude(1, 0), label="|x| at ω1")
    ax2.plot(fr.omega1, fr.amplitude(0, 1), label="|x| at ω2 (fixed)")
    ax2.semilogy(fr.omega1, fr.amplitude(2, -1), label="|x| at 2ω1 − ω2")
    ax2.set_xlabel("ω1"), ax2.set_ylabel("amplitude"), ax2.legend(fontsize=8)
    ax2.set_title("sweep in ω1, ω2 = √2 fixed")
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "two_tone_duffing.png"), fig)
    plt.close(fig)
    return {
        "pointwise_error": pointwise,
        "rms_torus": sol.rms,
        "rms_time": rms[1000.0],
        "rms_window_change": abs(rms[1000.0] - rms[500.0]),
        "sweep_converged": fr.success,
        "elapsed": time.perf_counter() - t0,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>20}: {value}")
