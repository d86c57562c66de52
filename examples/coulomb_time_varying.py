r"""The paper's Fig. 2: Coulomb friction under a periodically varying normal load.

    θ'' + 2ζ θ' + θ + N(τ)·sgn(θ') = sin(Ωτ),      ζ = 0.07 (so the damping term is 0.14 θ')

    N(τ) = Δd,  d = [0.6, 0.2, 0.1, 0.3, −0.4]
         = 0.6 + 0.2 sin Ωτ + 0.1 cos Ωτ + 0.3 sin 2Ωτ − 0.4 cos 2Ωτ     (Eq. (3a), κ = 1)

    ┌──/\/\/──┐
  ──┤  k = 1  ├─[ J = 1 ]──► sin Ωτ
    ├──[ 2ζ ]─┤
    └──[ μ N(τ) ]┘  dry friction, normal load N(τ) (r μ_s = 1)

compared with the time-invariant load ``d = [0.6]``.  The load is given to hbcore as Fourier
coefficients in the layout of Eq. (3a), ``q=d``, with load index ``κ = 1``.  The friction law
is regularised, ``sgn(v) → tanh(v/ε)`` with ``ε = 0.01``, and the *same* regularised system
is integrated by :func:`hbcore.simulate` at a few check points, so the comparison measures the
harmonic-balance error alone (the O(ε) regularisation error is common to both).

No continuation is needed: friction is a damping-like nonlinearity that does not bend the
backbone, so the response is single-valued and a warm-started sweep (with the sweep's retry
ladder for hard points) covers the whole range (Section 3 of the paper).

Run ``python examples/coulomb_time_varying.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np

import hbcore

ZETA = 0.07
D_VARYING = [0.6, 0.2, 0.1, 0.3, -0.4]
D_CONSTANT = [0.6]
EPS = 0.01
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def friction_system(d, eps=EPS):
    """The system of the module docstring with load coefficients ``d``."""
    friction = hbcore.Nonlinearity.product(v="sign(v)", q=d, kappa=1, regularize="tanh",
                                           eps=eps, name="friction")
    return hbcore.System(mass=1.0, damping=2 * ZETA, stiffness=1.0, forcing={"sin": {1: 1.0}},
                         nonlinearities=[friction], name=f"torsional oscillator d={list(d)}")


def normal_load(d, phase):
    """``N`` at load phases ``phase`` from coefficients ``d`` (layout of Eq. (3a))."""
    basis = hbcore.FourierBasis((len(d) - 1) // 2) if len(d) > 1 else None
    if basis is None:
        return np.full_like(phase, d[0], dtype=float)
    return basis.evaluate(np.asarray(d, dtype=float), phase)



def main(out_dir=None, fast=False):
    """Both frequency responses, simulate check points, ``coulomb_time_varying.png``; key numbers.

    Returns
    -------
    dict
        ``rms_vs_simulate`` (max relative rms difference HBM vs simulate over the check points),
        ``check_points`` (list of (Ω, rms_HB, rms_sim)), ``peak`` ({label: (Ω, rms)}),
        ``ratio_at_0.5`` (rms time-varying / time-invariant at Ω = 0.5), ``n_retries``,
        ``all_converged``, ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    omegas = np.linspace(0.1, 2.0, 58 if fast else 191)
    nh = 40
    basis = hbcore.FourierBasis(nh, n_samples=2048)  # many samples: resolve the steep tanh
    varying = friction_system(D_VARYING)
    constant = friction_system(D_CONSTANT)
    fr_v = hbcore.frequency_response(varying, omegas, basis)
    fr_c = hbcore.frequency_response(constant, omegas, basis)

    checks = [1.0] if fast else [0.3, 0.5, 1.0, 1.5]
    rows = []
    for w in checks:
        # LSODA switches to a stiff method where tanh(v/ε) is steep (during the stick phases).
        sim = hbcore.simulate(varying, w, method="LSODA", rtol=1e-8, atol=1e-10, tol=1e-7,
                              n_harmonics=nh)
        sol = hbcore.solve(varying, w, basis, throw=True)
        rows.append((w, sol.rms, sim.rms, sim.success))
    rel = max(abs(hb - ti) / ti for _, hb, ti, _ in rows)

    i05 = int(np.argmin(np.abs(omegas - 0.5)))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [3, 2]})
    ax1.plot(omegas, fr_c.rms, "x", ms=5, color="k", label="time-invariant d = [0.6], MHBM")
    ax1.plot(omegas, fr_v.rms, "-", color="C0", label="time-varying d = [0.6 0.2 0.1 0.3 −0.4], MHBM")
    ax1.plot([r[0] for r in rows], [r[2] for r in rows], "o", mfc="none", ms=9, color="C3",
             label="time-varying, simulate")
    ax1.set_xlabel("Ω")
    ax1.set_ylabel("θ_rms")
    ax1.set_title(f"(a) frequency responses, Nh = {nh}, tanh ε = {EPS:g}")
    ax1.legend(fontsize=8)
    sol05 = fr_v.solution(i05)
    tau, theta, vel = sol05.time_series(1000)
    phase = omegas[i05] * tau  # κ = 1: the load phase is Ωτ
    ax2.plot(tau, normal_load(D_VARYING, phase), "C0-", label="N(τ)")
    ax2.plot(tau, theta, "C1--", label="θ(τ)")
    ax2.plot(tau, vel, "C2:", label="θ'(τ)")
    ax2.axhline(0.0, color="0.6", lw=0.6)
    ax2.set_xlabel("τ")
    ax2.set_title(f"(b) one period at Ω = {omegas[i05]:.2f}")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "coulomb_time_varying.png"), fig)
    plt.close(fig)

    peak = {}
    for label, fr in (("varying", fr_v), ("constant", fr_c)):
        k = int(np.argmax(fr.rms))
        peak[label] = (float(omegas[k]), float(fr.rms[k]))
    return {
        "rms_vs_simulate": float(rel),
        "check_points": [(float(w), float(hb), float(ti)) for w, hb, ti, _ in rows],
        "simulate_periodic": all(r[3] for r in rows),
        "peak": peak,
        "ratio_at_0.5": float(fr_v.rms[i05] / fr_c.rms[i05]),
        "n_retries": int(fr_v.retries.sum() + fr_c.retries.sum()),
        "all_converged": bool(fr_v.success and fr_c.success),
        "elapsed": time.perf_counter() - t_start,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer points, for tests")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key:>18}: {value}")
