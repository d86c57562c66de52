"""The 2-DOF Jenkins case (issue 14) against the event-driven time-domain reference.

System (NLvib's 2-DOF chain, forced): masses 0.02 (light DOF 1) and 1, springs ground-free /
40 between the masses / 600 from DOF 2 to ground, stiffness-proportional damping C = 0.002·K
(ζ ≈ 2.5 % in the first mode), forcing 10·cos Ωτ on DOF 2; a Jenkins element (spring 200 in
series with a slider of limit μN = 5) from DOF 1 to ground.  The first mode moves from 24.2
(slider free) to 25.2 (stuck) across Ω = 24-28: stick-slip near resonance, full stick above.
"""

import numpy as np
import pytest

import hbcore
from hbcore_contact import models
from hbcore_contact.reference import jenkins_periodic, stick_section


def _reference(system, sol):
    """The time-domain orbit, shot from a sticking instant of the HB orbit."""
    p = hbcore.HBProblem(system, sol.basis)
    x, v, forces = p.element_samples(sol.coefficients.ravel(), sol.omega)[0]
    j = stick_section(forces.d_x > 0)
    K = sol.basis.n_samples
    q = sol.basis.to_time(sol.coefficients)[:, j]
    qd = sol.omega * sol.basis.to_time(sol.basis.differentiate(sol.coefficients))[:, j]
    prm = models.TWO_DOF_JENKINS
    el = system.nonlinearities[0]
    ref = jenkins_periodic(system.mass, system.damping, system.stiffness, prm["forcing"], sol.omega, el.direction,
                           el.stiffness, el.slip_force, start=(q, qd, forces.force[j]),
                           t_start=j * 2 * np.pi / sol.omega / K)
    assert ref.success
    return ref


@pytest.mark.parametrize("omega", [24.5, 25.0])
def test_hb_converges_to_the_event_driven_reference(omega):
    system = models.two_dof_jenkins()
    sols = {nh: hbcore.solve(system, omega, hbcore.FourierBasis(nh, n_samples=1024)) for nh in (7, 15, 31)}
    assert all(s.success for s in sols.values())
    ref = _reference(system, sols[7])
    err = {nh: np.max(np.abs(s.rms - ref.rms()) / ref.rms()) for nh, s in sols.items()}
    # stick-slip: measured 4.5e-3 / 3e-4 / 1.1e-5 at Ω = 24.5 (algebraic, about Nh^-4)
    assert err[7] < 1e-2
    assert err[15] < err[7] / 4 and err[31] < err[15] / 4
    est = sols[7].error_estimate()
    assert np.all(np.abs(sols[7].rms - ref.rms()) <= est.value)     # within the truncation bound


def test_full_stick_is_linear_and_exact():
    system = models.two_dof_jenkins()
    sol = hbcore.solve(system, 26.5, hbcore.FourierBasis(7, n_samples=1024))
    ref = _reference(system, sol)
    assert np.max(np.abs(sol.rms - ref.rms()) / ref.rms()) < 6e-11  # measured 6.4e-12


def test_sweep_newton_effort_like_a_memoryless_law():
    """Consistent tangent: as few Newton steps as a memoryless law; the per-sample diagonal fails."""
    om = np.linspace(24, 28, 134)
    basis = hbcore.FourierBasis(7, n_samples=1024)
    fr = hbcore.frequency_response(models.two_dof_jenkins(), om, basis)
    assert fr.converged.all()
    steps = np.array([fr.solution(i).n_iter for i in range(len(om))])
    memoryless = models.two_dof_jenkins(element=hbcore.Nonlinearity("5*tanh(40*x)", direction=[1.0, 0.0]))
    fr_m = hbcore.frequency_response(memoryless, om, basis)
    steps_m = np.array([fr_m.solution(i).n_iter for i in range(len(om))])
    # measured: 1.7 mean / 10 max against 4.3 / 218 for the tanh backbone
    assert steps.mean() <= 1.5 * steps_m.mean() and steps.max() <= 15


def test_continuation_and_floquet_run_on_the_jenkins_curve():
    system = models.two_dof_jenkins()
    basis = hbcore.FourierBasis(7, n_samples=1024)
    with pytest.warns(hbcore.StabilityWarning, match=r"stability='hill' is approximate .*nonlinearities\[0\] \(Jenkins\)"):
        br = hbcore.continue_response(system, (24.0, 28.0), basis, stability="hill")
    assert "approximate" in br.message and "stability='saltation'" in br.message
    assert br.omega.min() <= 24.0 + 1e-9 and br.omega.max() >= 28.0 - 1e-9
    fr = hbcore.frequency_response(system, br.omega[::5], basis)
    assert fr.converged.all()
    # the branch is the sweep's curve (no fold here) and every orbit is attracting
    assert np.allclose(np.interp(br.omega[::5], fr.omega, fr.rms[:, 0]), br.rms[::5, 0], rtol=1e-6)
    assert br.stable.all()


def test_hill_on_a_slider_says_it_is_approximate_and_a_smooth_law_does_not():
    """A branch's Hill multipliers on a slider are not the exact orbit's (floquet routes sliders to
    'saltation'; a branch keeps the cheap method): StabilityWarning and the message say so; the
    same chain with a smooth memoryless law, or the exact method, gets neither."""
    import warnings

    from hbcore.stability import approximation_note

    basis = hbcore.FourierBasis(7, n_samples=1024)
    slider = models.two_dof_jenkins()
    smooth = models.two_dof_jenkins(element=hbcore.Nonlinearity("5*tanh(40*x)", direction=[1.0, 0.0]))
    for method in ("hill", "monodromy"):
        with pytest.warns(hbcore.StabilityWarning, match=f"stability='{method}' is approximate"):
            br = hbcore.continue_response(slider, (24.4, 24.6), basis, stability=method)
        assert br.success and br.stable is not None and f"stability='{method}' is approximate" in br.message
    with warnings.catch_warnings():
        warnings.simplefilter("error", hbcore.StabilityWarning)
        br = hbcore.continue_response(smooth, (24.4, 24.6), basis, stability="hill")
        plain = hbcore.continue_response(slider, (24.4, 24.6), basis)  # no stability asked: nothing to say
    assert br.success and "approximate" not in br.message and "approximate" not in plain.message
    assert approximation_note(slider, hbcore.Saltation()) == "" and approximation_note(slider, None) == ""
    assert approximation_note(smooth, hbcore.Hill()) == ""
    from hbcore_contact.maxwell import Maxwell  # memory without switching: Hill is exact for it

    maxwell = models.two_dof_jenkins(element=Maxwell(200.0, 2.0, direction=[1.0, 0.0]))
    assert approximation_note(maxwell, hbcore.Hill()) == ""
    # the note's claim, at one point: Hill's largest multiplier is not the exact orbit's
    sol = hbcore.solve(slider, 24.5, basis)
    hill = hbcore.Hill().analyse(sol.problem, sol.coefficients.ravel(), 24.5)
    exact = hbcore.floquet(sol.problem, sol.coefficients.ravel(), 24.5, method="hill")  # routed: saltation
    assert exact.method == "saltation" and abs(hill.max_modulus - exact.max_modulus) > 0.05
