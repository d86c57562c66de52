r"""Mass on a moving belt: the self-excited stick-slip cycle (Stribeck friction) by harmonic balance.

    x'' + 2ζx' + x = N·μ(|v_b − x'|)·sgn(v_b − x'),   μ(s) = μd + (μs − μd)e^{−s/vs}

No forcing: the belt drives the oscillation through the velocity-weakening friction.  The cycle is
computed by :func:`hbcore.limit_cycle` (period unknown) with the plugin's exact DLFT law (stick at
the belt velocity), for a range of belt velocities, and compared with the plugin's event-driven
oracle (:mod:`hbcore_coulomb_pwm.reference_belt`).  The steady sliding equilibrium loses
stability at a Hopf point, found by :func:`hbcore.find_hopf` and checked against the closed form.

Run ``python examples/mass_on_belt.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import sys
import time

import numpy as np

import hbcore

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "plugins", "coulomb_pwm"))  # uninstalled plugin

from hbcore_coulomb_pwm.belt import belt_oscillator  # noqa: E402
from hbcore_coulomb_pwm.belt_scene import belt_cycles  # noqa: E402
from hbcore_coulomb_pwm.reference_belt import solve_cycle  # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "output")


def main(out_dir=None, fast=False):
    """Run the comparison, save ``mass_on_belt.png`` and return the key numbers.

    Returns
    -------
    dict
        ``v_belt``; per velocity ``period_rel_error``, ``amplitude_rel_error``,
        ``stick_fraction_error`` (HB Nh = 40 vs the oracle); ``hopf_v``, ``hopf_closed_form``;
        ``all_converged``; ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    v = np.linspace(0.1, 0.5, 5 if fast else 17)
    rows = belt_cycles(v, n_harmonics=40)
    refs = [solve_cycle(vb) for vb in v]
    out = {"v_belt": v.tolist(), "all_converged": all(r["converged"] for r in rows)}
    out["period_rel_error"] = [abs(r["period"] - c.period) / c.period for r, c in zip(rows, refs)]
    out["amplitude_rel_error"] = [abs(r["amplitude"] - c.amplitude) / c.amplitude for r, c in zip(rows, refs)]
    out["stick_fraction_error"] = [abs(r["stick_fraction"] - c.stick_fraction) for r, c in zip(rows, refs)]

    def family(vb):
        return belt_oscillator(vb, friction="regularized", eps=1e-3)

    (h,) = hbcore.find_hopf(family(0.5), (0.4, 0.7), family)
    out["hopf_v"] = h.lam
    out["hopf_closed_form"] = 0.5 * np.log(0.15 / (2 * 0.05 * 0.5))

    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for j, (q, lab) in enumerate((("amplitude", "amplitude (max − min)/2"), ("period", "period"),
                                  ("stick_fraction", "stick fraction"))):
        ax[j].plot(v, [r[q] for r in rows], "-", label="HB limit cycle, exact DLFT, Nh = 40")
        ax[j].plot(v, [getattr(c, q) for c in refs], "o", mfc="none", label="event-driven oracle")
        ax[j].set(xlabel="belt velocity v_b", ylabel=lab)
    ax[0].axvline(h.lam, color="0.5", ls=":", lw=1)
    ax[0].text(h.lam, 0.3, "Hopf of\nsteady sliding ", fontsize=8, color="0.3", ha="right")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "mass_on_belt.png"), fig)
    plt.close(fig)
    out["elapsed"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>22}: {value}")
