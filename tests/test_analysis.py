"""Closed-form and time-domain checks of solve / frequency_response / simulate."""

import numpy as np
import pytest

import hbcore


def _linear_closed_form(m, c, k, omega_f, amp_sin, amp_cos):
    """Steady response (sin, cos) coefficients of m x'' + c x' + k x = A sin wt + B cos wt."""
    z = k - m * omega_f**2 + 1j * c * omega_f
    X = (amp_cos - 1j * amp_sin) / z  # complex amplitude of e^{iwt}
    return -X.imag, X.real


@pytest.mark.parametrize("nu", [1, 2])
def test_linear_frequency_response_closed_form(nu):
    m, c, k = 1.3, 0.07, 2.1
    forcing = {"sin": {1: 0.8, 2: 0.1}, "cos": {1: -0.3}, "const": 0.25}
    if nu == 2:
        forcing["cos"][0.5] = 0.45
        forcing["sin"][1.5] = -0.2
    s = hbcore.System(m, c, k, forcing=forcing)
    basis = hbcore.FourierBasis(3, subharmonic=nu)
    omegas = np.linspace(0.2, 2.5, 40)
    fr = hbcore.frequency_response(s, omegas, basis)
    assert fr.success
    for i, om in enumerate(omegas):
        expect = np.zeros(basis.n_coef)
        expect[0] = 0.25 / k
        for order in set(forcing["sin"]) | set(forcing["cos"]):
            n = int(round(order * nu))
            sn, cs = _linear_closed_form(m, c, k, order * om, forcing["sin"].get(order, 0.0),
                                         forcing["cos"].get(order, 0.0))
            expect[2 * n - 1] += sn
            expect[2 * n] += cs
        np.testing.assert_allclose(fr.coefficients[i, 0], expect, rtol=0, atol=1e-12)
    # amplitudes and rms are consistent with the coefficients
    a1 = np.hypot(fr.coefficients[:, 0, 2 * nu - 1], fr.coefficients[:, 0, 2 * nu])
    np.testing.assert_allclose(fr.amplitudes[:, nu], a1, rtol=1e-14)


def test_duffing_single_term_matches_closed_form():
    c, gamma, F = 0.05, 0.1, 0.18
    s = hbcore.System(1.0, c, 1.0, forcing={"cos": {1: F}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    basis = hbcore.FourierBasis(1)
    # non-folded parts of the curve (below and above the fold region)
    omegas = np.concatenate([np.linspace(0.3, 0.95, 14), np.linspace(1.7, 2.6, 10)])
    for part in (omegas[:14], omegas[14:][::-1]):
        fr = hbcore.frequency_response(s, part, basis, newton=hbcore.Newton(ftol=1e-14))
        assert fr.success
        A = fr.amplitudes[:, 1]
        # single-term HB: [(1 - Ω²)A + ¾γA³]² + (cΩA)² = F²
        residual = ((1 - part**2) * A + 0.75 * gamma * A**3) ** 2 + (c * part * A) ** 2 - F**2
        assert np.abs(residual).max() < 1e-12


def test_duffing_many_harmonics_match_time_integration():
    s = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    basis = hbcore.FourierBasis(9)
    for om in (0.6, 0.9, 2.0):
        sol = hbcore.solve(s, om, basis)
        sim = hbcore.simulate(s, om, n_harmonics=9)
        assert sol.success and sim.success
        assert sol.rms == pytest.approx(sim.rms, rel=1e-8)
        np.testing.assert_allclose(sol.coefficients, sim.coefficients, rtol=0, atol=3e-10)  # measured 2.9e-11
    # a smooth law converges exponentially in Nh (strong Duffing near its 1/3 superharmonic)
    strong = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[hbcore.Nonlinearity("x**3")])
    tight = hbcore.Newton(ftol=1e-14)
    ref = hbcore.solve(strong, 0.4, hbcore.FourierBasis(25), newton=tight).coefficients[0, :3]
    errs = np.array([np.abs(hbcore.solve(strong, 0.4, hbcore.FourierBasis(n), newton=tight).coefficients[0, :3] - ref).max()
                     for n in (1, 3, 5, 7)])
    ratios = errs[:-1] / errs[1:]
    assert np.all(ratios > 4) and ratios[-1] > ratios[0]  # geometric, and faster than any power
    assert errs[-1] < 1e-3 * errs[0]


@pytest.mark.parametrize("c,peak_exact", [(0.0, 2.626105), (0.1, 2.346872)])
def test_coulomb_constant_load_converges_to_den_hartog(c, peak_exact):
    """x'' + c x' + x + 0.3 sgn(x') = cos Ωt at Ω = 0.8 (continuous slip, Den Hartog 1930)."""
    errors = []
    nhs = np.array([20, 40, 80, 160])
    for nh in nhs:
        fric = hbcore.Nonlinearity.product(v="sign(v)", q="0.3", regularize="tanh", eps=1e-4)
        s = hbcore.System(1.0, c, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[fric])
        sol = hbcore.solve(s, 0.8, hbcore.FourierBasis(int(nh), n_samples=int(32 * nh)))
        assert sol.success
        tau = np.linspace(0, sol.period, 40001)
        errors.append(abs(np.abs(sol.displacement(tau)).max() - peak_exact))
    errors = np.array(errors)
    order = -np.polyfit(np.log(nhs), np.log(errors), 1)[0]
    # Coulomb friction: kinks in the velocity -> only algebraic, first-order convergence
    assert 0.7 < order < 1.6, (order, errors)
    assert errors[-1] < 1e-3 * peak_exact
    # the signed peak error oscillates, but stays inside a first-order envelope C/Nh
    assert np.all(errors < 0.25 / nhs)


def test_time_varying_friction_fig2_agrees_with_time_integration():
    d = [0.6, 0.2, 0.1, 0.3, -0.4]
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q=d, params={"eps": 0.02})
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])
    for om in (0.5, 1.0):
        sim = hbcore.simulate(s, om)
        errs = []
        for nh in (25, 50, 100):
            sol = hbcore.solve(s, om, hbcore.FourierBasis(nh, n_samples=16 * nh))
            assert sol.success
            errs.append(abs(sol.rms - sim.rms) / sim.rms)
        # truncation-limited: the error falls with Nh and is below 0.1 % at Nh = 50
        assert errs[2] < errs[0]
        assert errs[1] < 1e-3, errs


def test_sweep_reports_failure_instead_of_answer():
    """With one Newton step allowed, hard points must come back flagged, never as converged."""
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-3})
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])
    fr = hbcore.frequency_response(s, np.linspace(0.3, 0.6, 4), hbcore.FourierBasis(20),
                                   newton=hbcore.Newton(max_iter=1))
    assert not fr.success
    assert "did not converge" in fr.message
    bad = ~fr.converged
    assert np.all(fr.residual[bad] > 1e-10)
    assert all(st != "CONVERGED" for st, b in zip(fr.status, bad) if b)
    with pytest.raises(hbcore.ConvergenceError):
        hbcore.frequency_response(s, [0.4], hbcore.FourierBasis(20), newton=hbcore.Newton(max_iter=1), throw=True)


def test_newton_history_shows_quadratic_convergence_on_smooth_law():
    s = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    sol = hbcore.solve(s, 2.0, hbcore.FourierBasis(5), newton=hbcore.Newton(ftol=1e-14, line_search=False))
    r = sol.residual_norms
    assert sol.success
    # once in the basin, ‖R_{k+1}‖ <= C ‖R_k‖² with a modest C
    k = np.nonzero(r < 1e-2)[0][0]
    for i in range(k, len(r) - 1):
        if r[i + 1] > 1e-13:
            assert r[i + 1] < 10 * r[i] ** 2


def test_rms_conventions_and_helpers():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}, "const": 0.5})
    sol = hbcore.solve(s, 0.7, hbcore.FourierBasis(2))
    tau, x, v = sol.time_series(4096)
    assert sol.rms == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)
    assert sol.rms_ac == pytest.approx(np.std(x), rel=1e-12)
    assert sol.mean == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(np.gradient(x, tau)[5:-5], v[5:-5], rtol=0, atol=5e-6)  # measured 5.3e-7 (central differences)


def test_dissipated_energy_balances_input_power():
    """Eq. (13): friction + viscous dissipation per period = work of the forcing."""
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.3 + 0.1*cos(phi)", params={"eps": 0.05})
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])
    sol = hbcore.solve(s, 0.9, hbcore.FourierBasis(40))
    tau, x, v = sol.time_series(sol.basis.n_samples)
    T = sol.period
    e_visc = 0.14 * np.mean(v**2) * T
    e_in = np.mean(np.sin(0.9 * tau) * v) * T
    assert sol.dissipated_energy() + e_visc == pytest.approx(e_in, rel=2e-15)  # measured 2.2e-16


def test_readme_example_runs():
    import pathlib
    import re

    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"```python\n(import numpy as np, hbcore.*?)```", text, re.S)
    assert block, "README must show the core example"
    ns = {}
    exec(block.group(1), ns)
    assert ns["sol"].success and ns["fr"].success and ns["sim"].success
    assert ns["sol"].rms == pytest.approx(ns["sim"].rms, rel=2e-2)


def test_condensed_sweep_equals_full_sweep():
    chain = hbcore.models.duffing_chain(n_dof=12, cubic_springs=[11])
    basis = hbcore.FourierBasis(5)
    omegas = np.linspace(0.3, 1.2, 10)
    tight = hbcore.Newton(ftol=1e-13)
    full = hbcore.frequency_response(chain, omegas, basis, newton=tight)
    cond = hbcore.frequency_response(chain, omegas, basis, newton=tight, condense=True)
    assert full.success and cond.success
    assert cond.coefficients.shape == full.coefficients.shape == (10, 12, basis.n_coef)
    np.testing.assert_allclose(cond.coefficients, full.coefficients, atol=1e-11)
    one = hbcore.solve(chain, 0.7, basis, condense=True, x0=full.solution(4), newton=tight)
    np.testing.assert_allclose(one.coefficients, full.coefficients[4], atol=1e-11)
