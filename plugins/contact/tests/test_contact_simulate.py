"""`hbcore.simulate` of elements with internal state and with several inputs (issue 14).

simulate integrates from rest: the Jenkins slider through its hybrid law (`StatefulLaw`: the
slider position in the state, stick/slip located as events), the radial rub through
``W f(Wᵀq, Wᵀq')``.  The settled periodic responses are checked against the plugin's own
time-domain references, written independently of the core.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import hbcore
from hbcore_contact import models
from hbcore_contact.reference import rub_periodic

sys.path.insert(0, str(Path(__file__).parent))
from test_contact2d import _rotor  # noqa: E402
from test_jenkins_2dof import _reference  # noqa: E402


@pytest.mark.parametrize("omega", [24.5, 27.0])
def test_simulate_jenkins_settles_on_the_event_driven_reference(omega):
    system = models.two_dof_jenkins()
    ts = hbcore.simulate(system, omega, method="DOP853")
    assert ts.status == "PERIODIC" and ts.success
    assert ts.state0.shape == (5,)  # (q, q', slider position)
    ref = _reference(system, hbcore.solve(system, omega, hbcore.FourierBasis(7, n_samples=1024)))
    # measured 7.6e-11 (stick-slip, 24.5) and 6e-12 (full stick from rest, 27)
    assert np.max(np.abs(ts.rms - ref.rms()) / ref.rms()) < 8e-10  # measured 7.6e-11
    tau = np.arange(ts.x.shape[1]) * (2 * np.pi / omega) / ts.x.shape[1]
    assert np.allclose(tau, ts.tau)
    mu = np.abs(ts.multipliers)
    assert mu.max() <= 1 + 1e-9
    if omega == 27.0:  # the slider never slips: its position is neutral (a continuum of orbits)
        assert abs(mu[0] - 1.0) < 1e-14  # measured 0


def test_simulate_jenkins_from_a_given_slider_state():
    system = models.two_dof_jenkins()
    with pytest.raises(hbcore.ArgumentError, match="x0"):
        hbcore.simulate(system, 27.0, x0=np.zeros(3))
    # full stick at Ω = 27: the slider stays where it starts, so the settled orbit carries its
    # offset: the mean of the light DOF follows it (static deflection through kt)
    a = hbcore.simulate(system, 27.0, x0=np.zeros(5), method="DOP853")
    b = hbcore.simulate(system, 27.0, x0=np.array([0, 0, 0, 0, 0.001]), method="DOP853")
    assert a.success and b.success
    assert abs(b.state0[4] - 0.001) < 1e-12
    assert b.coefficients[0, 0] - a.coefficients[0, 0] > 1e-5


def test_simulate_rub_against_the_reference():
    rub, system = _rotor()
    omega = 1.05
    basis = hbcore.FourierBasis(25, n_samples=1024)
    fr = hbcore.frequency_response(system, np.linspace(0.8, omega, 6), basis)
    sol = fr.solution(5)
    q0 = sol.basis.to_time(sol.coefficients)[:, 0]
    v0 = omega * sol.basis.to_time(sol.basis.differentiate(sol.coefficients))[:, 0]
    ts = hbcore.simulate(system, omega, x0=np.concatenate([q0, v0]), method="DOP853")
    assert ts.success
    ref = rub_periodic(system.mass, system.damping, system.stiffness, {"cos": {1: [0.15, 0.0]}, "sin": {1: [0.0, 0.15]}},
                       omega, rub.force_on_dofs, start=(q0, v0), transient_periods=5)
    assert ref.success
    r = np.hypot(*ts.x)
    assert r.max() > rub.gap > r.min()  # intermittent rub
    err = np.max(np.abs(ts.rms - ref.rms()) / ref.rms())
    assert err < 3e-9  # measured 3.4e-10 (HB at Nh = 25: 3.1e-6)


def test_time_domain_refuses_what_it_cannot_integrate_by_name():
    from hbcore_contact.contact2d import FrictionContact2D
    from hbcore_contact.jenkins import Jenkins

    class NoLaw(FrictionContact2D):  # several inputs with a slider, but no hybrid law
        def events(self):
            return None

    contact = NoLaw(np.eye(2), kt=10.0, kn=10.0, mu=0.3, gap=-0.1)
    system = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.eye(2),
                           forcing={"cos": {1: np.array([0.1, 0.0])}}, nonlinearities=[contact])
    with pytest.raises(hbcore.DeclarationError, match="FrictionContact2D.*several inputs and internal state but no hybrid law"):
        hbcore.simulate(system, 1.0)
    loaded = models.two_dof_jenkins(element=Jenkins(200.0, 5.0, load=lambda p: 1 + 0.5 * np.cos(p), direction=[1, 0]))
    sol = hbcore.solve(loaded, 25.0, hbcore.FourierBasis(7, n_samples=1024))
    assert sol.success
    with pytest.raises(hbcore.DeclarationError, match="Jenkins.*StatefulLaw"):
        hbcore.refine(sol)
