r"""A forced Mathieu-type oscillator whose stiffness varies at half the forcing frequency.

    x'' + c x' + (1 + ε cos(Ωτ/2)) x = F cos(Ωτ),      c = 0.1, ε = 0.5, F = 0.2

    ┌──/\/\/──┐   k(τ) = 1 + ε cos φ,  φ = Ωτ/κ,  κ = 2
  ──┤         ├─[ m = 1 ]──► F cos Ωτ
    └──[ c ]──┘

The time-varying part of the stiffness is declared as an element ``ε·x·q(φ)`` with the load
phase ``φ = Ωτ/κ`` and load index ``κ = 2``: its period is ``2πκ/Ω = 4π/Ω``, twice the forcing
period.  The steady state then has period ``4π/Ω`` as well, so the Fourier basis needs the
sub-harmonic index ``ν = 2`` (a multiple of κ): its harmonics are ``n·Ω/2``.  The response
contains ``Ω/2, 3Ω/2, ...`` components created by the modulation, which resonate near
``Ω ≈ 2`` (``Ω/2 ≈ 1``) and ``Ω ≈ 2/3``.

The system is linear in ``x`` with periodic coefficients, so the HB residual is linear and
Newton needs one step; the truncation error in ``Nh`` decays exponentially.  Checks: HBM vs
:func:`hbcore.simulate` at a few frequencies, the Floquet multipliers of the simulated orbit
(all inside the unit circle, so the orbit is the attracting steady state), and convergence in ``Nh``.

Run ``python examples/mathieu_forced.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np

import hbcore

C, EPS, F, KAPPA = 0.1, 0.5, 0.2, 2
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def mathieu_system(eps=EPS):
    """The system of the module docstring (the constant stiffness is linear, the rest an element)."""
    modulation = hbcore.Nonlinearity.product(u="eps*x", q="cos(phi)", kappa=KAPPA,
                                             params={"eps": eps}, name="stiffness modulation")
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: F}},
                         nonlinearities=[modulation], name="forced Mathieu")



def main(out_dir=None, fast=False):
    """Sweep, check against time integration, save ``mathieu_forced.png``, return key numbers.

    Returns
    -------
    dict
        ``hbm_vs_simulate`` (max |x_HB(τ) − x_sim(τ)| over the check points),
        ``rms_vs_simulate`` (max relative rms difference), ``max_multiplier`` (largest Floquet
        multiplier modulus at the check points), ``nh_convergence`` (max rms change between
        ``Nh = 4`` and ``Nh = 12`` over the sweep), ``peak_omega``, ``all_converged``, ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    system = mathieu_system()
    omegas = np.linspace(0.3, 3.0, 90 if fast else 271)
    basis = hbcore.FourierBasis(12, subharmonic=2)
    fr = hbcore.frequency_response(system, omegas, basis)
    fr4 = hbcore.frequency_response(system, omegas, hbcore.FourierBasis(4, subharmonic=2))

    checks = [0.7, 2.0] if fast else [0.5, 0.7, 1.0, 1.4, 2.0, 2.6]
    dev, rel_rms, mult, sims = 0.0, 0.0, 0.0, []
    for w in checks:
        sim = hbcore.simulate(system, w, subharmonic=2, monodromy=True, n_harmonics=12)
        sol = hbcore.solve(system, w, basis, throw=True)
        dev = max(dev, float(np.max(np.abs(sol.displacement(sim.tau) - sim.x[0]))))
        rel_rms = max(rel_rms, abs(sim.rms - sol.rms) / sol.rms)
        mult = max(mult, float(np.max(np.abs(np.linalg.eigvals(sim.monodromy)))))
        sims.append((w, sim.rms))

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    ax1.plot(omegas, fr.rms, "-", color="C0", label="hbcore, Nh=12, ν=2")
    ax1.plot(omegas, fr4.rms, ":", color="C2", label="hbcore, Nh=4, ν=2")
    ax1.plot([s[0] for s in sims], [s[1] for s in sims], "s", mfc="none", color="C3", ms=8,
             label="simulate (shooting)")
    ax1.set_ylabel("rms of x (mean included)")
    ax1.set_yscale("log")
    ax1.set_title("x'' + 0.1x' + (1 + 0.5 cos(Ωτ/2)) x = 0.2 cos Ωτ")
    ax1.legend(fontsize=8)
    amp = fr.amplitudes  # index n is the harmonic n·Ω/ν = n·Ω/2
    for n, label in ((1, "Ω/2"), (2, "Ω"), (3, "3Ω/2")):
        ax2.semilogy(omegas, amp[:, n], label=f"component at {label}")
    ax2.set_xlabel("Ω")
    ax2.set_ylabel("harmonic amplitude")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "mathieu_forced.png"), fig)
    plt.close(fig)

    return {
        "hbm_vs_simulate": dev,
        "rms_vs_simulate": float(rel_rms),
        "max_multiplier": mult,
        "nh_convergence": float(np.max(np.abs(fr.rms - fr4.rms))),
        "peak_omega": float(omegas[np.argmax(fr.rms)]),
        "all_converged": bool(fr.success and fr4.success),
        "elapsed": time.perf_counter() - t_start,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>18}: {value}")
