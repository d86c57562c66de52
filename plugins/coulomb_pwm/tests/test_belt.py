"""Mass on a belt: the self-excited stick-slip cycle by harmonic balance against the event-driven oracle."""

import json

import numpy as np
import pytest

import hbcore
from hbcore_coulomb_pwm.belt import ExactBeltFriction, belt_oscillator
from hbcore_coulomb_pwm.belt_scene import Belt, belt_cycles
from hbcore_coulomb_pwm.reference_belt import solve_cycle


def _cycle(vb, nh, friction="exact", eps=1e-2):
    b = hbcore.FourierBasis(nh)
    x0 = np.zeros((1, b.n_coef))
    x0[0, 0], x0[0, 2] = 0.325, 1.1 * vb
    sol = hbcore.limit_cycle(belt_oscillator(vb, friction=friction, eps=eps), 1.0, b, x0=x0,
                             newton=hbcore.Newton(ftol=1e-10, max_iter=100))
    assert sol.success, sol.message
    return sol


def test_oracle_is_converged_and_closes_the_cycle():
    r = solve_cycle(0.2)
    tight = solve_cycle(0.2, rtol=1e-13, atol=1e-13)
    assert r.success and r.n_events == 1  # one slip phase, then stick back to the section
    assert abs(r.period - tight.period) < 1e-10 and abs(r.amplitude - tight.amplitude) < 1e-10
    # stick ends where the belt can no longer hold the spring, x_s = μs N − 2ζ v_b, with the mass
    # still moving forward: x_s lies strictly inside the orbit
    assert r.x_min < 0.4 - 2 * 0.05 * 0.2 < r.x_max
    assert 0.0 < r.stick_fraction < 1.0


@pytest.mark.parametrize("vb", [0.2, 0.4])
def test_exact_law_matches_the_oracle(vb):
    """Exact DLFT law, Nh = 40 (measured: period 4e-4, amplitude 3e-3 relative, stick fraction
    0.005 absolute); the non-smooth cycle converges slowly (about Nh^-1.3) but it does converge."""
    r = solve_cycle(vb)
    sol = _cycle(vb, 40)
    tt = np.linspace(0.0, sol.period, 4096, endpoint=False)
    x = sol.displacement(tt)
    el = sol.problem.elements[0]
    assert abs(sol.period - r.period) / r.period < 1e-3
    assert abs(0.5 * (x.max() - x.min()) - r.amplitude) / r.amplitude < 6e-3
    assert abs(el.stick_fraction(sol.problem, sol.coefficients.ravel(), sol.omega) - r.stick_fraction) < 0.015
    assert abs(sol.rms - r.rms) / r.rms < 1e-3
    # the period error falls with Nh (measured at v_b = 0.2: 4.3e-3, 2.6e-3, 5.1e-4 at Nh = 20, 40, 80)
    errs = [abs(_cycle(vb, n).period - r.period) for n in (20, 40, 80)]
    assert errs[0] > errs[1] > errs[2] and errs[2] / r.period < 1.5e-4


def test_regularized_law_converges_to_the_exact_one():
    """tanh regularisation: the period error is O(ε) (measured −0.025, −0.0097, −0.0038)."""
    r = solve_cycle(0.3)
    eps = np.array([1e-2, 3e-3, 1e-3])
    err = np.array([abs(_cycle(0.3, 40, "regularized", e).period - r.period) for e in eps])
    slope = np.polyfit(np.log(eps), np.log(err), 1)[0]
    assert 0.7 < slope < 1.3
    assert err[-1] < 6e-3


def test_hopf_point_of_steady_sliding():
    """Steady slip x* = Nμ(v_b) − 2ζv_b has damping 2ζ + Nμ'(v_b): Hopf at v_c = vs·ln((μs−μd)N/(2ζvs))."""
    def family(v):
        return belt_oscillator(v, friction="regularized", eps=1e-3)

    (h,) = hbcore.find_hopf(family(0.5), (0.4, 0.7), family)
    assert abs(h.lam - 0.5 * np.log(0.15 / (0.1 * 0.5))) < 1e-14  # measured 0
    assert abs(h.omega - 1.0) < 1e-14  # measured 0


def test_belt_scene_small(tmp_path):
    Belt().run(tmp_path, {"n_v": "3", "v_min": "0.2", "v_max": "0.4", "validate": "1", "n_harmonics": "30",
                          "alpha": "0.8", "load_harmonics": "10"}, progress=False)
    meta = json.load(open(tmp_path / "belt.json"))
    err = meta["hbm_vs_time_domain"]
    assert len(meta["hopf_v_belt"]) == 1 and abs(meta["hopf_v_belt"][0] - meta["hopf_v_belt_closed_form"]) < 1e-9
    assert err["period"]["max"] < 2e-3 and err["stick_fraction"]["max"] < 0.03
    # PWM, locked cycle vs the locked-cycle oracle (measured at Nh = 30: amplitude 1.2e-3, stick 2.3e-3)
    assert err["pwm_amplitude"]["max"] < 4e-3 and err["pwm_stick_fraction"]["max"] < 0.01
    import csv

    rows = list(csv.DictReader(open(tmp_path / "belt.csv")))
    pwm = [r for r in rows if r["method"] == "hbm_pwm"]
    assert len(pwm) == 3 and all(r["converged"] == "True" for r in pwm)
    # locked to the carrier: the period is the PWM period 2π/load_omega
    assert all(abs(float(r["period"]) - 2 * np.pi) < 1e-12 for r in pwm)


def test_pwm_load_matches_the_locked_oracle():
    """PWM normal load (α = 0.8, 10 harmonics) at the carrier 1.0: the stick-slip motion locks onto the
    carrier; HB (exact law, Nh = 50, hbcore.solve at the carrier frequency) against the event-driven
    oracle iterated to the locked cycle (measured: amplitude 1.6e-4, rms 8e-5, stick fraction 1.9e-3)."""
    from hbcore_coulomb_pwm.model import make_load
    from hbcore_coulomb_pwm.reference_belt import solve_locked_cycle

    N = make_load("pwm", Q=1.0, alpha=0.8, load_harmonics=10)
    r = solve_locked_cycle(0.3, N, 1.0, tol=1e-8)
    assert r.success and abs(r.period - 2 * np.pi) < 1e-12
    sys = belt_oscillator(0.3, N)
    b = hbcore.FourierBasis(50)
    x0 = np.zeros(b.n_coef)
    x0[0], x0[2] = 0.2, 0.3
    sol = hbcore.solve(sys, 1.0, b, x0=x0, newton=hbcore.Newton(ftol=1e-10, max_iter=100))
    assert sol.success
    x = sol.displacement(np.linspace(0.0, sol.period, 4096, endpoint=False))
    assert abs(0.5 * (x.max() - x.min()) - r.amplitude) / r.amplitude < 1e-3
    assert abs(sol.rms - r.rms) / r.rms < 5e-4
    stick = sys.nonlinearities[0].stick_fraction(sol.problem, sol.coefficients.ravel(), sol.omega)
    assert abs(stick - r.stick_fraction) < 0.01


def test_bad_input():
    with pytest.raises(ValueError, match="mu_d"):
        ExactBeltFriction(0.2, mu_s=0.2, mu_d=0.3)
    with pytest.raises(ValueError, match="v_s"):
        belt_oscillator(0.2, v_s=0.0)
    with pytest.raises(ValueError, match="friction"):
        belt_oscillator(0.2, friction="viscous")
    rows = belt_cycles([0.3], n_harmonics=20)
    assert rows[0]["converged"]
