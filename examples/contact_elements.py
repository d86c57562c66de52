r"""The other contact elements of ``hbcore-contact``, one check each (docs/contact.md).

Iwan (microslip)            n Jenkins in parallel         energy per cycle ∝ X³ at small X
         ┌─/\/\─[▒]─┐
     x ──┼─/\/\─[▒]─┼── ground
         └─/\/\─[▒]─┘
Unilateral gap              f = k·max(x − g, 0)           continuation: one fold per turn
     ──▶ ●·······|▓▓▓
2-D friction contact        N = kn·(x_n − g)₊, slider μ·N(τ)   = the 1-D oscillator with N(τ)
Radial rub                  kn·(r − g)₊ on r = |(dx, dy)| + friction   vs a time-domain run
Maxwell (spring + dashpot)  f' = k·x' − (k/c)·f           complex stiffness; Hill = expm(A T)
     x ─/\/\─[═══|─ ground

Run ``python examples/contact_elements.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os

import numpy as np

import hbcore
from hbcore_contact.contact2d import FrictionContact2D, RadialRub
from hbcore_contact.gap import UnilateralGap
from hbcore_contact.jenkins import Iwan, Jenkins
from hbcore_contact.maxwell import Maxwell
from hbcore_contact.reference import rub_periodic

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def iwan_slope():
    el = Iwan(100.0, 2.0, n_sliders=200)
    tau = 2 * np.pi * np.arange(2048) / 2048
    X = np.geomspace(0.05, 0.3, 6) * el.delta_max
    W = np.array([el.dissipated_energy(a * np.cos(tau)) for a in X])
    return X, W, float(np.polyfit(np.log(X), np.log(W), 1)[0])


def gap_branch(nh):
    system = hbcore.System(mass=1.0, damping=0.5, stiffness=50.0, forcing={"cos": {1: 60.0}},
                           nonlinearities=[UnilateralGap(1000.0, 10.0)])
    return hbcore.continue_response(system, (5.0, 12.0), hbcore.FourierBasis(nh, n_samples=512))


def contact_vs_prescribed(omega=1.0):
    """2-D contact with the normal DOF in permanent contact vs the 1-D oscillator with N(τ)."""
    kt, kn, mu, P0, P2 = 5.0, 10.0, 0.3, 2.0, 1.5
    el = FrictionContact2D(np.eye(2), kt=kt, kn=kn, mu=mu)
    two = hbcore.System(mass=np.eye(2), damping=np.diag([0.05, 0.1]), stiffness=np.diag([1.0, 4.0]),
                        forcing={"cos": {1: np.array([0.6, P2])}, "const": np.array([0.0, P0])},
                        nonlinearities=[el])
    basis = hbcore.FourierBasis(15, n_samples=1024)
    s2 = hbcore.solve(two, omega, basis)
    Z = 4.0 + kn - omega**2 + 0.1j * omega
    X0, X1 = P0 / (4.0 + kn), P2 / Z
    one = hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: 0.6}},
                        nonlinearities=[Jenkins(kt, mu, load=lambda phi: kn * (X0 + np.real(X1 * np.exp(1j * phi))))])
    s1 = hbcore.solve(one, omega, basis)
    return float(np.max(np.abs(s2.coefficients[0] - s1.coefficients[0]))), s2


def rub_vs_time_domain(omega=1.05):
    rub = RadialRub(np.eye(2), kn=20.0, gap=0.8, mu=0.1, eps=0.05)
    forcing = {"cos": {1: np.array([0.15, 0.0])}, "sin": {1: np.array([0.0, 0.15])}}
    system = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.diag([1.0, 1.4]),
                           forcing=forcing, nonlinearities=[rub])
    basis = hbcore.FourierBasis(25, n_samples=1024)
    sol = hbcore.frequency_response(system, np.linspace(0.8, omega, 6), basis).solution(5)
    q0 = basis.to_time(sol.coefficients)[:, 0]
    v0 = omega * basis.to_time(basis.differentiate(sol.coefficients))[:, 0]
    ref = rub_periodic(system.mass, system.damping, system.stiffness, forcing, omega, rub.force_on_dofs,
                       start=(q0, v0), transient_periods=5)
    return float(np.max(np.abs(sol.rms - ref.rms()) / ref.rms())), sol, ref


def maxwell_hill(omega=1.2):
    """Maxwell element (k = 0.5 in series with c = 0.3) on x'' + 0.02x' + x = 0.1 cos Ωτ: the HB
    amplitude against the complex stiffness, Hill's multipliers (with the element's state)
    against ``expm(A T)`` of the augmented ODE in (x, x', f)."""
    import scipy.linalg

    el = Maxwell(0.5, 0.3)
    system = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.1}}, nonlinearities=[el])
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(5, n_samples=64))
    X = 0.1 / (1.0 - omega**2 + 1j * omega * 0.02 + el.complex_stiffness(omega))
    amp = abs(np.hypot(sol.coefficients[0, 1], sol.coefficients[0, 2]) - abs(X))
    fl = hbcore.floquet(sol.problem, sol.coefficients.ravel(), omega, method="hill")
    A = np.array([[0.0, 1.0, 0.0], [-1.0, -0.02, -1.0], [0.0, 0.5, -0.5 / 0.3]])
    mu = np.linalg.eigvals(scipy.linalg.expm(A * 2 * np.pi / omega))
    gap = max(np.min(np.abs(mu - m)) for m in fl.multipliers)
    return amp, float(gap)


def main(out_dir=None, fast=False):
    out_dir = out_dir or DEFAULT_OUT
    maxwell_amp, maxwell_mu = maxwell_hill()
    X, W, slope = iwan_slope()
    br = gap_branch(9 if fast else 15)
    dev, s2 = contact_vs_prescribed()
    rub_err, sol, ref = rub_vs_time_domain()

    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 3.8))
    ax = fig.subplots(1, 4)
    ax[0].loglog(X, W, "o-")
    ax[0].set(xlabel="X", ylabel="W per cycle", title=f"Iwan: slope {slope:.3f}")
    ax[1].plot(br.omega, np.ravel(br.rms))
    # the turns of the branch: its smooth fold and, where the amplitude reaches the gap, the
    # grazing, a corner of the branch that turns back in Ω (a fold too on a finer step or basis)
    turns = [p for p in br.branch.special_points if p.kind == "fold" or (p.kind == "corner" and p.data.get("turn"))]
    for p in turns:
        ax[1].axvline(p.lam, ls=":", c="k")
    ax[1].set(xlabel="Ω", ylabel="rms", title=f"exact gap: {len(turns)} turns (folds, grazing)")
    X2, _, f2 = s2.problem.element_samples(s2.coefficients.ravel(), s2.omega)[0]
    ax[2].plot(X2[0], f2.force[0])
    ax[2].set(xlabel="x_t", ylabel="f_t", title="2-D contact: loop under μ·N(τ)")
    q = sol.basis.to_time(sol.coefficients)
    ax[3].plot(q[0], q[1], label="HB")
    ax[3].plot(ref.q[0], ref.q[1], "--", label="time domain")
    t = np.linspace(0, 2 * np.pi, 200)
    ax[3].plot(0.8 * np.cos(t), 0.8 * np.sin(t), "k:", label="clearance")
    ax[3].set(aspect="equal", title="radial rub orbit")
    ax[3].legend(fontsize=7)
    hbcore.write_figure(os.path.join(out_dir, "contact_elements.png"), fig)
    return {"iwan_slope": slope, "gap_folds": sorted(float(p.value) for p in br.folds),
            "gap_turns": sorted(float(p.lam) for p in turns),
            "contact_vs_prescribed_load": dev, "rub_vs_time_domain": rub_err,
            "maxwell_amplitude_vs_closed_form": maxwell_amp, "maxwell_hill_vs_augmented_monodromy": maxwell_mu}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=None)
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
