"""`hbcore.refine` of elements with internal state: the 2-DOF Jenkins case (issue 14).

The exact orbit comes from the core's event-driven shooting with the slider position in the
hybrid state (`hbcore.StatefulLaw`, the plugin's `SliderLaw`); the check is the plugin's own
event-driven reference `jenkins_periodic` (written independently of the core) and a
finite-difference monodromy of the reference's period map.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import hbcore
from hbcore_contact import models
from hbcore_contact.jenkins import Iwan
from hbcore_contact.reference import _JenkinsOrbit

sys.path.insert(0, str(Path(__file__).parent))
from test_jenkins_2dof import _reference  # noqa: E402

BASIS = {nh: hbcore.FourierBasis(nh, n_samples=1024) for nh in (7, 15, 31)}


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(b)))


@pytest.mark.parametrize("omega", [24.5, 25.0])
def test_refine_matches_the_event_driven_reference(omega):
    system = models.two_dof_jenkins()
    sols = {nh: hbcore.solve(system, omega, b) for nh, b in BASIS.items()}
    ref = _reference(system, sols[7])
    hb_err, ex_err = {}, {}
    for nh, sol in sols.items():
        r = hbcore.refine(sol)
        assert r.status == "CONVERGED" and r.success
        hb_err[nh] = _rel(sol.rms, ref.rms())
        ex_err[nh] = _rel(r.orbit.rms, ref.rms())
        # the whole orbit, not only its RMS (measured 1.5e-11 at Ω = 24.5)
        assert np.max(np.abs(r.orbit.states(ref.tau)[:2] - ref.q)) < 1e-9 * np.max(np.abs(ref.q))
        assert r.stick_fraction.shape == (1,) and 0 < r.stick_fraction[0] < 1
        assert {e["kind"] for e in r.events} == {"stick", "stick_exit"}
    # HB falls algebraically (4.4e-3, 3.0e-4, 1.1e-5 at 24.5); the exact orbit stays at the
    # integrators' tolerance from every seed (measured 7.6e-11 / 3.0e-11)
    assert hb_err[15] < hb_err[7] / 4 and hb_err[31] < hb_err[15] / 4
    assert max(ex_err.values()) < 8e-10  # measured 7.6e-11
    assert hb_err[31] > 100 * max(ex_err.values())


def _reference_monodromy(system, omega, orbit):
    """Central-difference Jacobian of the reference's period map at a sticking instant."""
    el = system.nonlinearities[0]
    orb = _JenkinsOrbit(system.mass, system.damping, system.stiffness, models.TWO_DOF_JENKINS["forcing"], omega,
                        el.direction, el.stiffness, el.slip_force, 1e-12, 1e-14)
    seg = next(s for s in orbit.segments if s.modes[-1] == 0 and s.t1 - s.t0 > 1e-3 * orbit.period)
    t0 = 0.5 * (seg.t0 + seg.t1)
    z0 = orbit.states(np.array([t0]))[:, 0]
    T = 2 * np.pi / omega
    J = np.empty((z0.size, z0.size))
    for j in range(z0.size):
        h = 1e-5 * (1.0 + abs(z0[j]))
        e = np.zeros(z0.size)
        e[j] = h
        J[:, j] = (orb.run(z0 + e, t0, t0 + T)[0] - orb.run(z0 - e, t0, t0 + T)[0]) / (2 * h)
    return J


@pytest.mark.parametrize("omega", [24.5, 25.0])
def test_multipliers_match_a_finite_difference_monodromy_of_the_reference(omega):
    system = models.two_dof_jenkins()
    r = hbcore.refine(hbcore.solve(system, omega, BASIS[7]))
    mu_fd = np.linalg.eigvals(_reference_monodromy(system, omega, r.orbit))
    mu = np.asarray(r.multipliers)
    # every multiplier has its partner (matched by nearest), measured 6.2e-8 / 3.9e-8 (FD step 1e-5: the
    # reference's rtol 1e-12 over a step of 1e-6 was a noise of ~1e-6, which moved with the
    # orbit's last digits)
    d = max(np.min(np.abs(mu_fd - m)) for m in mu)
    assert d < 2e-7
    # the slider's own direction is forgotten at every stick entry: a zero multiplier
    assert np.min(np.abs(mu)) < 1e-14  # measured 9.2e-16
    assert r.stable and np.max(np.abs(mu)) < 1


def test_fully_stuck_slider_is_a_continuum_with_the_seed_state():
    system = models.two_dof_jenkins()
    sol = hbcore.solve(system, 26.5, BASIS[7])
    r = hbcore.refine(sol)
    assert r.status == "STUCK_CONTINUUM" and r.success and "slider" in r.message
    ref = _reference(system, sol)
    assert _rel(r.orbit.rms, ref.rms()) < 6e-11  # measured 6.4e-12
    mu = np.abs(r.multipliers)
    assert abs(mu[0] - 1.0) < 1e-9 and mu[1] < 1  # neutral: the continuum's direction


def fd_period_map(flow, y0, h=1e-6):
    """Central-difference Jacobian of the core's period map ``flow.run`` at ``y0``."""
    J = np.empty((y0.size, y0.size))
    for j in range(y0.size):
        step = h * (1.0 + abs(y0[j]))
        e = np.zeros(y0.size)
        e[j] = step
        J[:, j] = (flow.run(y0 + e, variational=False)["y"] - flow.run(y0 - e, variational=False)["y"]) / (2 * step)
    return J


def _shifted(system, omega, t_shift):
    """The same system with its forcing advanced by ``t_shift``: its orbit is ``q(τ + t_shift)``."""
    phi = omega * t_shift
    f = np.array([0.0, 10.0])
    return hbcore.System(mass=system.mass, damping=system.damping, stiffness=system.stiffness,
                         forcing={"cos": {1: np.cos(phi) * f}, "sin": {1: -np.sin(phi) * f}},
                         nonlinearities=system.nonlinearities)


def test_refine_monodromy_is_the_jacobian_of_its_period_map_with_several_sliders():
    """Iwan (4 sliders): the saltation-corrected monodromy against central differences of the
    core's own period map, and HB converging to the refined orbit.

    The period map is smooth at a state where every slider sticks (from a slipping state a
    perturbation into stick costs a stick phase of its own length: a one-sided h·|h| term), so
    the forcing is shifted to put τ = 0 inside such a stretch of the orbit."""
    iwan = Iwan(200.0, 5.0, n_sliders=4, direction=[1.0, 0.0])
    omega = 24.6
    first = hbcore.refine(hbcore.solve(models.two_dof_jenkins(element=iwan), omega, BASIS[7]))
    seg = max((s for s in first.orbit.segments if not any(s.modes)), key=lambda s: s.t1 - s.t0)
    system = _shifted(models.two_dof_jenkins(element=iwan), omega, 0.5 * (seg.t0 + seg.t1))
    sols = {nh: hbcore.solve(system, omega, b) for nh, b in BASIS.items()}
    assert all(s.success for s in sols.values())
    r = hbcore.refine(sols[7])
    assert r.status == "CONVERGED" and "stick the whole period" not in r.message
    assert r.stick_fraction.shape == (4,) and np.all(r.stick_fraction < 1)
    assert len({e["component"] for e in r.events}) == 4  # every slider switches
    assert abs(r.orbit.rms[0] - first.orbit.rms[0]) < 2e-10 * first.orbit.rms[0]  # the same orbit (1.8e-11)
    flow, y0 = r.orbit.flow, r.orbit.state0
    assert flow.run(y0)["modes0"] == (0, 0, 0, 0)
    J = fd_period_map(flow, y0)
    assert np.max(np.abs(J - r.orbit.monodromy)) < 2e-7 * np.max(np.abs(J))  # measured 2.7e-8
    err = {nh: _rel(s.rms, r.orbit.rms) for nh, s in sols.items()}
    assert err[15] < err[7] / 4 and err[31] < err[15] / 4


def test_floquet_of_a_slider_is_the_exact_orbit_s():
    """`floquet` routes sliders to 'saltation': Hill's periodic tangent does not describe a
    decaying perturbation of a slider (max|μ| 0.861 at every Nh against the exact 0.769)."""
    system = models.two_dof_jenkins()
    sol = hbcore.solve(system, 24.5, BASIS[7])
    fl = hbcore.floquet(sol.problem, sol.coefficients.ravel(), 24.5, method="hill")
    exact = hbcore.refine(sol)
    assert fl.method == "saltation" and fl.multipliers.size == 5
    assert max(np.min(np.abs(exact.multipliers - m)) for m in fl.multipliers) < 1e-9
    hill = hbcore.Hill().analyse(sol.problem, sol.coefficients.ravel(), 24.5)
    assert abs(np.abs(hill.multipliers[0]) - np.abs(exact.multipliers[0])) > 0.05


def test_reference_section_inside_the_longest_stick_run():
    from hbcore_contact.reference import stick_section

    s = np.zeros(20, dtype=bool)
    s[[18, 19, 0, 1, 2, 3]] = True  # a run wrapping round the period (6 samples)
    s[8:11] = True                  # and a shorter one
    assert stick_section(s) in (0, 1)  # the middle of 18, 19, 0, 1, 2, 3
    assert stick_section(np.zeros(5, dtype=bool)) == 0
    # Ω = 24: the slider sticks twice a period; from the middle of the list of sticking samples
    # (next to a switch) the reference's shooting stalled at 5e-5; from the longest run it converges
    system = models.two_dof_jenkins()
    sol = hbcore.solve(system, 24.0, BASIS[7])
    ref = _reference(system, sol)
    assert ref.n_newton <= 5
    assert _rel(hbcore.refine(sol).orbit.rms, ref.rms()) < 7e-10  # measured 6.9e-11


def test_closed_form_segments_match_the_runge_kutta_integration():
    """Sliders are affine in each mode (`SliderLaw.affine`): the flow propagates a segment by its
    matrix exponential.  The same period by DOP853 (the closed form switched off) at rtol 1e-12:
    the same events, state and monodromy to the integrator's tolerance."""
    system = models.two_dof_jenkins()
    r = hbcore.refine(hbcore.solve(system, 24.5, BASIS[7]))
    flow, y0 = r.orbit.flow, r.orbit.state0
    assert flow.h.affine_states and flow.h.closed_form
    closed = flow.run(y0)
    flow.h.closed_form = False
    try:
        rk = type(flow)(flow.h, rtol=1e-12, atol=1e-14).run(y0)
    finally:
        flow.h.closed_form = True
    assert [e["kind"] for e in closed["events"]] == [e["kind"] for e in rk["events"]]
    dt = max(abs(a["time"] - b["time"]) for a, b in zip(closed["events"], rk["events"]))
    assert dt < 1.5e-12 * r.orbit.period  # measured 1.5e-13
    assert np.max(np.abs(closed["y"] - rk["y"])) < 4e-13 * np.max(np.abs(y0))  # measured 3.8e-14
    assert np.max(np.abs(closed["Phi"] - rk["Phi"])) < 3e-11 * np.max(np.abs(rk["Phi"]))  # measured 3.7e-12
