r"""Forced responses synthesised from nonlinear modes (EPMC), against the full forced response.

Single nonlinear mode theory (docs/modes.md): near a resonance the forced response under
``Re(f̂ e^{iΩτ})`` is the mode's orbit at the modal amplitude ``a`` that solves

    a² [(ω(a)² − Ω²)² + (2ξ(a)ω(a)Ω)²] = |φ₁(a)ᴴ f̂|²,

from the mode's frequency ω(a), damping ratio ξ(a) and first-harmonic shape ``φ₁ = ψ₁/a``
(:meth:`hbcore.modal.NonlinearMode.forced_response`).  Two cases, each against the full
harmonic-balance forced response, its modal amplitude measured with the same definition
(:func:`hbcore.orbit.modal.modal_amplitude`):

* **Duffing** ``x'' + 0.01x' + x + 0.5x³ = 0.02 cos Ωτ`` (``Nh = 9``): the forced branch by
  continuation through its two folds; at every branch point with ``a > 0.05`` the synthesised Ω
  at the branch's own amplitude (the mode solved at exactly those amplitudes, on the branch's
  side of ω(a)) against the branch's Ω, and the peaks;
* **friction**: the contact plugin's 2-DOF Jenkins chain (issue 14: ``10 cos Ωτ`` on the heavy
  mass, Ω = 24-28, ``Nh = 7``, 1024 samples): the synthesised amplitude at every Ω of the
  frequency sweep against the sweep's.

Run ``python examples/modal_synthesis.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os

import numpy as np

import hbcore
from hbcore.orbit.modal import modal_amplitude

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "output")
F_DUFFING = 0.02


def duffing_case(fast):
    free = hbcore.System(mass=1.0, damping=0.01, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("0.5*x**3")])
    basis = hbcore.FourierBasis(9)
    forced = free.replace(forcing={"cos": {1: F_DUFFING}})
    branch = hbcore.continue_response(forced, (0.8, 2.0), basis)
    a_branch = modal_amplitude(branch.coefficients, 1.0)
    # the mode at exactly the branch's amplitudes: the comparison has no interpolation in it
    keep = a_branch > 0.05
    if fast:
        keep &= np.arange(keep.size) % 3 == 0
    a_pts, om_pts = a_branch[keep], branch.omega[keep]
    grid, where = np.unique(a_pts, return_inverse=True)
    mode = hbcore.nonlinear_mode(free, grid, basis)
    exact = mode.forced_response([F_DUFFING])
    by_side = {(b, a): o for a, o, b in zip(exact.amplitude, exact.omega, exact.branch)}
    errors = []
    for a, om, k in zip(a_pts, om_pts, where):
        side = -1 if om < mode.omega[k] else 1
        if (side, a) in by_side:
            errors.append(abs(by_side[(side, a)] - om) / om)
    # the synthesised resonance curve on a grid (splines between the points of a wide mode)
    wide = hbcore.nonlinear_mode(free, np.geomspace(1e-3, 2.0, 60 if fast else 150), basis)
    curve = wide.forced_response([F_DUFFING], np.linspace(0.8, 2.0, 241 if fast else 1201))
    return {
        "duffing_points": len(errors),
        "duffing_max_rel_omega_error": float(max(errors)),
        "duffing_median_rel_omega_error": float(np.median(errors)),
        "duffing_peak_forced": float(a_branch.max()),
        "duffing_peak_synthesis": float(curve.amplitude.max()),
        "duffing_folds_forced": len(branch.folds),
    }, (branch.omega, a_branch, curve)


def friction_case(fast):
    from hbcore_contact.models import two_dof_jenkins

    forced = two_dof_jenkins()
    free = forced.replace(forcing=None)
    basis = hbcore.FourierBasis(7, n_samples=1024)
    omegas = np.linspace(24.0, 28.0, 34 if fast else 134)
    sweep = hbcore.frequency_response(forced, omegas, basis)
    a_sweep = modal_amplitude(sweep.coefficients, forced.mass)
    mode = hbcore.nonlinear_mode(free, np.geomspace(1e-3, 3.0, 60 if fast else 150), basis)
    synth = mode.forced_response([0.0, 10.0], omegas)
    rel = []
    for om, a in zip(omegas, a_sweep):
        s = synth.amplitude[synth.omega == om]
        if s.size:
            rel.append(float(np.min(np.abs(s - a)) / a))
    rel = np.array(rel)
    return {
        "friction_sweep_status": str(sweep.status),
        "friction_roots_per_omega": int(synth.n_points) / omegas.size,
        "friction_max_rel_amplitude_error": float(rel.max()),
        "friction_median_rel_amplitude_error": float(np.median(rel)),
        "friction_peak_sweep": float(a_sweep.max()),
        "friction_peak_synthesis": float(synth.amplitude.max()),
        "friction_all_omegas_answered": len(rel) == omegas.size,
        "friction_damping_ratio_range": (float(np.nanmin(mode.damping_ratio)), float(np.nanmax(mode.damping_ratio))),
    }, (omegas, a_sweep, synth)


def main(out_dir=None, fast=False):
    """Run both comparisons, save ``modal_synthesis.png`` and return the key numbers."""
    out_dir = DEFAULT_OUT if out_dir is None else os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    res_d, (om_b, a_b, curve_d) = duffing_case(fast)
    res_f, (om_s, a_s, curve_f) = friction_case(fast)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(om_b, a_b, "k-", lw=2.5, alpha=0.4, label="forced response (continuation)")
    curve_d.plot(ax1, color="C1", label="synthesised from the mode")
    ax1.set_title("Duffing x'' + 0.01x' + x + 0.5x³ = 0.02 cos Ωτ")
    ax2.plot(om_s, a_s, "k-", lw=2.5, alpha=0.4, label="forced response (sweep)")
    curve_f.plot(ax2, color="C1", label="synthesised from the mode")
    ax2.set_title("2-DOF Jenkins chain, 10 cos Ωτ on the heavy mass")
    for ax in (ax1, ax2):
        ax.legend(fontsize=8)
    fig.tight_layout()
    png = os.path.join(out_dir, "modal_synthesis.png")
    hbcore.write_figure(png, fig)
    plt.close(fig)
    return {**res_d, **res_f, "png": png}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=None)
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    for key, value in main(args.out_dir, fast=args.fast).items():
        print(f"{key}: {value}")
