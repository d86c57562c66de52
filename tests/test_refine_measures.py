"""Every measure of a refined Solution is the exact orbit's (issue 23), not the seed basis'.

Reference: the reference plugin's stick-slip oracle (``hbcore_coulomb_pwm.reference``, its own
event-driven integration at rtol = atol = 1e-12), on the issue's case: PWM load 0.6, duty
α = 0.8, Ω = 0.2.  Before, ``refine(sol).rms`` was Parseval over the exact orbit's Fourier
coefficients truncated to the seed's basis: 1.5e-6 off the exact value from an Nh = 25 seed,
8e-8 from Nh = 50.
"""

import numpy as np
import pytest

import hbcore

pytest.importorskip("hbcore_coulomb_pwm")
from hbcore_coulomb_pwm import reference as R  # noqa: E402
from hbcore_coulomb_pwm.model import torsional_oscillator  # noqa: E402

OMEGA = 0.2


@pytest.fixture(scope="module")
def case():
    load = R.pwm_load(0.6, 0.8)
    ref = R.solve_periodic(OMEGA, load, n_harmonics=25)
    assert ref.status == 0, ref.message
    refined = {}
    for nh in (25, 50):
        sol = hbcore.solve(torsional_oscillator(load), OMEGA, hbcore.FourierBasis(nh))
        assert sol.success, sol.message
        refined[nh] = hbcore.refine(sol)
        assert refined[nh].success, refined[nh].message
    return ref, refined


def test_refined_scalar_measures_are_the_exact_orbits(case):
    ref, refined = case
    r = refined[25]
    # measured: rms 2.2e-13, rms_ac 2.2e-13, mean 9.8e-14 from the oracle (HB at Nh = 25: rms 6.7e-4)
    assert r.rms == pytest.approx(ref.theta_rms, abs=2e-12)
    assert r.rms_ac == pytest.approx(ref.theta_rms_ac, abs=2e-12)
    assert r.mean == pytest.approx(ref.theta_mean, abs=1e-12)
    assert r.rms == r.orbit.rms[0]
    # the seed's basis no longer shows: Nh = 25 and Nh = 50 seeds give the same measures
    # (measured: equal to 1e-16; before 1.5e-6 apart)
    for name in ("rms", "rms_ac", "mean"):
        assert getattr(refined[50], name) == pytest.approx(getattr(r, name), abs=1e-13), name


def test_refined_harmonics_are_the_exact_orbits(case):
    """Coefficients by quadrature over the orbit's steps: measured 1.0e-12 from the oracle's
    harmonics (a 2048-sample FFT of the orbit, what refine did before, is 3e-11 off)."""
    ref, refined = case
    r = refined[25]
    assert np.max(np.abs(r.coefficients[0] - ref.harmonics)) < 1e-11
    assert np.max(np.abs(refined[50].coefficients[0, :51] - ref.harmonics)) < 1e-11
    amp = np.hypot(ref.harmonics[1::2], ref.harmonics[2::2])
    assert np.max(np.abs(r.amplitudes[1:] - amp)) < 1e-11 and r.amplitudes[0] == pytest.approx(abs(ref.harmonics[0]))


def test_refined_trajectory_is_the_exact_orbits(case):
    """displacement, velocity and time_series read the orbit's dense trajectory, not the
    series (whose Nh = 25 truncation is 2e-3 off at the stick-slip kinks).  Measured 3.7e-12
    (displacement), 2.9e-12 (velocity) from the oracle's trajectory."""
    ref, refined = case
    r = refined[25]
    tau = np.linspace(0.0, r.period, 1001)
    th, dth = ref.trajectory(tau)
    assert np.max(np.abs(r.displacement(tau) - th)) < 4e-11
    assert np.max(np.abs(r.velocity(tau) - dth)) < 3e-11
    tt, x, v = r.time_series(256)
    th, dth = ref.trajectory(tt)
    assert np.max(np.abs(x - th)) < 4e-11 and np.max(np.abs(v - dth)) < 3e-11
    # a scalar time gives a scalar, as for a harmonic-balance solution
    assert np.ndim(r.displacement(1.0)) == 0 and r.displacement(1.0) == pytest.approx(float(ref.trajectory(1.0)[0]),
                                                                                         abs=4e-11)
    # and the series itself is the seed-level approximation it always was
    series = r.basis.evaluate(r.coefficients, OMEGA * tau)[0]
    assert np.max(np.abs(series - ref.trajectory(tau)[0])) > 1e-6


def test_a_refine_that_does_not_close_shows_no_orbit_measure():
    """Shooting cut off after one Newton step (measured: scaled |R| 0.29 -> 0.020 > tol): not an answer: every
    measure NaN, no multipliers, events or stick fractions on the Solution (the iterate's stay on
    ``orbit`` for diagnosis)."""
    load = R.pwm_load(0.6, 0.8)
    sol = hbcore.solve(torsional_oscillator(load), OMEGA, hbcore.FourierBasis(5))
    r = hbcore.refine(sol, max_iter=1)
    assert r.status == "MAX_ITER" and not r.success
    assert np.isnan(r.rms) and np.isnan(r.rms_ac) and np.isnan(r.mean) and np.all(np.isnan(r.amplitudes))
    assert np.all(np.isnan(r.displacement([0.0, 1.0])))
    assert r.multipliers is None and r.stable is None and r.events is None and r.stick_fraction is None
    assert r.orbit is not None and r.last_iterate is not None and "not an answer" in repr(r)


def _energy_balance(orbit):
    """``∫ p·q' − ∫ q'ᵀC q'`` over the exact orbit: what the nonlinear elements must take (the
    kinetic and potential energy are periodic); independent of the elements' own laws."""
    h = orbit.flow.h
    t, w = orbit.quadrature()
    y = orbit.states(t)
    n = h.n
    qd = y[n:2 * n]
    p = np.stack([h.forcing(tk) for tk in t], axis=1)
    return orbit.period * float(np.sum(w * (np.sum(p * qd, axis=0) - np.sum(qd * (h.C @ qd), axis=0))))


def test_refined_dissipated_energy_is_the_exact_orbits(case):
    _, refined = case
    r = refined[25]
    E = r.dissipated_energy()
    # measured: 2.2e-16 from the energy balance; HB's own (Nh = 25) is 0.67066, 2 % off
    assert E == pytest.approx(_energy_balance(r.orbit), abs=1e-12)
    assert refined[50].dissipated_energy() == pytest.approx(E, abs=1e-12)
    assert r.dissipated_energy(element=0) == E
    sol = hbcore.solve(torsional_oscillator(R.pwm_load(0.6, 0.8)), OMEGA, hbcore.FourierBasis(25))
    assert abs(sol.dissipated_energy() - E) > 1e-3


def test_refined_dissipated_energy_of_continuous_slip_is_the_load_times_the_travel():
    """Den Hartog's continuous slip (constant load F, no stops): the friction takes
    ``F·∮|θ'| dτ = F·Σ|Δθ|`` between the reversals (measured 1e-15 apart)."""
    F = 0.3
    r = hbcore.refine(hbcore.solve(torsional_oscillator(F), 1.5, hbcore.FourierBasis(25)))
    assert r.success
    times = sorted(e["time"] for e in r.events)
    assert len(times) == 2 and all(e["kind"] == "reversal" for e in r.events)
    q = r.displacement(np.array(times))
    assert r.dissipated_energy() == pytest.approx(2 * F * abs(q[1] - q[0]), rel=1e-11)


def test_refined_dissipated_energy_per_element(case):
    """A conservative cubic spring beside the friction takes no net energy over the exact orbit,
    and the two elements' shares add up to the energy balance."""
    load = R.pwm_load(0.6, 0.8)
    base = torsional_oscillator(load)
    cubic = hbcore.Nonlinearity("alpha*x**3", params={"alpha": 0.1}, name="cubic spring")
    system = base.replace(nonlinearities=tuple(base.nonlinearities) + (cubic,))
    r = hbcore.refine(hbcore.solve(system, OMEGA, hbcore.FourierBasis(25)))
    assert r.success, r.message
    friction, spring = r.dissipated_energy(element=0), r.dissipated_energy(element=1)
    assert abs(spring) < 1e-11  # measured 1.7e-12 (the integrator tolerance)
    assert friction + spring == pytest.approx(_energy_balance(r.orbit), abs=1e-10)  # measured 2.1e-11
    assert friction > 0.1


def test_refined_acceleration_is_the_exact_orbits(case):
    _, refined = case
    r = refined[25]
    tau = np.linspace(0.013, r.period - 0.017, 41)
    a = r.acceleration(tau)
    eps = 1e-6  # central difference of the exact velocity: measured 3.7e-10 (HB's series: ~1e-1)
    fd = (r.velocity(tau + eps) - r.velocity(tau - eps)) / (2 * eps)
    assert np.max(np.abs(a - fd)) < 4e-9
    stuck = r.velocity(tau) == 0.0
    assert stuck.any() and np.all(a[stuck] == 0.0)
    assert r.acceleration(np.array([[0.5, 1.0]])).shape == (1, 2)
