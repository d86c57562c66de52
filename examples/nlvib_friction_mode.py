r"""NLvib's friction-damped nonlinear mode (Krack & Gross), reproduced: HB, shooting and the exact limit.

NLvib's example ``EXAMPLES/05_twoDOFoscillator_tanhDryFriction_NM`` (Krack & Gross, *Harmonic
Balance for Nonlinear Vibration Problems*, Springer 2019; github.com/maltekrack/NLvib) computes
the first nonlinear mode of a 2-DOF chain with dry friction on the light mass by the extended
periodic motion concept, with harmonic balance and with shooting, and plots ω/ω₀ and the modal
damping ratio against ``log10 q_s(2)``.  Its parameters, as published (read from the script):

    masses (0.02, 1); springs ground–m1 0, m1–m2 40, m2–ground 600; no dampers
    friction on DOF 1: f = μN·tanh(q₁'/ε), μN = 5, ε = 0.05 ('tanhDryFriction': no tangential
    spring, although the script's comment says "elastic Coulomb element")
    H = 21 harmonics, 2^10 samples; log10 a from −1.5 to 1; phase and level read on DOF 2
    ω₀ = the mode with the contact held (DOF 1 fixed): √640

Here: ``hbcore.nonlinear_mode`` with the same law (declared ``5*sign(v)`` regularised by
``tanh(v/0.05)``: the same function) and basis; ``hbcore.refine`` of its points twice — the
orbit of the tanh law itself (``5*tanh(v/0.05)`` declared smooth: event-free shooting, NLvib's
second method) and the exact Coulomb limit ε → 0 (the sign law's set-valued branches, stick and
slip as events).  The x axis is NLvib's ``q_s(2)``: the displacement of DOF 2 where its velocity
vanishes (its turning point; the refined orbits' maximum of q₂).

A run of the peer is impossible (MATLAB) and its figures are not published as data: the
agreement is stated against the limits its figures show — ω/ω₀ → 1 in stick, ω → the free
system's √eig(K, M)₁ in macroslip (ω/ω₀ = 0.95486), ξ → 0 at both ends — and between our two
methods (HB and shooting, as NLvib compares them).

Run ``python examples/nlvib_friction_mode.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os

import numpy as np

import hbcore

M = np.diag([0.02, 1.0])
K = np.array([[40.0, -40.0], [-40.0, 640.0]])
MU_N, EPS = 5.0, 0.05


def system(law="tanh"):
    """NLvib's chain; ``law='tanh'`` the smooth law, ``'sign'`` the sign law regularised by the same tanh."""
    if law == "tanh":
        el = hbcore.Nonlinearity(f"{MU_N}*tanh(v/{EPS})", direction=[1.0, 0.0], name="tanhDryFriction")
    else:
        el = hbcore.Nonlinearity(f"{MU_N}*sign(v)", regularize="tanh", eps=EPS, direction=[1.0, 0.0],
                                 name="dry friction")
    return hbcore.System(mass=M, damping=np.zeros((2, 2)), stiffness=K, nonlinearities=[el], name="nlvib_ex05")


def _qs2_hb(solution):
    """NLvib's abscissa of an HB point: q₂ where q₂' = 0 (the turning point of DOF 2)."""
    tau = np.linspace(0.0, 2 * np.pi / solution.omega, 4096, endpoint=False)
    return float(np.max(solution.displacement(tau)[1]))


def main(out_dir=None, fast=False):
    """Compute the mode three ways and draw ``nlvib_friction_mode.png``.

    Returns
    -------
    dict
        ``omega0``, ``omega_free`` (ω/ω₀ of the free-sliding mode), ``hb_slip_limit`` (ω/ω₀ of the
        largest amplitude), ``hb_vs_shooting`` (largest relative ω and ξ differences of HB
        against the shooting of the same law), ``exact_vs_tanh`` (the same for the ε → 0 limit
        against the tanh orbits), ``xi_max_percent``, ``n_converged``, ``n_points``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = out_dir or os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")
    os.makedirs(out_dir, exist_ok=True)
    omega0 = float(np.sqrt(K[1, 1] / M[1, 1]))  # DOF 1 held: the fixed-contact mode
    omega_free = float(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real.min())) / omega0
    amps = 10 ** np.linspace(-1.5, 1.0, 14 if fast else 51)
    basis = hbcore.FourierBasis(21, n_samples=2**10)
    curve = hbcore.nonlinear_mode(system("sign"), amps, basis)
    tanh_curve = hbcore.nonlinear_mode(system("tanh"), amps, basis)
    # (ω, ξ) and (−ω, −ξ) are one orbit (time reversed); the march may report the second
    sign = np.sign(curve.omega)
    hb_omega, hb_xi = np.abs(curve.omega), curve.damping_ratio * sign
    ok = np.flatnonzero(curve.converged)
    qs_hb = np.array([_qs2_hb(curve.solution(i)) if curve.converged[i] else np.nan for i in range(amps.size)])
    # shooting at a few amplitudes where the contact slips (below, the tanh law is stiff: seconds a point)
    picks = [i for i in np.unique(np.round(np.linspace(ok[0], ok[-1], 3 if fast else 7)).astype(int))
             if amps[i] > 0.1]
    rows = []
    for i in picks:
        hb = tanh_curve.solution(i)
        tanh_orbit = hbcore.refine(hb)
        exact = hbcore.refine(curve.solution(i))
        rows.append((i, hb, tanh_orbit, exact))

    def qs2(sol):
        return float(np.max(sol.orbit.displacement(np.linspace(0.0, sol.orbit.period, 4096))[1]))

    fig, (ax_w, ax_x) = plt.subplots(1, 2, figsize=(11, 4.2))
    x = np.log10(qs_hb)
    ax_w.plot(x, hb_omega / omega0, "g-", label=f"HB, H = {basis.n_harmonics} (tanh law)")
    ax_x.plot(x, hb_xi * 100, "g-", label=f"HB, H = {basis.n_harmonics} (tanh law)")
    for key, style, label in ((2, dict(marker="o", color="k", ls="none", mfc="none"), "shooting (tanh law)"),
                              (3, dict(marker="x", color="C3", ls="none"), "exact Coulomb (ε → 0)")):
        pts = [(np.log10(qs2(r[key])), r[key].omega / omega0, r[key].damping_ratio * 100) for r in rows
               if r[key].success]
        if pts:
            p = np.array(pts)
            ax_w.plot(p[:, 0], p[:, 1], label=label, **style)
            ax_x.plot(p[:, 0], p[:, 2], label=label, **style)
    ax_w.axhline(omega_free, color="grey", lw=0.6, ls=":")
    ax_w.set(xlabel=r"log10($q^s$(2))", ylabel=r"$\omega/\omega_0$", title="NLvib ex. 05: modal frequency")
    ax_x.set(xlabel=r"log10($q^s$(2))", ylabel="modal damping ratio in %", title="modal damping")
    ax_w.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "nlvib_friction_mode.png"), dpi=110)
    plt.close(fig)

    def rel(a, b):
        return abs(a - b) / abs(b)

    good = [r for r in rows if r[2].success]
    hb_of = {i: (hb_omega[i], hb_xi[i]) for i in range(amps.size)}
    return {
        "omega0": omega0,
        "omega_free": omega_free,
        "hb_slip_limit": float(hb_omega[ok[-1]] / omega0),
        "hb_vs_shooting": (max((rel(hb_of[r[0]][0], r[2].omega) for r in good), default=np.nan),
                           max((rel(hb_of[r[0]][1], r[2].damping_ratio) for r in good), default=np.nan)),
        "exact_vs_tanh": (max((rel(r[3].omega, r[2].omega) for r in good if r[3].success), default=np.nan),
                          max((rel(r[3].damping_ratio, r[2].damping_ratio) for r in good if r[3].success),
                              default=np.nan)),
        "tanh_equals_sign_hb": float(np.nanmax(np.abs(tanh_curve.omega - curve.omega))),
        "xi_max_percent": float(np.nanmax(hb_xi) * 100),
        "negative_branch_points": int(np.sum(sign < 0)),
        "n_converged": int(ok.size),
        "n_points": int(amps.size),
        "n_shooting": len(good),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir")
    ap.add_argument("--fast", action="store_true")
    a = ap.parse_args()
    for k, v in main(a.out_dir, a.fast).items():
        print(f"{k}: {v}")
