"""Numerical stress tests: each case converges to the reference or stops with a status saying why.

The contract checked everywhere (:func:`check`): a result reported as converged is within the
stated tolerance of an independent reference (the exact event-driven oracle or a closed form);
otherwise its status is one of the named failure reasons with a message.  The outcome measured
when the test was written is asserted everywhere (``assert check(...)`` or ``... is False``), so a
regression in either direction shows; tolerances are within 10x of the measured error (comments).
"""

import numpy as np
import pytest

import hbcore

model = pytest.importorskip("hbcore_coulomb_pwm.model")
from hbcore_coulomb_pwm import loads, reference  # noqa: E402

pytestmark = pytest.mark.stress

ZETA = 0.07
FAILURES = {"MAX_ITER", "STAGNATED", "SINGULAR", "NONFINITE", "LINE_SEARCH", "STALLED"}


def check(sol, exact, rtol):
    """Converged within ``rtol`` of ``exact``, or a clean failure; returns ``sol.success``."""
    if sol.success:
        assert np.isfinite(sol.rms)
        assert abs(sol.rms - exact) <= rtol * abs(exact), (sol, exact)
    else:
        assert sol.status in FAILURES and sol.message, sol
    return sol.success


def oracle(omega, load, **kw):
    r = reference.solve_periodic(omega, load, **kw)
    assert r.status == 0, r.message
    return r.theta_rms


def friction(load, law="exact", **kw):
    return model.torsional_oscillator(load, zeta=kw.pop("zeta", ZETA), friction=law, **kw)


# ------------------------------------------------------------------ regularisation ε -> 1e-6
@pytest.mark.parametrize("eps, omega, converges", [(1e-7, 1.5, True), (1e-7, 0.4, False), (1e-6, 1.5, True),
                                                    (1e-6, 0.4, False), (1e-5, 0.4, False), (1e-4, 0.4, True)])
def test_tiny_regularisation(eps, omega, converges):
    sol = hbcore.solve(friction(0.6, "regularized", eps=eps), omega, hbcore.FourierBasis(50))
    ok = check(sol, oracle(omega, 0.6), 2e-2)
    if converges is not None:
        assert ok is converges  # ε <= 1e-5 in stick-slip: MAX_ITER (the tanh is a step on this grid)


# ------------------------------------------------------------------ harmonic count up to 200
def test_nh_200_stick_slip():
    sol = hbcore.solve(friction(0.6), 0.4, hbcore.FourierBasis(200))
    assert check(sol, oracle(0.4, 0.6), 1e-3)


def test_nh_200_light_load():
    sol = hbcore.solve(friction(0.1), 1.5, hbcore.FourierBasis(200))
    assert check(sol, oracle(1.5, 0.1), 2e-4)


# ------------------------------------------------------------------ light damping
@pytest.mark.parametrize("omega", [0.4, 1.5])
def test_zeta_1e_4_with_friction(omega):
    sol = hbcore.solve(friction(0.3, zeta=1e-4), omega, hbcore.FourierBasis(50))
    assert check(sol, oracle(omega, 0.3, zeta=1e-4), 5e-3)


def test_zeta_1e_4_linear_resonance_closed_form():
    system = hbcore.System(1.0, 2e-4, 1.0, forcing={"sin": {1: 1.0}})
    sol = hbcore.solve(system, 1.0, hbcore.FourierBasis(3))
    assert check(sol, 1.0 / (2e-4 * np.sqrt(2)), 2e-15)  # measured 0


def test_zero_damping_at_resonance_fails_cleanly():
    sol = hbcore.solve(hbcore.System(1.0, 0.0, 1.0, forcing={"sin": {1: 1.0}}), 1.0, hbcore.FourierBasis(5))
    assert not sol.success and sol.status == "SINGULAR"


# ------------------------------------------------------------------ full stick (load >= 1)
@pytest.mark.parametrize("load", [1.0, 2.0])
def test_full_stick_is_not_reported_as_a_wrong_answer(load):
    """θ' ≡ 0 is the answer and θ0 is not unique: HB reports the continuum (STUCK_CONTINUUM, its
    least-offset member θ ≡ 0), never a moving solution (measured: amplitudes exactly 0)."""
    sol = hbcore.solve(friction(load), 0.8, hbcore.FourierBasis(20))
    assert sol.success and sol.status == "STUCK_CONTINUUM", sol
    assert np.max(np.abs(sol.amplitudes)) < 1e-15


# ------------------------------------------------------------------ frequency range
@pytest.mark.parametrize("omega, rtol", [(0.05, 1e-3), (5.0, 1e-2)])  # measured 1.5e-4, 4.2e-3
def test_frequency_extremes(omega, rtol):
    sol = hbcore.solve(friction(0.3), omega, hbcore.FourierBasis(50))
    assert check(sol, oracle(omega, 0.3), rtol)


# ------------------------------------------------------------------ duty ratio 0 and 1 exactly
def test_alpha_zero_is_the_linear_oscillator():
    sol = hbcore.solve(friction(loads.FourierLoad.pwm(0.6, 0.0, 0.0, 50)), 0.8, hbcore.FourierBasis(20))
    exact = 1.0 / (np.sqrt(2) * abs(1 - 0.64 + 2j * ZETA * 0.8))
    assert check(sol, exact, 2e-15)  # measured 2.4e-16


def test_alpha_one_is_the_constant_load():
    pwm = hbcore.solve(friction(loads.FourierLoad.pwm(0.6, 1.0, 0.0, 50)), 0.8, hbcore.FourierBasis(20))
    const = hbcore.solve(friction(0.6), 0.8, hbcore.FourierBasis(20))
    assert const.success and check(pwm, const.rms, 1e-15)  # measured 0 (the same system)


# ------------------------------------------------------------------ delay τg at its limits
def test_delay_limits():
    base = loads.FourierLoad.pwm(0.6, 0.8, 0.0, 50)
    exact = oracle(1.0, base)
    for phase in (0.0, 2 * np.pi - 1e-9):
        sol = hbcore.solve(friction(loads.FourierLoad.pwm(0.6, 0.8, phase, 50)), 1.0, hbcore.FourierBasis(50))
        assert check(sol, exact, 1e-3)  # measured 1.6e-4 (Nh = 50 truncation) at both ends
    with pytest.raises(ValueError, match="delay_phase"):
        loads.FourierLoad.pwm(0.6, 0.8, 2 * np.pi, 50)


# ------------------------------------------------------------------ normal load with negative parts
@pytest.mark.parametrize("load, rtol", [
    (loads.FourierLoad([0.2, 0.0, 0.5]), 2e-3),                       # clipped: loss of contact (8.5e-4)
    (loads.FourierLoad.pwm(0.6, 0.8, 0.0, 50, clip=False), 1e-2),     # raw series: Gibbs undershoot (6.0e-3)
])
def test_negative_normal_load(load, rtol):
    sol = hbcore.solve(friction(load), 0.7, hbcore.FourierBasis(50))
    assert check(sol, oracle(0.7, load), rtol)


# ------------------------------------------------------------------ sub-harmonic responses, κ = 2 load
def test_kappa_2_load_nu_2():
    load = loads.FourierLoad([0.3, 0.0, 0.2], kappa=2)
    sol = hbcore.solve(friction(load), 1.0, hbcore.FourierBasis(30, subharmonic=2))
    assert check(sol, oracle(1.0, load, nu=2), 1e-3)  # measured 1.0e-4


@pytest.mark.parametrize("nu", [1, 3])
def test_kappa_2_load_incompatible_nu_is_rejected(nu):
    load = loads.FourierLoad([0.3, 0.0, 0.2], kappa=2)
    with pytest.raises(hbcore.DeclarationError, match="multiple of the load index"):
        hbcore.solve(friction(load), 1.0, hbcore.FourierBasis(10, subharmonic=nu))


# ------------------------------------------------------------------ ill-conditioned Jacobians
def test_ill_conditioned_regularised_jacobian():
    """tanh(v/ε) with ε = 1e-5 makes ∂f/∂v ~ 1e5 at v ≈ 0: cond(J) ~ 1e7."""
    system = friction(0.3, "regularized", eps=1e-5)
    sol = hbcore.solve(system, 1.2, hbcore.FourierBasis(50))
    cond = np.linalg.cond(sol.problem.jacobian(sol.coefficients.ravel(), 1.2))
    assert cond > 1e5
    assert check(sol, oracle(1.2, 0.3), 2e-3)  # measured 3.8e-4


# ------------------------------------------------------------------ cold starts
@pytest.mark.parametrize("scale", [10.0, 1e3, 1e6])
def test_cold_start_far_from_the_answer(scale):
    system = friction(0.3)
    warm = hbcore.solve(system, 1.2, hbcore.FourierBasis(50))
    x0 = scale * np.random.default_rng(1).standard_normal((1, warm.basis.n_coef))
    sol = hbcore.solve(system, 1.2, hbcore.FourierBasis(50), x0=x0)
    assert check(sol, warm.rms, 1e-13)  # measured 0: the same root from every start


def test_sweep_from_a_far_start_reports_every_point():
    system = friction(0.6)
    fr = hbcore.frequency_response(system, np.linspace(0.3, 1.6, 14), hbcore.FourierBasis(50),
                                   x0=1e4 * np.ones((1, 101)))
    assert fr.converged.all()
    # Nh = 50 truncation error at N = 0.6: measured 5.3e-4, 3.2e-4 and 2.9e-2 (slip, high Ω)
    for i, rtol in ((0, 3e-3), (7, 3e-3), (13, 3e-2)):
        assert check(fr.solution(i), oracle(fr.omega[i], 0.6), rtol)


def build_load_row(level):
    """Row builder of the load × Ω map (module level, as response_map requires for processes)."""
    return friction(float(level))


def test_load_map_through_the_stick_threshold():
    """load × Ω map through the stick threshold: every point converged or flagged, never wrong."""
    omegas = np.linspace(0.3, 1.8, 16)
    m = hbcore.response_map(build_load_row, [0.2, 0.6, 0.9, 1.2], omegas, hbcore.FourierBasis(20))
    # below the threshold (N < 1): slip or stick-slip, every point converges (measured) and is right
    assert m.converged[:3].all()
    for j in (0, 8, 15):
        for i, level in enumerate(m.rows[:3]):
            # Nh = 20: truncation error up to ~6% at N = 0.6 in slip (docs/benchmarks.md; measured 6.1e-2)
            assert abs(m.rms[i, j] - oracle(omegas[j], level)) <= 8e-2 * m.rms[i, j]
    # above it (N = 1.2 > Tp): θ' ≡ 0 is the answer but the mean θ0 is undetermined, so the
    # Jacobian is singular: every one of the 16 points says so (measured: all 16 SINGULAR), never
    # a converged, moving answer
    fr = m.responses[3]
    assert not fr.converged.any()
    for j in range(omegas.size):
        sol = fr.solution(j)
        assert sol.status == "SINGULAR" and sol.message and np.isnan(m.rms[3, j])


@pytest.mark.slow
@pytest.mark.parametrize("load", [0.1, 0.6])
def test_wide_sweep_nh_100_against_oracle(load):
    """Ω from 0.05 to 5 in one warm sweep at Nh = 100, checked against the oracle at 6 points."""
    omegas = np.geomspace(0.05, 5.0, 60)
    fr = hbcore.frequency_response(friction(load), omegas, hbcore.FourierBasis(100))
    # measured: N = 0.6 loses the 3 lowest points (Ω < 0.066, long stick phases, SINGULAR) at
    # Nh = 100; the checked points are within 1.2e-5 .. 1.0e-4 (N = 0.1) and 2.8e-4 .. 7.3e-3 (N = 0.6)
    lost = [0, 1, 2] if load == 0.6 else []
    assert [i for i in range(omegas.size) if not fr.converged[i]] == lost
    for i in np.linspace(0, omegas.size - 1, 6).astype(int):
        assert check(fr.solution(i), oracle(omegas[i], load), 1e-3 if load == 0.1 else 2e-2) is (i not in lost)
    assert {st for st, ok in zip(fr.status, fr.converged) if not ok} <= FAILURES


# ------------------------------------------------------------------ extended extremes (issue 9)
# Each case converges to its closed form / the exact oracle, or stops with a named status and a
# message; the outcome measured when the test was written is asserted, so a change shows.
def linear_closed_form(zeta, omega, force):
    return force / (np.sqrt(2) * abs(1 - omega**2 + 2j * zeta * omega))


@pytest.mark.parametrize("zeta, omega, force", [
    (1e-6, 1.0, 1.0),      # ζ = 1e-6 at resonance: rms = 1/(2ζ√2) ≈ 3.5e5
    (0.07, 1e-3, 1.0),     # quasi-static
    (0.07, 100.0, 1.0),    # far above resonance: rms ≈ F/(√2 Ω²)
    (0.07, 0.8, 1e6),      # forcing 1e6
])
def test_linear_extremes_match_the_closed_form(zeta, omega, force):
    system = hbcore.System(1.0, 2 * zeta, 1.0, forcing={"sin": {1: force}})
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(3))
    assert sol.success and check(sol, linear_closed_form(zeta, omega, force), 2e-15)  # measured ≤ 1.9e-16


@pytest.mark.parametrize("omega", [0.4, 1.5])
def test_zeta_1e_6_with_friction(omega):
    """Nearly undamped: friction is the only dissipation; measured within 1.5e-3 of the oracle (Nh = 50)."""
    sol = hbcore.solve(friction(0.3, zeta=1e-6), omega, hbcore.FourierBasis(50))
    assert sol.success and check(sol, oracle(omega, 0.3, zeta=1e-6), 3e-3)


def test_forcing_1e6_with_friction():
    """Tp = 1e6 against a friction limit of 0.6: HB and the oracle agree to 4e-9 (measured)."""
    sol = hbcore.solve(model.torsional_oscillator(0.6, zeta=ZETA, Tp=1e6), 0.8, hbcore.FourierBasis(50))
    ref = reference.solve_periodic(0.8, 0.6, zeta=ZETA, tp=1e6)
    assert ref.status == 0 and sol.success and check(sol, ref.theta_rms, 2e-8)


def test_omega_100_with_friction():
    """Ω = 100, exact law. A cold start (θ ≡ 0: full stick, mean undetermined) is SINGULAR at once,
    and says so; a warm-started sweep up from Ω = 5 reaches the oracle within Nh = 50 truncation
    (measured 5.2e-3)."""
    system = friction(0.3)
    cold = hbcore.solve(system, 100.0, hbcore.FourierBasis(50))
    exact = oracle(100.0, 0.3)
    assert check(cold, exact, 1e-2) is False  # measured: SINGULAR
    assert cold.status == "SINGULAR" and "singular" in cold.message
    fr = hbcore.frequency_response(system, np.geomspace(5.0, 100.0, 12), hbcore.FourierBasis(50))
    assert fr.converged.all() and check(fr.solution(11), exact, 1e-2)


@pytest.mark.slow
def test_omega_1e_3_with_friction():
    """Ω = 1e-3 (period 6283, long sticks; the oracle alone takes ~10 s): converged within the
    oracle's reach, or a clean status (measured: SINGULAR from the cold start, like Ω = 100)."""
    sol = hbcore.solve(friction(0.3), 1e-3, hbcore.FourierBasis(50))
    exact = oracle(1e-3, 0.3)
    assert check(sol, exact, 2e-2) is False  # measured: SINGULAR
    assert sol.status == "SINGULAR" and sol.message
