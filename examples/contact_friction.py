r"""Friction with memory: the 2-DOF Jenkins case against an event-driven reference.

         F cos Ωτ
           ──►
  ground ─/\/\/─[ m2 = 1 ]─/\/\/─[ m1 = 0.02 ]─/\/\/─[▒▒▒]─ ground
          600             40                 kt=200  μN=5   (Jenkins element)

Light DOF 1 carries a Jenkins element (spring 200 in series with a slider of limit 5),
``C = 0.002·K``, forcing 10·cos Ωτ on the heavy DOF 2 (``hbcore_contact.models.two_dof_jenkins``).
The element has internal state (the slider position); its periodic state is found exactly and its
consistent tangent makes Newton converge in ~2 steps a point.

Checks returned by :func:`main`:

* the energy dissipated per cycle under ``x = X cos τ`` equals ``4·Fs·(X − Fs/kt)``;
* the HB sweep (Nh = 7, 1024 samples) converges at every point, with its Newton steps;
* HB at Nh = 7 and 31 against the event-driven time-domain reference at stick-slip points;
* the exact orbit (``hbcore.refine``, the slider's stick/slip switches as events) against the
  same reference, with its Floquet multipliers, and (full mode) ``hbcore.simulate`` from rest.

Run ``python examples/contact_friction.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os

import numpy as np

import hbcore
from hbcore_contact import models
from hbcore_contact.jenkins import Jenkins
from hbcore_contact.reference import jenkins_periodic, stick_section

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")


def reference_at(system, sol):
    """Event-driven periodic orbit, shot from a sticking sample of the HB solution ``sol``."""
    p = hbcore.HBProblem(system, sol.basis)
    x, v, forces = p.element_samples(sol.coefficients.ravel(), sol.omega)[0]
    j = stick_section(forces.d_x > 0)
    b = sol.basis
    q = b.to_time(sol.coefficients)[:, j]
    qd = sol.omega * b.to_time(b.differentiate(sol.coefficients))[:, j]
    el = system.nonlinearities[0]
    return jenkins_periodic(system.mass, system.damping, system.stiffness, models.TWO_DOF_JENKINS["forcing"],
                            sol.omega, el.direction, el.stiffness, el.slip_force, start=(q, qd, forces.force[j]),
                            t_start=j * 2 * np.pi / sol.omega / b.n_samples)


def main(out_dir=None, fast=False):
    out_dir = out_dir or DEFAULT_OUT
    el = Jenkins(200.0, 5.0)
    tau = 2 * np.pi * np.arange(1024) / 1024
    amps = np.array([0.01, 0.05, 0.1, 0.3])
    energy = np.array([el.dissipated_energy(X * np.cos(tau)) for X in amps])
    closed = np.where(amps > 5.0 / 200.0, 4 * 5.0 * (amps - 5.0 / 200.0), 0.0)

    system = models.two_dof_jenkins()
    om = np.linspace(24.0, 28.0, 34 if fast else 134)
    fr = hbcore.frequency_response(system, om, hbcore.FourierBasis(7, n_samples=1024))
    steps = np.array([fr.solution(i).n_iter for i in range(len(om))])
    checks = [24.5] if fast else [24.5, 25.0, 25.5]
    ref_err, exact_err, exact_mu, sim_err = {}, {}, {}, {}
    for w in checks:
        s7 = hbcore.solve(system, w, hbcore.FourierBasis(7, n_samples=1024))
        s31 = hbcore.solve(system, w, hbcore.FourierBasis(31, n_samples=1024))
        ref = reference_at(system, s7)
        ref_err[w] = (float(np.max(np.abs(s7.rms - ref.rms()) / ref.rms())),
                      float(np.max(np.abs(s31.rms - ref.rms()) / ref.rms())))
        exact = hbcore.refine(s7)
        exact_err[w] = float(np.max(np.abs(exact.orbit.rms - ref.rms()) / ref.rms()))
        exact_mu[w] = float(np.max(np.abs(exact.multipliers)))
        if not fast:
            ts = hbcore.simulate(system, w, method="DOP853")
            sim_err[w] = float(np.max(np.abs(ts.rms - ref.rms()) / ref.rms()))

    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(fr.omega, fr.rms[:, 0], label="DOF 1 (Jenkins)")
    ax1.plot(fr.omega, fr.rms[:, 1], label="DOF 2")
    ax1.set(xlabel="Ω", ylabel="rms", title="2-DOF Jenkins, HB Nh = 7")
    ax1.legend()
    i = int(np.argmax(fr.rms[:, 0]))
    sol = fr.solution(i)
    x, _, forces = hbcore.HBProblem(system, sol.basis).element_samples(sol.coefficients.ravel(), sol.omega)[0]
    ax2.plot(x, forces.force)
    ax2.set(xlabel="x₁", ylabel="Jenkins force", title=f"hysteresis loop at Ω = {sol.omega:.3f}")
    hbcore.write_figure(os.path.join(out_dir, "contact_friction.png"), fig)
    return {
        "energy_vs_closed_form": float(np.max(np.abs(energy - closed))),
        "all_converged": bool(fr.converged.all()),
        "newton_steps_mean": float(steps.mean()),
        "newton_steps_max": int(steps.max()),
        "reference_errors": ref_err,
        "refine_errors": exact_err,
        "refine_largest_multiplier": exact_mu,
        "simulate_errors": sim_err,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=None)
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    for k, v in main(args.out_dir, args.fast).items():
        print(f"{k}: {v}")
