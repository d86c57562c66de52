"""hbcore.refine: exact event-driven periodic orbits and their multipliers (issue 10).

The references are independent of the core's shooting: the reference plugin's own stick-slip
oracle (``hbcore_coulomb_pwm.reference``), Den Hartog's closed form, finite differences of the
period map, and Hill / monodromy for smooth laws.
"""

import numpy as np
import pytest

import hbcore
from hbcore.hybrid import HybridSystem, PeriodFlow

pwm = pytest.importorskip("hbcore_coulomb_pwm")
from hbcore_coulomb_pwm import loads, reference as R  # noqa: E402
from hbcore_coulomb_pwm.model import torsional_oscillator  # noqa: E402

D_VECTOR = loads.FourierLoad([0.6, 0.2, 0.1, 0.3, -0.4])


def _refined(load, omega, nh=25, **kw):
    sol = hbcore.solve(torsional_oscillator(load), omega, hbcore.FourierBasis(nh))
    assert sol.success, sol.message
    return sol, hbcore.refine(sol, **kw)


@pytest.mark.parametrize("load, omega, sticks", [
    (0.6, 0.2, True),                       # constant load, long stick
    (0.6, 0.5, True),
    (0.6, 1.8, True),
    (0.3, 1.0, False),                      # pure slip
    (0.2, 2.0, False),
    (R.pwm_load(0.6, 0.8), 0.45, True),     # exact pulse
    (R.pwm_load(0.6, 0.4), 1.0, None),
    (D_VECTOR, 1.8, None),                  # time-varying d-vector load (the worst case)
    (D_VECTOR, 0.5, None),
])
def test_refined_rms_matches_the_plugin_oracle(load, omega, sticks):
    ref = R.solve_periodic(omega, load)
    assert ref.status == 0, ref.message
    sol, r = _refined(load, omega)
    assert r.success and r.status == "CONVERGED", r.message
    assert isinstance(r.orbit, hbcore.PeriodicOrbit) and r.orbit.period == pytest.approx(2 * np.pi / omega, rel=1e-15)
    # measured against the oracle: rms 1e-14 .. 1.0e-11 (d-vector load, Ω = 0.5), stick fraction
    # 0 .. 1.3e-12; an event time found to 1e-7 instead of 1e-15 moves them to 2.7e-9 and 4.5e-9
    assert r.orbit.rms[0] == pytest.approx(ref.theta_rms, rel=1e-10)
    assert r.rms == pytest.approx(ref.theta_rms, rel=1e-10)  # the exact orbit's rms (measured <= 1.0e-11)
    assert r.stick_fraction[0] == pytest.approx(ref.stick_fraction, abs=1e-11)
    if sticks is not None:
        assert (ref.stick_fraction > 0) == sticks
    # the exact orbit is much closer than the HB seed it started from
    assert abs(r.rms / ref.theta_rms - 1) < 1e-2 * max(abs(sol.rms / ref.theta_rms - 1), 1e-4)


def _den_hartog_closed_form(r=0.3, omega=0.8):
    v0 = 1.0 / (1.0 - omega**2)
    u = np.sin(np.pi / omega) / (omega * (1.0 + np.cos(np.pi / omega)))
    return float(np.sqrt(v0**2 - (r * u) ** 2))


def test_den_hartog_closed_form_through_a_declared_sign_law():
    law = hbcore.Nonlinearity("r*sign(v)", params={"r": 0.3}, regularize="tanh", eps=1e-2)
    system = hbcore.System(1.0, 0.0, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[law])
    sol = hbcore.solve(system, 0.8, hbcore.FourierBasis(15, n_samples=512))
    assert sol.success
    r = hbcore.refine(sol, rtol=1e-12, atol=1e-13, tol=1e-12)
    assert r.success, r.message
    assert [e["kind"] for e in r.events] == ["reversal", "reversal"]  # continuous motion
    peaks = [abs(r.orbit.states([e["time"]])[0, 0]) for e in r.events]
    assert peaks[0] == pytest.approx(_den_hartog_closed_form(), abs=1e-11)  # measured 1.2e-12
    assert peaks[1] == pytest.approx(_den_hartog_closed_form(), abs=1e-11)


def _fd_period_map(system, omega, y0, h=1e-5):
    flow = PeriodFlow(HybridSystem(system, omega), rtol=1e-12, atol=1e-13)
    J = np.zeros((y0.size, y0.size))
    for j in range(y0.size):
        e = np.zeros(y0.size)
        e[j] = h
        J[:, j] = (flow.run(y0 + e, variational=False)["y"] - flow.run(y0 - e, variational=False)["y"]) / (2 * h)
    return J


@pytest.mark.parametrize("load, omega", [(0.6, 0.5), (0.6, 1.8), (0.3, 1.0), (R.pwm_load(0.6, 0.8), 0.45),
                                         (D_VECTOR, 1.8)])
def test_monodromy_with_saltation_equals_finite_differences(load, omega):
    system = torsional_oscillator(load)
    _, r = _refined(load, omega, rtol=1e-12, atol=1e-13, tol=1e-12)
    J = _fd_period_map(system, omega, r.orbit.state0)
    # measured: monodromy 2e-11 .. 2.8e-9 (PWM pulse), multipliers 3e-11 .. 1.4e-9; central
    # differences with h = 1e-5 of a period map integrated at rtol 1e-12 are good to ~1e-9.  Event
    # times found to 1e-7 instead of 1e-15 give 4.5e-7 (pure slip, Ω = 1).
    assert np.max(np.abs(r.orbit.monodromy - J)) < 2e-8
    mu_fd = hbcore.orbit.orbit_multipliers(J)
    assert np.max(np.abs(r.multipliers - mu_fd)) < 1e-8
    assert r.stable and np.max(np.abs(r.multipliers)) < 1


def test_smooth_law_refines_by_plain_shooting_and_agrees_with_hill_and_monodromy():
    duffing = hbcore.models.load_model("duffing") if hasattr(hbcore.models, "load_model") else None
    from hbcore.builtin import duffing as make

    system = make()
    sol = hbcore.solve(system, 1.1, hbcore.FourierBasis(12))
    r = hbcore.refine(sol, rtol=1e-12, atol=1e-13, tol=1e-12)
    assert r.success and r.events == ()
    for method in ("hill", "monodromy"):
        fl = hbcore.floquet(sol.problem, sol.coefficients, sol.omega, method=method)
        a, b = hbcore.stability.match_multipliers(r.multipliers, fl.multipliers)
        assert np.max(np.abs(a - b)) < 5e-10, method  # measured 1.3e-12 (hill), 4.9e-11 (monodromy)
    # a smooth orbit: the HB coefficients themselves converge exponentially to the exact ones
    assert np.max(np.abs(r.coefficients - sol.coefficients)) < 1e-11  # measured 1.0e-12
    del duffing


def test_refine_rejects_an_unconverged_seed():
    sol = hbcore.solve(torsional_oscillator(0.6), 0.5, hbcore.FourierBasis(25), newton=hbcore.Newton(max_iter=1))
    assert not sol.success
    with pytest.raises(ValueError, match="did not converge"):
        hbcore.refine(sol)


def test_zeno_accumulation_is_reported_not_looped():
    sol = hbcore.solve(torsional_oscillator(0.6), 0.5, hbcore.FourierBasis(25))
    r = hbcore.refine(sol, max_events=2)
    assert not r.success and r.status == "ZENO"
    assert "Zeno" in r.message


def test_switching_element_without_direction_in_two_dof_is_refused():
    from hbcore_coulomb_pwm.friction import ExactCoulomb

    with pytest.raises(hbcore.DeclarationError, match="direction"):
        hbcore.System(np.eye(2), 0.1 * np.eye(2), np.eye(2), forcing={"sin": {1: [1.0, 0.0]}},
                      nonlinearities=[ExactCoulomb(0.3)])


def test_switching_laws_give_the_branches_of_the_declared_law():
    """The set-valued law an element hands to the event-driven integrator: Coulomb ±F(τ) from the
    plugin's exact element, the exact branches of a declared sign law (before its tanh), and a
    user's time-varying CoulombSwitching whose vectorised stick intervals equal the per-instant ones."""
    law = torsional_oscillator(0.6).nonlinearities[0].events()
    assert isinstance(law, hbcore.CoulombSwitching) and isinstance(law, hbcore.SwitchingLaw)
    assert law.state_independent and law.stick_interval(0.1, 0.3, 1.0) == pytest.approx((-0.6, 0.6), rel=1e-15)
    assert law.branch(-1, 0.1, 0.2, 0.3, 1.0) == pytest.approx((-0.6, 0.0, 0.0))
    sym = hbcore.Nonlinearity("0.3*sign(v) + 0.2*x", regularize="tanh", eps=1e-2).events()
    assert isinstance(sym, hbcore.SwitchingLaw) and not isinstance(sym, hbcore.CoulombSwitching)
    assert sym.branch(1, 0.5, 0.1, 0.0, 1.0) == pytest.approx((0.4, 0.2, 0.0), rel=1e-15)  # 0.2·0.5 + 0.3, ∂x, ∂v
    assert sym.stick_interval(0.5, 0.0, 1.0) == pytest.approx((-0.2, 0.4), rel=1e-14)  # 0.1 ∓ 0.3
    user = hbcore.CoulombSwitching(lambda t, w: 0.4 + 0.1 * np.cos(w * t), vectorized=True)
    tau = np.linspace(0.0, 2 * np.pi, 7)
    lo, hi = user.stick_intervals(0.0, tau, 1.0)
    np.testing.assert_allclose(hi, 0.4 + 0.1 * np.cos(tau), rtol=1e-15)
    np.testing.assert_allclose(lo, -hi, rtol=1e-15)
    loop = hbcore.SwitchingLaw.stick_intervals(user, 0.0, tau, 1.0)  # the per-instant default
    np.testing.assert_allclose(loop, (lo, hi), rtol=1e-15)
    with pytest.raises(TypeError, match="limit"):
        hbcore.CoulombSwitching(0.3)


def test_switching_argument_other_than_velocity_is_refused():
    law = hbcore.Nonlinearity("sign(x)", regularize="tanh", eps=1e-2)
    with pytest.raises(hbcore.DeclarationError, match="direction velocity"):
        law.events()


# ------------------------------------------------------------------------------ n DOF, stuck orbits
def _driveline(F0, beta):
    from hbcore_coulomb_pwm.friction import ExactCoulomb

    return hbcore.models.driveline_2dof(
        F0=F0, beta=beta, friction=lambda lim, w, k: ExactCoulomb(loads.FourierLoad(lim, kappa=k), direction=w))


@pytest.mark.parametrize("omega, sticks", [(0.5, True), (1.2, False)])
def test_two_dof_driveline_refines_to_the_plugin_ndof_reference(omega, sticks):
    from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof

    F0, beta = 0.3, 0.5
    s = _driveline(F0, beta)
    sol = hbcore.solve(s, omega, hbcore.FourierBasis(25))
    assert sol.success
    ref = solve_periodic_ndof(s, omega, [1.0, -1.0], lambda t: F0 * (1 + beta * np.cos(omega * t)), n_harmonics=25)
    assert ref.success
    r = hbcore.refine(sol)
    assert r.status == "CONVERGED", r.message
    # measured: rms 1.8e-11 / 3.0e-11, coefficients 7e-11 / 1.1e-10, stick fraction 0 / 2.1e-11
    np.testing.assert_allclose(r.orbit.rms, ref.rms, rtol=3e-10)
    assert np.max(np.abs(r.coefficients - hbcore.resample_coefficients(ref.coefficients, ref.basis, r.basis))) < 1e-9
    assert r.stick_fraction[0] == pytest.approx(ref.stick_fraction, abs=2e-10)
    assert (ref.stick_fraction > 0) == sticks
    # the 4x4 monodromy with saltation against finite differences of the period map
    J = _fd_period_map(s, omega, r.orbit.state0)
    r2 = hbcore.refine(sol, rtol=1e-12, atol=1e-13, tol=1e-12)
    assert np.max(np.abs(r2.orbit.monodromy - J)) < 5e-9  # measured 1.4e-10 / 4.8e-10
    if sticks:  # a perturbation off the sliding surface is absorbed: one multiplier is 0
        assert np.min(np.abs(r.multipliers)) < 1e-15  # measured 5e-17


@pytest.mark.parametrize("omega", [0.8, 2.2])
def test_fully_stuck_clutch_is_a_continuum_with_a_defined_member(omega):
    from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof

    F0 = 2.0  # above the lock threshold: the clutch never slips
    s = _driveline(F0, 0.0)
    sol = hbcore.solve(s, omega, hbcore.FourierBasis(25))
    assert sol.success and sol.status == "STUCK_CONTINUUM"
    assert "continuum" in sol.message and "least" in sol.message
    ref = solve_periodic_ndof(s, omega, [1.0, -1.0], lambda t: F0 + 0.0 * t, n_harmonics=25)
    assert ref.success and ref.stick_fraction == 1.0
    c = hbcore.resample_coefficients(ref.coefficients, ref.basis, sol.basis)
    # harmonics k >= 1 are shared by every member; the mean follows the rule (c = 0 admissible)
    assert np.max(np.abs(sol.coefficients[:, 1:] - c[:, 1:])) < 1e-11  # measured 5.9e-13 / 1.2e-12
    assert abs(sol.coefficients[0, 0] - sol.coefficients[1, 0]) < 1e-14  # measured 1.5e-16 / 1.0e-15
    assert np.max(np.abs(sol.residual_norms[-1])) < 1e-8
    r = hbcore.refine(sol)
    assert r.status == "STUCK_CONTINUUM" and r.success
    assert np.max(np.abs(r.coefficients - sol.coefficients)) < 4e-10  # measured 6.4e-12 / 4.0e-11
    mu = np.sort(np.abs(r.multipliers))
    assert mu[-1] == pytest.approx(1.0, abs=1e-13)  # the continuum direction (measured 1.1e-15 / 8e-15)
    assert mu[0] < 1e-15                           # off-surface perturbations are absorbed (1e-16)


def test_fully_stuck_one_dof_member_is_the_least_offset():
    # |Tp sin Ωτ − c| <= F for all τ  <=>  |c| <= F − Tp: the rule picks c = 0 -> θ ≡ 0
    sol = hbcore.solve(torsional_oscillator(1.5), 0.8, hbcore.FourierBasis(10))
    assert sol.status == "STUCK_CONTINUUM"
    assert np.max(np.abs(sol.coefficients)) < 1e-12
    r = hbcore.refine(sol)
    assert r.status == "STUCK_CONTINUUM"
    np.testing.assert_allclose(np.sort(np.abs(r.multipliers)), [0.0, 1.0], atol=1e-15)  # measured 2.2e-16


def test_stuck_member_with_offset_forced_away_from_zero():
    # a constant torque pre-loads the contact: admissible c in [Tc - (F - Tp), ...]; least |c| is
    # F − Tp − Tc below zero, i.e. the end of the interval closest to 0
    from hbcore_coulomb_pwm.friction import ExactCoulomb

    Tc, F = 1.0, 1.5
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 0.3}, "const": Tc}, nonlinearities=[ExactCoulomb(F)])
    sol = hbcore.solve(s, 0.8, hbcore.FourierBasis(10))
    assert sol.status == "STUCK_CONTINUUM", sol.message
    # stick force λ = Tc + 0.3 sin − c, admissible |λ| <= F: c in [Tc + 0.3 − F, Tc − 0.3 + F] = [-0.2, 2.2]
    assert sol.coefficients[0, 0] == pytest.approx(0.0, abs=1e-12)  # measured 0
    s2 = s.replace(forcing={"sin": {1: 0.3}, "const": 2.0})
    sol2 = hbcore.solve(s2, 0.8, hbcore.FourierBasis(10))
    assert sol2.status == "STUCK_CONTINUUM"
    assert sol2.coefficients[0, 0] == pytest.approx(2.0 + 0.3 - F, abs=1e-12)  # measured 0


# ------------------------------------------------------------------------------ stability registry
def test_floquet_on_the_exact_law_goes_through_saltation():
    sol = hbcore.solve(torsional_oscillator(0.6), 1.8, hbcore.FourierBasis(25))
    fl = hbcore.floquet(sol.problem, sol.coefficients, sol.omega)  # default 'hill' cannot: rerouted
    assert fl.method == "saltation"
    r = hbcore.refine(sol)
    np.testing.assert_allclose(fl.multipliers, r.multipliers, atol=1e-12)  # the same computation: measured 0
    assert fl.stable and fl.max_modulus < 1


def test_stability_methods_are_a_plugin_registry():
    reg = hbcore.get_registry("stability_methods")
    assert {"hill", "monodromy", "saltation"} <= set(reg)
    assert reg["saltation"] is hbcore.Saltation
    assert isinstance(hbcore.stability.get_stability_method("saltation"), hbcore.Saltation)


def test_continue_response_with_an_unregistered_method_instance():
    from hbcore.builtin import duffing

    class Hill2(hbcore.Hill):
        name = "hill_custom"  # not in any registry: only the instance knows it

    br = hbcore.continue_response(duffing(), (0.8, 1.6), hbcore.FourierBasis(5), stability=Hill2())
    ref = hbcore.continue_response(duffing(), (0.8, 1.6), hbcore.FourierBasis(5), stability="hill")
    assert br.stability_method == "hill_custom"
    n = br.n_unstable  # used to fail: the name was looked up in the registry
    assert n.shape == (br.n_points,) and n.max() >= 1  # the unstable middle branch of the fold
    assert int(n.max()) == int(ref.n_unstable.max())


# ------------------------------------------------------------------------------ simulate on the orbit layer
def test_simulate_never_calls_an_unstable_orbit_the_steady_state():
    from hbcore.builtin import duffing

    s = duffing(zeta=0.01, k3=0.1, force=0.1)  # c = 0.02, F = 0.1, k3 = 0.1 (the case)
    omega, b = 1.2693, hbcore.FourierBasis(9)
    x0 = np.zeros(b.n_coef)
    x0[2] = 1.5
    mid = hbcore.solve(s, omega, b, x0=x0)  # the middle (unstable) branch of the fold
    hill = hbcore.floquet(mid.problem, mid.coefficients, omega)
    assert mid.success and not hill.stable
    y0 = np.array([mid.displacement([0.0])[0], mid.velocity([0.0])[0]])
    ts = hbcore.simulate(s, omega, x0=y0, transient_periods=0)
    assert ts.status == "UNSTABLE" and not ts.success
    assert "unstable periodic orbit" in ts.message
    # the start's rounding grows by the multiplier 1.297 a period along the unstable orbit:
    # measured 1.0e-13 (cf79047), 1.5e-11 (the small-problem kernel's HB point, 1e-16 apart)
    assert ts.rms == pytest.approx(mid.rms, rel=1e-10)
    assert np.max(np.abs(ts.multipliers)) == pytest.approx(hill.max_modulus, rel=5e-9)  # 1.2967; measured 5.4e-10
    rest = hbcore.simulate(s, omega)  # from rest: the small stable orbit
    assert rest.status == "PERIODIC" and rest.success
    assert rest.rms == pytest.approx(0.116, abs=1e-3)
    assert np.max(np.abs(rest.multipliers)) < 1


def test_simulate_integrates_an_exact_coulomb_element_event_by_event():
    ref = R.solve_periodic(0.5, 0.6)
    ts = hbcore.simulate(torsional_oscillator(0.6), 0.5, method="DOP853")
    assert ts.success and ts.status == "PERIODIC"
    assert ts.rms == pytest.approx(ref.theta_rms, rel=3e-9)  # measured 3.0e-10
    assert np.min(np.abs(ts.multipliers)) < 1e-15  # stick absorbs the off-surface perturbation (1.4e-17)


def test_estimate_error_never_below_two_thirds_of_the_exact_error_on_an_untuned_set():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "calibrate_refine_accuracy.py"
    spec = importlib.util.spec_from_file_location("calibrate_refine_accuracy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = mod.study(quick=True, log=lambda *a: None)  # 36 (case, Nh) points, none of the tuning set
    ratios = np.array([r["ratio"] for r in rows])
    assert ratios.size >= 30
    assert ratios.min() >= 2 / 3, sorted(rows, key=lambda r: r["ratio"])[0]


def test_refine_a_frequency_response_serially_and_on_an_executor():
    from concurrent.futures import ThreadPoolExecutor

    omegas = np.array([0.5, 1.0, 1.5])
    fr = hbcore.frequency_response(torsional_oscillator(R.pwm_load(0.6, 0.8)), omegas, hbcore.FourierBasis(15),
                                   x0=np.zeros(31))
    serial = hbcore.refine(fr)
    with ThreadPoolExecutor(2) as ex:
        parallel = hbcore.refine(fr, executor=ex)
    assert [r.omega for r in serial] == list(omegas)
    for a, b, om in zip(serial, parallel, omegas):
        assert a.success and b.success
        np.testing.assert_allclose(a.coefficients, b.coefficients, atol=1e-12)
        # measured 1.2e-13 .. 5.5e-11
        assert a.orbit.rms[0] == pytest.approx(R.solve_periodic(om, R.pwm_load(0.6, 0.8)).theta_rms, rel=5e-10)
