"""hbcore.linear_response: the harmonic transfer function of a periodic steady state (issue 25).

References independent of the code under test: the receptance closed form of a linear
time-invariant system; time-domain probe injection (scipy solve_ivp of the linearised equation,
written out here, with the complex probe e^{iΩ_p τ} as a cosine and a sine run, lock-in
demodulation over whole periods after the transient has decayed); and, for an exact friction
orbit, an event-driven integration of the nonlinear stick-slip oscillator of this file with a
tiny probe force.
"""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore.analysis.linear_response import LinearResponse

SIDEBANDS = range(-2, 3)


# ------------------------------------------------------------------ the time-domain reference
def _injected(stiffness, damping, probes, omega, *, transient, average, rtol=1e-11, samples=128):
    """``H_k`` (P, 5) of ``x'' + c x' + k(τ) x = e^{iΩ_p τ}`` by injection: every probe's cosine
    and sine runs are columns of one solve_ivp; after ``transient`` periods the demodulated
    response ``e^{−i(Ω_p + kω)τ} z(τ)`` is averaged over ``average`` whole periods."""
    P = probes.size
    T = 2 * np.pi / omega

    def rhs(t, y):
        x, v = y[: 2 * P], y[2 * P:]
        f = np.concatenate([np.cos(probes * t), np.sin(probes * t)])
        return np.concatenate([v, f - damping * v - stiffness(t) * x])

    t_avg = T * (transient + np.arange(average * samples) / samples)
    sol = solve_ivp(rhs, (0.0, t_avg[-1]), np.zeros(4 * P), method="DOP853", rtol=rtol, atol=1e-13, t_eval=t_avg)
    assert sol.success, sol.message
    z = sol.y[:P] + 1j * sol.y[P:2 * P]  # the response to e^{iΩ_p τ}: (P, samples)
    return np.stack([np.mean(np.exp(-1j * np.outer(probes + k * omega, np.ones_like(t_avg)) * t_avg) * z, axis=1)
                     for k in SIDEBANDS], axis=1)


def _hill(resp):
    return np.stack([resp.transfer(k) for k in SIDEBANDS], axis=1)


def _relative(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ------------------------------------------------------------------ linear time-invariant: the receptance
def test_lti_transfer_is_the_receptance_and_the_sidebands_vanish():
    M = np.diag([1.0, 2.0])
    C = np.array([[0.3, -0.1], [-0.1, 0.2]])
    K = np.array([[3.0, -1.0], [-1.0, 2.0]])
    system = hbcore.System(M, C, K, forcing={"cos": {1: [0.5, 0.0]}})
    sol = hbcore.solve(system, 1.1, hbcore.FourierBasis(3))
    probes = np.linspace(0.05, 3.0, 40)
    for inp in (0, 1):
        resp = hbcore.linear_response(sol, probes, input=inp, output=1 - inp)
        assert isinstance(resp, LinearResponse) and resp.success and resp.method == "hill"
        G = np.linalg.inv(K[None] - probes[:, None, None] ** 2 * M + 1j * probes[:, None, None] * C)
        for out in (0, 1):
            # measured 2.5e-15 (relative to the largest entry)
            assert _relative(resp.transfer(0, out), G[:, out, inp]) < 2e-14
            for k in (-2, -1, 1, 2, 3):
                assert np.max(np.abs(resp.transfer(k, out))) < 1e-15
        np.testing.assert_array_equal(resp.transfer(0), resp.transfer(0, 1 - inp))  # `output` is the default DOF


def test_an_element_with_memory_enters_with_its_state():
    """A Maxwell element (spring k in series with a dashpot c) is linear with memory: its
    receptance has the complex stiffness k·iΩc/(k + iΩc); Hill condenses the element's state
    into the pencil, the exact path integrates it as a state of the flow."""
    maxwell = pytest.importorskip("hbcore_contact.maxwell")
    k, c = 0.5, 0.3
    system = hbcore.System(1.0, 0.02, 1.0, forcing={"cos": {1: 0.1}}, nonlinearities=[maxwell.Maxwell(k, c)])
    sol = hbcore.solve(system, 1.2, hbcore.FourierBasis(3))
    probes = np.linspace(0.1, 3.0, 20) + 0.013
    G = 1.0 / (1.0 - probes**2 + 0.02j * probes + k * 1j * probes * c / (k + 1j * probes * c))
    hill = hbcore.linear_response(sol, probes)
    exact = hbcore.linear_response(hbcore.refine(sol), probes)
    assert exact.method == "saltation"
    assert _relative(hill.transfer(0), G) < 2e-15  # measured 2.4e-16
    assert _relative(exact.transfer(0), G) < 2e-12  # measured 1.8e-13 (Magnus, 1024 steps)
    for resp in (hill, exact):
        assert max(np.max(np.abs(resp.transfer(j))) for j in (-2, -1, 1, 2)) < 2e-14


def test_a_stuck_jenkins_slider_is_a_spring_for_the_exact_path_and_refused_by_hill():
    """A Jenkins element (spring kt, slider Fs) that never slips: the exact orbit's linearisation
    is the oscillator with the spring kt added; harmonic balance's periodic tangent of the element
    leaves the stuck slider's offset free (right for stability, wrong for a probe): refused."""
    jenkins = pytest.importorskip("hbcore_contact.jenkins")
    kt = 2.0
    system = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.6}}, nonlinearities=[jenkins.Jenkins(kt, 1.0)])
    sol = hbcore.solve(system, 1.2, hbcore.FourierBasis(15))
    exact = hbcore.refine(sol)
    assert exact.status == "STUCK_CONTINUUM"
    probes = np.linspace(0.1, 3.0, 8) + 0.013
    resp = hbcore.linear_response(exact, probes)
    G = 1.0 / (1.0 + kt - probes**2 + 0.05j * probes)
    assert resp.method == "saltation" and _relative(resp.transfer(0), G) < 5e-13  # measured 6.5e-14
    assert np.max(np.abs(resp.transfer(1))) < 1e-14
    with pytest.raises(hbcore.errors.ArgumentError, match=r"nonlinearities\[0\] \(<Jenkins.*periodic perturbations only"):
        hbcore.linear_response(sol, probes)


def test_a_balance_force_law_is_sent_to_refine():
    pwm = pytest.importorskip("hbcore_coulomb_pwm.model")
    load = pwm.make_load("pwm_exact", Q=0.6, alpha=0.5)
    sol = hbcore.solve(pwm.torsional_oscillator(load), 0.45, hbcore.FourierBasis(10))
    with pytest.raises(hbcore.errors.ArgumentError, match=r"balance force .* refine the solution"):
        hbcore.linear_response(sol, [0.5])


# ------------------------------------------------------------------ a damped Mathieu oscillator
MATHIEU_OMEGA = 1.3


def _mathieu(forced=True):
    law = hbcore.Nonlinearity("0.4*x*cos(phi)")  # k(τ) = 1 + 0.4 cos Ωτ
    forcing = {"cos": {1: 0.3}} if forced else {}
    return hbcore.System(1.0, 0.2, 1.0, forcing=forcing, nonlinearities=[law])


def _mathieu_case(probes, forced=True):
    sol = hbcore.solve(_mathieu(forced), MATHIEU_OMEGA, hbcore.FourierBasis(16))
    assert sol.success
    resp = hbcore.linear_response(sol, probes)
    # Floquet multipliers |μ| = 0.617 per period: 40 periods take the transient to 1e-8
    ref = _injected(lambda t: 1.0 + 0.4 * np.cos(MATHIEU_OMEGA * t), 0.2, probes, MATHIEU_OMEGA,
                    transient=40, average=4)
    return resp, ref


@pytest.mark.parametrize("forced", [True, False])
def test_mathieu_transfer_equals_time_domain_injection(forced):
    probes = np.linspace(0.05, 3.0, 10) + 0.0123  # none a harmonic of Ω = 1.3
    resp, ref = _mathieu_case(probes, forced)
    assert resp.success and resp.spectra.shape == (10, 1, 33)
    # measured 1.7e-9 relative to max|H| = 4.1 (sidebands k = −2..2; the reference's transient)
    assert _relative(_hill(resp), ref) < 1e-8
    assert np.max(np.abs(ref[:, [0, 1, 3, 4]])) > 0.05  # the sidebands are there to be compared


@pytest.mark.slow
def test_mathieu_transfer_equals_injection_at_a_hundred_probes():
    probes = np.linspace(0.05, 4.0, 100) + 0.00731
    resp, ref = _mathieu_case(probes)
    assert _relative(_hill(resp), ref) < 1e-8  # measured 1.8e-9


# ------------------------------------------------------------------ a forced Duffing steady state
def _duffing_case(probes):
    law = hbcore.Nonlinearity("0.5*x**3")
    system = hbcore.System(1.0, 0.2, 1.0, forcing={"cos": {1: 0.5}}, nonlinearities=[law])
    omega = 1.4
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(15))
    assert sol.success
    fl = hbcore.floquet(sol.problem, sol.coefficients, omega)
    assert fl.stable
    resp = hbcore.linear_response(sol, probes, sidebands=SIDEBANDS)

    def stiffness(t):  # 1 + 3·0.5·x*(τ)² along the orbit
        x = np.asarray(sol.displacement(np.atleast_1d(np.mod(t, sol.period)))).ravel()[0]
        return 1.0 + 1.5 * x**2

    ref = _injected(stiffness, 0.2, probes, omega, transient=50, average=4)
    return resp, ref


def test_duffing_transfer_equals_time_domain_injection():
    probes = np.linspace(0.1, 3.0, 10) + 0.0171
    resp, ref = _duffing_case(probes)
    assert _relative(_hill(resp), ref) < 5e-10  # measured 8.2e-11 relative to max|H| = 4.4
    # x*² holds the even harmonics only (an odd orbit): the orbit mixes in sidebands ±2, not ±1
    assert np.max(np.abs(ref[:, 0])) > 0.2
    assert np.max(np.abs(resp.transfer(1))) + np.max(np.abs(resp.transfer(-1))) < 1e-12


@pytest.mark.slow
def test_duffing_transfer_equals_injection_at_a_hundred_probes():
    probes = np.linspace(0.05, 4.0, 100) + 0.00317
    resp, ref = _duffing_case(probes)
    assert _relative(_hill(resp), ref) < 5e-10  # measured 8.3e-11


# ------------------------------------------------------------------ a limit cycle (van der Pol)
def test_limit_cycle_transfer_equals_injection_with_the_phase_mode_fitted():
    """x'' − μ(1 − x²)x' + x = 0, μ = 1: the linearisation has the neutral mode x*'(τ) (the
    multiplier 1), which a time-domain injection keeps for ever; the reference fits it together
    with the sidebands (least squares over the window), so the comparison is exact."""
    mu = 1.0
    system = hbcore.System(1.0, -mu, 1.0, nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": mu})])
    sol = hbcore.limit_cycle(system, 1.0, hbcore.FourierBasis(40), amplitude=2.0)
    assert sol.success
    w, T = sol.omega, sol.period
    probes = np.array([0.3, 0.77, 1.5, 2.2])
    resp = hbcore.linear_response(sol, probes)
    assert resp.fundamental == pytest.approx(w, rel=1e-15)
    b = sol.basis
    coef = np.asarray(sol.coefficients)[0]
    dcoef = w * b.differentiate(coef)
    P = probes.size

    def rhs(t, y):
        x, v = y[: 2 * P], y[2 * P:]
        X, V = b.evaluate(np.stack([coef, dcoef]), [w * t])[:, 0]
        f = np.concatenate([np.cos(probes * t), np.sin(probes * t)])
        return np.concatenate([v, f - mu * (X**2 - 1) * v - (1 + 2 * mu * X * V) * x])

    tau = T * (20 + np.arange(4 * 64) / 64)
    out = solve_ivp(rhs, (0.0, tau[-1]), np.zeros(4 * P), method="DOP853", rtol=1e-11, atol=1e-13, t_eval=tau)
    z = out.y[:P] + 1j * out.y[P:2 * P]
    phase_mode = b.evaluate(dcoef, w * tau)
    K = 25
    worst = 0.0
    for i, wp in enumerate(probes):
        A = np.column_stack([phase_mode] + [np.exp(1j * (wp + k * w) * tau) for k in range(-K, K + 1)])
        fit = np.linalg.lstsq(A, z[i], rcond=None)[0][1:]
        ref = np.array([fit[K + k] for k in SIDEBANDS])
        got = np.array([resp.transfer(k)[i] for k in SIDEBANDS])
        worst = max(worst, float(np.max(np.abs(got - ref)) / np.max(np.abs(ref))))
    assert worst < 1e-9, worst  # measured 1.5e-10: the reference's transient after 20 periods (1.3e-11 after 30)
    # odd orbit: x*² and x*x*' hold even harmonics only, so the odd sidebands vanish
    assert np.max(np.abs(resp.transfer(1))) < 1e-11 and np.max(np.abs(resp.transfer(2))) > 0.05


# ------------------------------------------------------------------ exact orbits: saltation
def test_exact_path_equals_hill_on_a_smooth_orbit():
    probes = np.linspace(0.05, 3.0, 12) + 0.0123
    sol = hbcore.solve(_mathieu(), MATHIEU_OMEGA, hbcore.FourierBasis(16))
    ref = hbcore.refine(sol)
    exact = hbcore.linear_response(ref, probes)
    assert exact.method == "saltation" and exact.success and exact.n_steps >= 1024 and exact.n_fev > 0
    hill = hbcore.linear_response(ref, probes, method="hill")
    assert _relative(_hill(exact), _hill(hill)) < 1e-11  # measured 2e-12: two discretisations agree


def test_a_subharmonic_orbit_has_its_sidebands_at_multiples_of_omega_over_nu():
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.3}}, nonlinearities=[hbcore.Nonlinearity("0.4*x*cos(phi)")])
    sol = hbcore.solve(system, 2.2, hbcore.FourierBasis(8, subharmonic=2))  # T = 2π·2/Ω
    probes = np.array([0.37, 0.8])
    hill = hbcore.linear_response(sol, probes)
    assert hill.fundamental == pytest.approx(1.1, rel=1e-15) and hill.n_harmonics == 16
    np.testing.assert_allclose(hill.frequencies(1), probes + 1.1, rtol=1e-15)
    exact = hbcore.linear_response(hbcore.refine(sol), probes)
    assert _relative(exact.spectra, hill.spectra) < 5e-10  # measured 4e-11 (both paths on T = 4π/Ω)
    with pytest.raises(hbcore.errors.ArgumentError, match=r"= 1.1 is harmonic 1 of the orbit"):
        hbcore.linear_response(sol, [1.1])  # Ω/ν: a harmonic of the response period


def test_exact_path_equals_hill_on_every_dof_of_a_two_dof_orbit():
    M = np.diag([1.0, 0.5])
    K = np.array([[2.0, -1.0], [-1.0, 1.5]])
    law = hbcore.Nonlinearity("0.3*x**3", direction=[1.0, -1.0])  # a cubic spring between the masses
    system = hbcore.System(M, 0.05 * K + 0.02 * M, K, forcing={"cos": {1: [0.2, 0.0]}}, nonlinearities=[law])
    sol = hbcore.solve(system, 1.1, hbcore.FourierBasis(15))
    probes = np.linspace(0.1, 3.0, 10) + 0.0123
    hill = hbcore.linear_response(sol, probes, input=1, output=0)
    exact = hbcore.linear_response(hbcore.refine(sol), probes, input=1, output=0)
    assert exact.spectra.shape == hill.spectra.shape == (10, 2, 31)
    assert _relative(exact.spectra, hill.spectra) < 1e-12  # measured 8.9e-14, both DOFs, k = -15..15
    assert np.max(np.abs(hill.transfer(-2, 1))) > 5e-4  # the cubic spring mixes in sidebands ±2


def test_the_exact_path_in_chunks_of_probes_is_the_same(monkeypatch):
    from hbcore.orbit import bloch

    exact = hbcore.refine(hbcore.solve(_friction_system(), 0.5, hbcore.FourierBasis(15, n_samples=512)))
    probes = np.linspace(0.1, 2.0, 7) + 0.0123
    whole = hbcore.linear_response(exact, probes)
    monkeypatch.setattr(bloch, "_BATCH_FLOATS", 5000)  # one probe a chunk
    parts = hbcore.linear_response(exact, probes)
    assert _relative(parts.spectra, whole.spectra) < 3e-15  # measured 3e-16: the same arithmetic, other batches


# ------------------------------------------------------------------ exact friction orbit vs event-driven injection
FRICTION = dict(c=0.1, r=0.5, F=1.0)


def _friction_system():
    law = hbcore.Nonlinearity("r*sign(v)", params={"r": FRICTION["r"]}, regularize="tanh", eps=1e-2)
    return hbcore.System(1.0, FRICTION["c"], 1.0, forcing={"cos": {1: FRICTION["F"]}}, nonlinearities=[law])


def _nonlinear_injection(resp, omega, tau, run, amplitude, eps=1e-6):
    """Largest relative gap of ``resp``'s ``H_k`` to the lock-in of the nonlinear runs
    ``run(force)`` (``x`` at ``tau``) with the probes ``ε cos``, ``ε sin`` added to ``F cos Ωτ``."""
    def with_probe(extra):
        return run(lambda t: amplitude * np.cos(omega * t) + extra(t))

    x0 = with_probe(lambda t: 0.0)
    worst = 0.0
    for i, wp in enumerate(resp.probe_omegas):
        z = (with_probe(lambda t: eps * np.cos(wp * t)) - x0 + 1j * (with_probe(lambda t: eps * np.sin(wp * t)) - x0)) / eps
        ref = np.array([np.mean(np.exp(-1j * (wp + k * omega) * tau) * z) for k in SIDEBANDS])
        got = np.array([resp.transfer(k)[i] for k in SIDEBANDS])
        worst = max(worst, float(np.max(np.abs(got - ref)) / np.max(np.abs(ref))))
    return worst


def _stick_slip(force, y0, t_end, samples):
    """``x'' + c x' + x + r sgn(x') = force(τ)`` (Coulomb, stick while ``|force − x| <= r``),
    event by event with solve_ivp; ``x`` at the times ``samples``."""
    c, r = FRICTION["c"], FRICTION["r"]
    t, (x, v) = 0.0, y0
    net = force(0.0) - x
    mode = np.sign(v) if abs(v) > 1e-12 else (0 if abs(net) <= r else np.sign(net))
    out = np.empty(samples.size)
    while t < t_end:
        if mode == 0:
            def rhs(t, y):
                return [0.0, 0.0]

            events = [lambda t, y: force(t) - y[0] - r, lambda t, y: force(t) - y[0] + r]
            events[0].direction, events[1].direction = 1, -1
            max_step = 0.05  # the exit margin is smooth in τ: sampled ~250 times a period
        else:
            def rhs(t, y, s=mode):
                return [y[1], force(t) - c * y[1] - y[0] - s * r]

            events = [lambda t, y: y[1]]
            events[0].direction = -mode
            max_step = np.inf
        for e in events:
            e.terminal = True
        sol = solve_ivp(rhs, (t, t_end), [x, v], method="DOP853", rtol=1e-12, atol=1e-14, events=events,
                        dense_output=True, max_step=max_step)
        t1 = sol.t[-1]
        sel = (samples >= t) & (samples <= t1)
        if sel.any():
            out[sel] = sol.sol(samples[sel])[0]
        t, (x, v) = t1, sol.y[:, -1]
        if sol.status == 1:
            if mode == 0:
                mode = 1 if sol.t_events[0].size else -1
            else:
                v = 0.0
                net = force(t) - x
                mode = 0 if abs(net) <= r else np.sign(net)
    return out


@pytest.mark.parametrize("omega", [0.5, pytest.param(0.7, marks=pytest.mark.slow)])  # stick-slip (19% stick), slip
def test_exact_friction_orbit_transfer_equals_event_driven_injection(omega):
    sol = hbcore.solve(_friction_system(), omega, hbcore.FourierBasis(15, n_samples=512))
    exact = hbcore.refine(sol)
    assert exact.success
    probes = np.array([0.31, 1.77])
    resp = hbcore.linear_response(exact, probes)
    assert resp.method == "saltation" and resp.success
    tau = 2 * np.pi / omega * (8 + np.arange(2048) / 2048)  # multipliers <= 0.12: transient < 1e-7
    worst = _nonlinear_injection(resp, omega, tau, lambda force: _stick_slip(force, exact.orbit.state0, tau[-1], tau),
                                 FRICTION["F"])
    # measured 6.0e-7 (Ω = 0.5, stick-slip) and 1.4e-7 (Ω = 0.7) relative to max|H|: the reference's
    # own error (probe ε = 1e-6: its second-order effect; δx's kinks at the stick entries sampled
    # 2048 times a period); the issue asks for 1e-4
    assert worst < 5e-6, worst


# ------------------------------------------------------------------ results: table, CSV, plot, repr
def test_table_csv_and_plot(tmp_path):
    sol = hbcore.solve(_mathieu(), MATHIEU_OMEGA, hbcore.FourierBasis(8))
    probes = np.array([0.4, 0.9, 2.1])
    resp = hbcore.linear_response(sol, probes, sidebands=(-1, 0, 1))
    rows = resp.table()
    assert [r["probe_omega"] for r in rows] == list(probes)
    assert list(rows[0]) == ["probe_omega"] + [f"{p}_k{k:+d}" for k in (-1, 0, 1) for p in ("abs", "re", "im")]
    assert rows[1]["abs_k-1"] == pytest.approx(abs(resp.transfer(-1)[1]), rel=1e-15)
    assert rows[2]["re_k+1"] == resp.transfer(1)[2].real and rows[2]["im_k+0"] == resp.transfer(0)[2].imag
    np.testing.assert_allclose(resp.frequencies(-1), probes - MATHIEU_OMEGA)
    path = resp.to_csv(tmp_path / "htf.csv")
    lines = path.read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith("probe_omega,abs_k-1")
    assert float(lines[2].split(",")[1]) == pytest.approx(abs(resp.transfer(-1)[1]), rel=1e-12)
    ax = resp.plot()
    assert len(ax.get_lines()) == 3
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), np.abs(resp.transfer(0)))
    assert "LinearResponse (hill) OK: 3 probes" in repr(resp)
    assert resp.n_solves == 3 and resp.time > 0 and resp.status == "OK"
    with pytest.raises(dataclasses.FrozenInstanceError):
        resp.status = "FAILED"


def test_a_probe_on_a_floquet_exponent_is_reported_not_hidden():
    # undamped LTI: the pencil is singular at Ω_p = 1 (s = ±i is a Floquet exponent)
    sol = hbcore.solve(hbcore.System(1.0, 0.0, 1.0, forcing={"cos": {1: 0.1}}), 0.7, hbcore.FourierBasis(2))
    resp = hbcore.linear_response(sol, [0.5, 1.0])
    assert resp.status == "PARTIAL" and not resp.success and "Ω_p = 1" in resp.message
    assert resp.transfer(0)[0] == pytest.approx(1 / 0.75, rel=1e-14) and np.isnan(resp.transfer(0)[1])


# ------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def mathieu_solution():
    return hbcore.solve(_mathieu(), MATHIEU_OMEGA, hbcore.FourierBasis(4))


@pytest.mark.parametrize("kwargs, match", [
    (dict(probe_omegas=[0.5, 2.6]), r"`probe_omegas\[1\]` = 2.6 is harmonic 2 of the orbit .*ω = 2π/T = 1.3"),
    (dict(probe_omegas=[1.3 * (1 + 1e-12)]), r"harmonic 1 of the orbit"),
    (dict(probe_omegas=[0.5, np.nan]), r"`probe_omegas` must contain only finite values"),
    (dict(probe_omegas=[0.0, 0.5]), r"`probe_omegas` must be > 0"),
    (dict(probe_omegas=[]), r"at least one frequency"),
    (dict(probe_omegas=[0.5], input=1), r"`input` must be a DOF index in \[0, 0\] \(the system has 1 DOFs\), got 1"),
    (dict(probe_omegas=[0.5], output=-1), r"`output` must be a DOF index"),
    (dict(probe_omegas=[0.5], sidebands=(0, 5)), r"`sidebands` must be integers in \[-4, 4\]"),
    (dict(probe_omegas=[0.5], method="magic"), r"`method` must be one of \['hill', 'saltation'\], got 'magic'"),
    (dict(probe_omegas=[0.5], method="saltation"), r"needs a refined solution"),
])
def test_bad_input_is_refused_clearly(mathieu_solution, kwargs, match):
    with pytest.raises(hbcore.errors.ArgumentError, match=match):
        hbcore.linear_response(mathieu_solution, **kwargs)


def test_an_unconverged_solution_and_a_non_solution_are_refused(mathieu_solution):
    failed = dataclasses.replace(mathieu_solution, success=False, status="MAX_ITER", message="no convergence")
    with pytest.raises(hbcore.errors.ArgumentError, match=r"`solution` did not converge \(status MAX_ITER"):
        hbcore.linear_response(failed, [0.5])
    with pytest.raises(hbcore.errors.ArgumentTypeError, match=r"`solution` must be an hbcore.Solution"):
        hbcore.linear_response(mathieu_solution.coefficients, [0.5])
    resp = hbcore.linear_response(mathieu_solution, [0.5])
    with pytest.raises(hbcore.errors.ArgumentError, match=r"`k` must be an integer sideband in \[-4, 4\]"):
        resp.transfer(5)


# ------------------------------------------------------------------ a slipping Jenkins element: guards and resets
JENKINS = dict(c=0.3, kt=2.0, Fs=0.3, F=0.8)


def _jenkins_run(force, y0, t_end, samples):
    """``x'' + c x' + x + kt(x − y) = force(τ)``, slider ``y`` stuck while ``|kt(x − y)| < Fs``,
    dragged (``y' = x'``) at the limit until ``x'`` reverses: event by event; ``x`` at ``samples``."""
    c, kt, Fs = JENKINS["c"], JENKINS["kt"], JENKINS["Fs"]
    t, state = 0.0, np.array(y0, dtype=float)
    f = kt * (state[0] - state[2])
    mode = int(np.sign(f)) if abs(f) >= Fs * (1 - 1e-10) and np.sign(f) * state[1] > 0 else 0
    out = np.empty(samples.size)
    while t < t_end:
        if mode == 0:
            def rhs(t, z):
                return [z[1], force(t) - c * z[1] - z[0] - kt * (z[0] - z[2]), 0.0]

            events = [lambda t, z: Fs - kt * (z[0] - z[2]), lambda t, z: Fs + kt * (z[0] - z[2])]
        else:
            def rhs(t, z, s=mode):
                return [z[1], force(t) - c * z[1] - z[0] - s * Fs, z[1]]

            events = [lambda t, z, s=mode: s * z[1]]
        for e in events:
            e.terminal, e.direction = True, -1
        sol = solve_ivp(rhs, (t, t_end), state, method="DOP853", rtol=1e-12, atol=1e-14, events=events,
                        dense_output=True)
        sel = (samples >= t) & (samples <= sol.t[-1])
        if sel.any():
            out[sel] = sol.sol(samples[sel])[0]
        t, state = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:
            if mode == 0:
                mode = 1 if sol.t_events[0].size else -1
            else:  # reversal: the slider sticks where the force is at the limit
                state[2] = state[0] - mode * Fs / kt
                mode = 0
    return out


def test_exact_jenkins_orbit_transfer_equals_event_driven_injection():
    jenkins = pytest.importorskip("hbcore_contact.jenkins")
    omega = 1.2
    system = hbcore.System(1.0, JENKINS["c"], 1.0, forcing={"cos": {1: JENKINS["F"]}},
                           nonlinearities=[jenkins.Jenkins(JENKINS["kt"], JENKINS["Fs"])])
    exact = hbcore.refine(hbcore.solve(system, omega, hbcore.FourierBasis(15)))
    assert exact.success and {e["kind"] for e in exact.events} >= {"stick", "stick_exit"}
    probes = np.array([0.41, 1.93])
    resp = hbcore.linear_response(exact, probes)
    tau = 2 * np.pi / omega * (15 + np.arange(2048) / 2048)  # multipliers 0.29: the transient is below 1e-8
    worst = _nonlinear_injection(resp, omega, tau, lambda force: _jenkins_run(force, exact.orbit.state0, tau[-1], tau),
                                 JENKINS["F"])
    # measured 1.9e-6 relative to max|H| (the slider sticks and slips twice a period: guards, the
    # reset at each reversal and their saltation matrices; the reference's ε = 1e-6 bounds it)
    assert worst < 2e-5, worst
