r"""Floquet stability along the paper's Fig. 4 curves (Coulomb friction under a PWM normal load).

    θ'' + 2ζθ' + θ + load·N(τ)·tanh(θ'/(ε·V(Ω))) = sin Ωτ,   ζ = 0.07, load = 0.6,

with the PWM load ``N`` of duty α = 0.4, 0.8, 1.0 (the reference plugin's public builder
``hbcore_coulomb_pwm.model.torsional_oscillator``, ``friction='regularized'``; the exact DLFT law
is rejected by Hill and monodromy, see ``docs/stability.md``).  Each curve is continued in Ω over
[0.2, 2] with Hill multipliers at every point; the monodromy matrix along the same HB orbit is
computed at every ``stride``-th point as the cross-check, and one point (the α = 1 peak) is
compared with the monodromy of the true time-domain orbit (``hbcore.simulate(...,
monodromy=True)``).

Checks returned by :func:`main`: every point stable, ``max|μ| < 1``; ``max|μ_hill| − max|μ_mono|``
along the curves; Hill and monodromy against the time-domain monodromy at the α = 1 peak.

Run ``python examples/friction_stability.py [--out-dir DIR] [--fast]``; ``--study ALPHA OMEGA``
prints the convergence study of ``docs/stability.md`` (Hill / monodromy vs the time domain).
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore
from hbcore_coulomb_pwm.model import make_load, torsional_oscillator

ALPHAS = (0.4, 0.8, 1.0)
LOAD = 0.6


def oscillator(alpha, eps):
    """The regularised oscillator of duty ``alpha`` (load ``r·μs·Q/Tp = 0.6``, ``Tp = r·μs = 1``)."""
    return torsional_oscillator(make_load("pwm", Q=LOAD, alpha=alpha), friction="regularized", eps=eps)


def branch(alpha, *, eps, n_harmonics, span=(0.2, 2.0), ds_max=0.5):
    """Continued response of one duty ratio with Hill stability."""
    system = oscillator(alpha, eps)
    basis = hbcore.FourierBasis(n_harmonics)
    # Zero start (the linear response is a poor guess under strong friction at low Ω).
    start = hbcore.solve(system, span[0], basis, x0=np.zeros(basis.n_coef), throw=True)
    return hbcore.continue_response(system, span, basis, x0=start.coefficients, stability="hill",
                                    arclength=hbcore.PseudoArclength(ds_max=ds_max), throw=True)


def convergence_study(alpha, omega, eps_values=(0.05, 0.01, 0.001), nh_values=(6, 12, 24, 48)):
    """``max|μ|`` by Hill, Hill (oversample 8) and monodromy on the HB orbit against the truth.

    The truth is the monodromy matrix of the time-domain periodic orbit (``hbcore.simulate`` by
    shooting, LSODA at rtol 1e-10, with the variational equations), which involves no Fourier
    truncation at all.

    Returns
    -------
    list of dict
        One row per (ε, Nh): ``eps, nh, true, hill, hill_oversampled, monodromy`` (max moduli) and
        ``det_true, det_hill, det_monodromy`` (products of the multipliers).
    """
    from hbcore.stability import Hill

    rows = []
    for eps in eps_values:
        system = oscillator(alpha, eps)
        ts = hbcore.simulate(system, omega, monodromy=True)
        mu_true = np.linalg.eigvals(ts.monodromy)
        for nh in nh_values:
            basis = hbcore.FourierBasis(nh)
            sol = hbcore.solve(system, omega, basis, x0=np.zeros(basis.n_coef), throw=True)
            res = {name: hbcore.floquet(sol.problem, sol.coefficients, omega, method=m)
                   for name, m in (("hill", "hill"), ("hill_oversampled", Hill(oversample=8)),
                                   ("monodromy", "monodromy"))}
            row = {"eps": eps, "nh": nh, "true": float(np.abs(mu_true).max()),
                   "det_true": float(np.prod(mu_true).real)}
            for name, r in res.items():
                row[name] = r.max_modulus
            row["det_hill"] = float(np.prod(res["hill"].multipliers).real)
            row["det_monodromy"] = float(np.prod(res["monodromy"].multipliers).real)
            rows.append(row)
    return rows


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    eps = 0.05
    nh = 10 if fast else 24
    stride = 6 if fast else 1
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    out = {"eps": eps, "n_harmonics": nh, "curves": {}}
    worst = 0.0
    for alpha, color in zip(ALPHAS, ("tab:blue", "tab:orange", "tab:green")):
        br = branch(alpha, eps=eps, n_harmonics=nh, ds_max=1.0 if fast else 0.2)
        mod = np.abs(br.multipliers).max(axis=1)
        idx = np.arange(0, br.n_points, stride)
        mono = np.array([hbcore.floquet(br.problem(i), br.coefficients[i], br.omega[i],
                                        method="monodromy").max_modulus for i in idx])
        dev = np.abs(mod[idx] - mono)
        worst = max(worst, float(dev.max()))
        k = int(np.argmax(br.rms_ac))
        out["curves"][alpha] = {
            "n_points": br.n_points, "all_stable": bool(np.all(br.stable)), "max_modulus": float(mod.max()),
            "peak_omega": float(br.omega[k]), "peak_rms_ac": float(br.rms_ac[k]),
            "hill_vs_monodromy": float(dev.max()), "hill_vs_monodromy_at": float(br.omega[idx[np.argmax(dev)]]),
            "special_points": [p.kind for p in br.special_points],
        }
        hbcore.plot_response(br, a1, label=f"α = {alpha}", color=color)
        a2.plot(br.omega, mod, "-", color=color, label=f"α = {alpha} (Hill)")
        a2.plot(br.omega[idx], mono, "o", color=color, mfc="none", ms=4,
                label="monodromy on the HB orbit" if alpha == ALPHAS[-1] else None)
        if alpha == 1.0:
            peak = (br.problem(k), br.coefficients[k].ravel(), float(br.omega[k]))
    out["max_hill_vs_monodromy"] = worst
    # Independent reference at the α = 1 peak: the monodromy of the true time-domain orbit.
    problem, a, om = peak
    ts = hbcore.simulate(oscillator(1.0, eps), om, monodromy=True)
    true = float(np.max(np.abs(np.linalg.eigvals(ts.monodromy))))
    out["peak_time_domain"] = {
        "omega": om, "true_max_modulus": true,
        "hill_error": abs(hbcore.floquet(problem, a, om, method="hill").max_modulus - true),
        "monodromy_error": abs(hbcore.floquet(problem, a, om, method="monodromy").max_modulus - true),
        "periodic": bool(ts.success),
    }
    a1.set(xlabel="Ω", ylabel="θ_rms (ac)", title=f"load {LOAD}, tanh ε = {eps}, Nh = {nh} (solid: stable)")
    a1.legend()
    a2.axhline(1.0, color="0.5", lw=0.8)
    a2.set(xlabel="Ω", ylabel="max |μ|", ylim=(0, 1.05), title="largest Floquet multiplier")
    a2.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(out_dir, "friction_stability.png")
    hbcore.write_figure(path, fig, dpi=100)
    plt.close(fig)
    out["png"] = path
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--study", nargs=2, type=float, metavar=("ALPHA", "OMEGA"),
                    help="print the Nh/ε convergence study of max|μ| at one point instead")
    args = ap.parse_args()
    if args.study:
        print(f"{'eps':>6} {'Nh':>3} {'true':>9} {'hill':>9} {'hill_os8':>9} {'monodromy':>9} "
              f"{'det_true':>10} {'det_hill':>10} {'det_mono':>10}")
        for r in convergence_study(*args.study):
            print(f"{r['eps']:6g} {r['nh']:3d} {r['true']:9.6f} {r['hill']:9.6f} {r['hill_oversampled']:9.6f} "
                  f"{r['monodromy']:9.6f} {r['det_true']:10.3e} {r['det_hill']:10.3e} {r['det_monodromy']:10.3e}")
        raise SystemExit(0)
    for key, value in main(args.out_dir, args.fast).items():
        print(f"{key}: {value}")
