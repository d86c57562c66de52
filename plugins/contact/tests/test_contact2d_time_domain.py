"""`refine` and `simulate` of the 2-D friction contact (several inputs with a slider).

The hybrid law (`ContactSliderLaw`: stick / slip / open, the slider in the state, lift-off and
touch-down as guards) against closed forms and against harmonic balance, which computes the
same element by an independent route (the sampled play operator with the radius μN(τ)/kt).
"""

import sys
from pathlib import Path

import numpy as np

import hbcore

sys.path.insert(0, str(Path(__file__).parent))
from test_contact2d import C2, K2, KN, M2, _contact_system  # noqa: E402
from test_jenkins_refine import fd_period_map  # noqa: E402


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(b)))


def test_always_in_contact_normal_closed_form_and_hb_convergence():
    P0, P2, omega = 2.0, 1.5, 1.0
    system = _contact_system(P0, P2)
    sols = {nh: hbcore.solve(system, omega, hbcore.FourierBasis(nh, n_samples=1024)) for nh in (7, 15, 31)}
    r = hbcore.refine(sols[15])
    assert r.status == "CONVERGED"
    assert {e["kind"] for e in r.events} == {"stick", "stick_exit"}  # stick-slip, never lifts off
    Z = K2 + KN - M2 * omega**2 + 1j * C2 * omega
    X0, X1 = P0 / (K2 + KN), P2 / Z
    # the normal DOF is linear while in contact: closed form (measured 7.5e-14)
    assert np.max(np.abs(r.coefficients[1, :3] - [X0, -X1.imag, X1.real])) < 8e-13  # measured 7.5e-14
    err = {nh: _rel(s.rms, r.orbit.rms) for nh, s in sols.items()}
    # measured 1.2e-3, 2.5e-5, 9.2e-7: HB converges to the exact orbit
    assert err[15] < err[7] / 10 and err[31] < err[15] / 10
    ts = hbcore.simulate(system, omega, method="DOP853")
    assert ts.success and _rel(ts.rms, r.orbit.rms) < 1e-10  # measured 1.7e-12


def test_monodromy_is_the_jacobian_of_the_period_map():
    """Saltation at every guard of a several-input law: the monodromy against central differences
    of the period map, at a state inside a stick stretch (where the map is smooth: the forcing
    is advanced to put τ = 0 there)."""
    base = _contact_system(2.0, 1.5)
    omega = 1.0
    first = hbcore.refine(hbcore.solve(base, omega, hbcore.FourierBasis(15, n_samples=1024)))
    seg = max((sg for sg in first.orbit.segments if sg.modes == (0,)), key=lambda sg: sg.t1 - sg.t0)
    phi = omega * 0.5 * (seg.t0 + seg.t1)
    a = base.forcing["cos"][1]
    system = base.replace(forcing={"cos": {1: np.cos(phi) * a}, "sin": {1: -np.sin(phi) * a},
                                   "const": base.forcing["const"]})
    r = hbcore.refine(hbcore.solve(system, omega, hbcore.FourierBasis(15, n_samples=1024)))
    flow, y0 = r.orbit.flow, r.orbit.state0
    assert flow.run(y0)["modes0"] == (0,)
    assert abs(r.orbit.rms[0] - first.orbit.rms[0]) < 3e-10 * first.orbit.rms[0]  # the same orbit
    J = fd_period_map(flow, y0)
    assert np.max(np.abs(J - r.orbit.monodromy)) < 2e-7 * np.max(np.abs(J))


def test_lift_off_and_touch_down_are_events():
    system = _contact_system(0.5, 3.0)
    omega = 1.0
    r = hbcore.refine(hbcore.solve(system, omega, hbcore.FourierBasis(15, n_samples=1024)))
    assert r.status == "CONVERGED" and r.stable
    moves = {(e["from"], e["to"]) for e in r.events}
    assert (1, 2) in moves and (2, 0) in moves  # slip -> open (lift-off), open -> stick (touch-down)
    ts = hbcore.simulate(system, omega, method="DOP853")
    assert ts.success and _rel(ts.rms, r.orbit.rms) < 1e-10  # measured 1.4e-12
    # HB's sampled play operator converges to the exact orbit as the samples refine
    # (measured 1.2e-4, 5.4e-5 at Nh = 31 with 1024, 4096 samples)
    e1 = _rel(hbcore.solve(system, omega, hbcore.FourierBasis(31, n_samples=1024)).rms, r.orbit.rms)
    e4 = _rel(hbcore.solve(system, omega, hbcore.FourierBasis(31, n_samples=4096)).rms, r.orbit.rms)
    assert e4 < e1 / 1.5 and e1 < 3e-4
