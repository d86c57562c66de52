r"""Coulomb friction under a constant normal load vs Den Hartog's exact continuous-motion solution.

    θ'' + c θ' + θ + r·sgn(θ') = cos(Ωt),      r = 0.3, Ω = 0.8, c ∈ {0, 0.1}

    ┌──/\/\/──┐
  ──┤  k = 1  ├─[ J = 1 ]──► cos Ωt
    ├──[ c ]──┤
    └──[ r·sgn ]┘  dry friction, constant normal load

Den Hartog (1931) solved this exactly for motion without stops: between two velocity reversals
the law is linear, and the half-period symmetry ``θ(t + T/2) = −θ(t)`` closes the problem.  For
``c = 0`` his closed form reads, with ``β = Ω``,

    θ_max = sqrt(V₀² − (r U)²),  V₀ = 1/(1 − β²),  U = sin(π/β) / (β (1 + cos(π/β))),

which gives ``θ_max = 2.626105``.  With damping the same construction is done here with a
matrix exponential (``_den_hartog``): ``θ_max = 2.346872`` for ``c = 0.1``.  The velocity is
checked to keep one sign over the half period (no stops), as the construction assumes.

hbcore cannot differentiate ``sgn``, so the law is declared with ``regularize="tanh"``:
``sgn(v) → tanh(v/ε)``.  The HB peak displacement then has two errors: the regularisation error,
O(ε), and the truncation error in ``Nh``, which decays only algebraically (the acceleration
jumps at each velocity reversal).  The AFT needs many samples per period to resolve the steep
``tanh``: ``n_samples = 32 (Nh + 1)`` here.  Each Newton solve warm-starts from the previous
(ε, Nh) solution, which :func:`hbcore.solve` resamples onto the new basis.

Run ``python examples/coulomb_constant.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import time

import numpy as np
import scipy.linalg
import scipy.optimize

import hbcore

R, OMEGA = 0.3, 0.8
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def den_hartog_closed_form(r=R, omega=OMEGA):
    """Den Hartog's undamped continuous-motion amplitude (the formula of the module docstring)."""
    b = omega
    v0 = 1.0 / (1.0 - b * b)
    u = np.sin(np.pi / b) / (b * (1.0 + np.cos(np.pi / b)))
    return float(np.sqrt(v0**2 - (r * u) ** 2))


def _den_hartog(c, r=R, omega=OMEGA):
    """Exact continuous-motion peak displacement for damping ``c`` (``c = 0`` included).

    Start at the turning point ``θ(0) = X, θ'(0) = 0`` with forcing phase ψ; on the half period
    ``θ' < 0`` so ``θ'' + cθ' + θ = cos(Ωt + ψ) + r``, a linear ODE integrated exactly by a
    matrix exponential on the state ``[θ, θ', cos(Ωt+ψ), sin(Ωt+ψ), 1]``.  Symmetry demands
    ``θ(T/2) = −X, θ'(T/2) = 0``: two equations for ``(X, ψ)``.

    Returns
    -------
    X : float
    max_velocity : float
        Largest ``θ'`` inside the half period (must be < 0: no stop).
    """
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1], A[1, 2], A[1, 4] = -1.0, -c, 1.0, r
    A[2, 3], A[3, 2] = -omega, omega
    half = np.pi / omega
    E = scipy.linalg.expm(A * half)

    def start(p):
        return np.array([p[0], 0.0, np.cos(p[1]), np.sin(p[1]), 1.0])

    def gap(p):
        z = E @ start(p)
        return [z[0] + p[0], z[1]]

    sol = scipy.optimize.root(gap, [2.5, 0.4], tol=1e-14)
    ts = np.linspace(0.0, half, 201)[1:-1]
    v = [(scipy.linalg.expm(A * t) @ start(sol.x))[1] for t in ts]
    return float(sol.x[0]), float(max(v))


def friction_system(c, eps):
    """The regularised system of the module docstring."""
    friction = hbcore.Nonlinearity("r*sign(v)", params={"r": R}, regularize="tanh", eps=eps,
                                   name="Coulomb")
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: 1.0}},
                         nonlinearities=[friction])


def peak_displacement(sol, n_points=8192):
    """``max θ(τ)`` of a harmonic-balance solution on a fine time grid."""
    _, x, _ = sol.time_series(n_points)
    return float(np.max(x))



def main(out_dir=None, fast=False):
    """Compute the (ε, Nh) error tables, save ``coulomb_constant.png``, return key numbers.

    Returns
    -------
    dict
        ``reference`` ({c: exact peak}), ``closed_form_c0`` (Den Hartog's formula),
        ``errors`` ({c: array (n_eps, n_nh)} of HB peak − exact), ``eps``, ``n_harmonics``,
        ``best_error`` ({c: |error| at the smallest ε and largest Nh}),
        ``eps_slope`` ({c: least-squares slope of the largest-Nh error against ε}),
        ``nh_order`` ({c: observed algebraic order p of |error| ∝ Nh^−p at the smallest ε}),
        ``all_converged``, ``elapsed``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_start = time.perf_counter()
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    eps_list = (0.1, 0.03, 0.01) if fast else (0.1, 0.03, 0.01, 0.003)
    nh_list = (15, 31, 63) if fast else (7, 15, 31, 63, 127)
    refs, errors, converged = {}, {}, True
    for c in (0.0, 0.1):
        x_ref, v_max = _den_hartog(c)
        if v_max >= 0:
            raise RuntimeError(f"c={c}: the exact motion stops (max velocity {v_max}); no reference.")
        refs[c] = x_ref
        err = np.zeros((len(eps_list), len(nh_list)))
        for i, eps in enumerate(eps_list):
            system = friction_system(c, eps)
            guess = None
            for j, nh in enumerate(nh_list):
                basis = hbcore.FourierBasis(nh, n_samples=32 * (nh + 1))
                sol = hbcore.solve(system, OMEGA, basis, x0=guess)
                converged &= sol.success
                guess = sol
                err[i, j] = peak_displacement(sol) - x_ref
        errors[c] = err

    # The ε-error: at the largest Nh the truncation part is smallest; fit err ≈ s·ε over the
    # two largest ε, where the regularisation error dominates.
    slopes = {c: float(np.polyfit(eps_list[:2], errors[c][:2, -1], 1)[0]) for c in errors}
    # Truncation order: slope of log|error| against log Nh at the smallest ε (Nh >= 15).
    sel = [j for j, nh in enumerate(nh_list) if nh >= 15]
    orders = {c: float(-np.polyfit(np.log([nh_list[j] for j in sel]),
                                    np.log(np.abs(errors[c][-1, sel])), 1)[0]) for c in errors}

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, c in zip(axes, (0.0, 0.1)):
        for i, eps in enumerate(eps_list):
            ax.loglog(nh_list, np.abs(errors[c][i]), "o-", label=f"ε = {eps:g}")
        nh = np.array(nh_list, dtype=float)
        ax.loglog(nh, 0.1 / nh, "k:", lw=1, label="∝ 1/Nh")
        ax.set_xlabel("Nh")
        ax.set_title(f"c = {c:g}: exact θ_max = {refs[c]:.6f}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("|θ_max(HB, tanh ε) − θ_max(Den Hartog)|")
    axes[0].legend(fontsize=8)
    fig.suptitle("Coulomb friction r = 0.3, Ω = 0.8: regularisation O(ε) + truncation in Nh")
    fig.tight_layout()
    hbcore.write_figure(os.path.join(out_dir, "coulomb_constant.png"), fig)
    plt.close(fig)

    return {
        "reference": refs,
        "closed_form_c0": den_hartog_closed_form(),
        "errors": errors,
        "eps": eps_list,
        "n_harmonics": nh_list,
        "best_error": {c: float(abs(errors[c][-1, -1])) for c in errors},
        "eps_slope": slopes,
        "nh_order": orders,
        "all_converged": bool(converged),
        "elapsed": time.perf_counter() - t_start,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None, help=f"folder for the PNG (default {DEFAULT_OUT})")
    parser.add_argument("--fast", action="store_true", help="fewer (ε, Nh) pairs, for tests")
    args = parser.parse_args()
    out = main(args.out_dir, fast=args.fast)
    np.set_printoptions(precision=3)
    for key, value in out.items():
        if key == "errors":
            for c, table in value.items():
                print(f"errors (c={c}), rows ε={out['eps']}, columns Nh={out['n_harmonics']}:\n{table}")
        else:
            print(f"{key:>15}: {value}")
