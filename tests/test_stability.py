"""Floquet stability: Hill against monodromy, closed forms (Mathieu, Meissner, damping)."""

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

import hbcore
from hbcore.stability import Hill, Monodromy, classify_crossing, compare_methods, floquet, get_stability_method

C_DUFF = 0.05


def duffing():
    return hbcore.System(mass=1.0, damping=C_DUFF, stiffness=1.0, forcing={"cos": {1: 0.18}},
                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])


MATHIEU = hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": 1.0})


def mathieu_problem(a, q, c=0.0, nu=1, nh=12):
    """y'' + c y' + (a − 2q cos 2t) y = 0 declared at Ω = 2, so that φ = Ωτ = 2t."""
    s = hbcore.System(mass=1.0, damping=c, stiffness=a, forcing=None, nonlinearities=[MATHIEU.with_params(q=q)])
    return hbcore.HBProblem(s, hbcore.FourierBasis(nh, nu))


def mathieu_floquet(a, q, c=0.0, nu=1, method="hill", nh=None):
    nh = nh or (12 if nu == 1 else 7)  # the same highest frequency 12·Ω for both
    p = mathieu_problem(a, q, c, nu, nh)
    return floquet(p, np.zeros(p.n_unknowns), 2.0, method=method)


@pytest.mark.parametrize("omega", [0.8, 1.2, 1.5, 1.7])
def test_duffing_hill_matches_monodromy_and_liouville(omega):
    sol = hbcore.solve(duffing(), omega, hbcore.FourierBasis(7))
    assert sol.success
    dev, fh, fm = compare_methods(sol.problem, sol.coefficients, omega)
    # measured over the four Ω: dev ≤ 7.5e-14, solve_ivp ≤ 1.6e-12, Liouville ≤ 7.8e-16 / 4.9e-15
    assert dev < 5e-13
    fi = floquet(sol.problem, sol.coefficients, omega, method=Monodromy(integrator="solve_ivp"))
    assert np.max(np.abs(np.sort_complex(fi.multipliers) - np.sort_complex(fh.multipliers))) < 1e-11
    # Liouville: det Φ(T) = exp(∫ tr A) = exp(−c T) for a force independent of the velocity.
    T = 2 * np.pi / omega
    assert abs(np.prod(fh.multipliers) - np.exp(-C_DUFF * T)) < 5e-15
    assert abs(np.prod(fm.multipliers) - np.exp(-C_DUFF * T)) < 2e-14


def _transition(q, n, kind, nu):
    """Root of the stability boundary function from the Hill multipliers near a_n or b_n."""
    an, bn = mathieu_a(n, q), mathieu_b(n, q)
    mid, half = 0.5 * (an + bn), 0.5 * (an - bn) + 0.1
    # At Ω = 2 with ν = 1 the period is π: tongues of odd n have multiplier −1; with ν = 2 (period
    # 2π) every transition curve has a multiplier +1.  (μ1 + μ2)/2 = tr(Φ)/2 crosses ±1 there.
    target = (-1.0) ** n if nu == 1 else 1.0

    def g(a):
        return float(np.sum(mathieu_floquet(a, q, nu=nu).multipliers).real / 2) - target

    lo, hi = (mid, mid + half) if kind == "a" else (mid - half, mid)
    return brentq(g, lo, hi, xtol=1e-13)


@pytest.mark.parametrize("nu", [1, 2])
@pytest.mark.parametrize("q", [0.5, 1.0, 2.0])
def test_mathieu_transition_curves_match_characteristic_values(q, nu):
    # measured: at most 2.3e-12 (ν = 1, q = 0.5), 2e-14 with ν = 2
    for n in (1, 2, 3):
        assert abs(_transition(q, n, "a", nu) - mathieu_a(n, q)) < 2e-11
        assert abs(_transition(q, n, "b", nu) - mathieu_b(n, q)) < 2e-11


@pytest.mark.parametrize("a, q, nu", [(0.0, 1.0, 1), (1.0, 1.0, 1), (2.0, 1.0, 1), (4.0, 1.0, 1),
                                      (-1.0, 1.0, 2), (1.0, 1.0, 2), (9.0, 1.0, 2), (-0.11, 1.0, 1)])
def test_mathieu_hill_matches_monodromy(a, q, nu):
    fh = mathieu_floquet(a, q, nu=nu)
    fm = mathieu_floquet(a, q, nu=nu, method="monodromy")
    m1, m2 = hbcore.stability.match_multipliers(fh.multipliers, fm.multipliers)
    # measured 1.1e-12 .. 6.5e-10 (the largest at a = -0.11, an unstable multiplier ~ 30)
    assert np.max(np.abs(m1 - m2)) < 5e-9 * max(1.0, np.abs(m2).max())


@pytest.mark.parametrize("a, q", [(1.0, 0.3), (2.5, 1.0), (4.1, 0.8)])
def test_damped_mathieu_reduces_to_undamped(a, q):
    # y = e^{−ct/2} z turns y'' + c y' + (a − 2q cos 2t)y = 0 into the undamped equation with
    # a − c²/4: the multipliers scale by e^{−cT/2} exactly (T = π).
    c = 0.2
    damped = mathieu_floquet(a, q, c=c).multipliers
    undamped = mathieu_floquet(a - c**2 / 4, q).multipliers
    m1, m2 = hbcore.stability.match_multipliers(damped, np.exp(-c * np.pi / 2) * undamped)
    assert np.max(np.abs(m1 - m2)) < 1e-13  # measured 5.8e-15 .. 1.2e-14


def test_damped_first_tongue_width_small_q():
    # First-order HB of y'' + c y' + (a − 2q cos 2t) y with y = A cos t + B sin t gives
    # (a − 1)² = q² − c²: the tongue is 2·sqrt(q² − c²) wide (both edges carry the same −q²/8
    # shift, so the width is accurate to O(q³)).
    q, c = 0.1, 0.05

    def g(a):  # det(Φ + I) = Π(μ + 1) vanishes where a multiplier crosses −1
        return float(np.prod(mathieu_floquet(a, q, c=c).multipliers + 1.0).real)

    upper = brentq(g, 1.0, 1.2, xtol=1e-13)
    lower = brentq(g, 0.8, 1.0, xtol=1e-13)
    width = upper - lower
    assert abs(width - 2 * np.sqrt(q**2 - c**2)) < 2 * q**3
    assert abs(0.5 * (upper + lower) - (1 - q**2 / 8 + c**2 / 4)) < 2 * q**3


def meissner_trace(w1, w2):
    return (np.cos(np.pi * w1) * np.cos(np.pi * w2)
            - (w1**2 + w2**2) / (2 * w1 * w2) * np.sin(np.pi * w1) * np.sin(np.pi * w2))


def meissner_problem(w1, w2, nh, n_samples=None):
    def q(phi):
        # Discontinuous at 0 and π: the midpoint there, as the Fourier series converges to it.
        out = np.where(phi < np.pi, w1**2, w2**2)
        out = np.where(np.isclose(phi, 0.0) | np.isclose(phi, np.pi), 0.5 * (w1**2 + w2**2), out)
        return out

    s = hbcore.System(mass=1.0, damping=0.0, stiffness=0.0, forcing=None,
                      nonlinearities=[hbcore.Nonlinearity("x", q=q)])
    b = hbcore.FourierBasis(nh) if n_samples is None else hbcore.FourierBasis(nh, n_samples=n_samples)
    return hbcore.HBProblem(s, b)


@pytest.mark.parametrize("w1, w2", [(0.7, 1.3), (1.1, 0.4), (0.5, 1.9)])
def test_meissner_monodromy_is_exact(w1, w2):
    p = meissner_problem(w1, w2, 4)
    fm = floquet(p, np.zeros(p.n_unknowns), 1.0, method="monodromy")
    assert abs(np.sum(fm.multipliers).real / 2 - meissner_trace(w1, w2)) < 2e-13  # measured 5e-15 .. 2.6e-14


def test_meissner_hill_converges_algebraically():
    w1, w2 = 0.7, 1.3
    ref = meissner_trace(w1, w2)
    hs = np.array([8, 16, 32, 64])
    err = []
    for nh in hs:
        p = meissner_problem(w1, w2, nh, n_samples=16 * (2 * nh + 1))
        fh = floquet(p, np.zeros(p.n_unknowns), 1.0, method=Hill())
        err.append(abs(np.sum(fh.multipliers).real / 2 - ref))
    order = -np.polyfit(np.log(hs), np.log(err), 1)[0]
    # Fourier coefficients of a jump decay like 1/n: Hill converges algebraically, order ≈ 1-2.
    assert order > 0.9
    assert err[-1] < 2e-3


def test_registry_and_errors():
    assert isinstance(get_stability_method("hill"), Hill)
    assert isinstance(get_stability_method(Monodromy), Monodromy)
    m = Hill(independence_tol=0.05)
    assert get_stability_method(m) is m
    with pytest.raises(ValueError, match="`stability` must be one of"):
        get_stability_method("shooting")
    with pytest.raises(ValueError, match="`integrator`"):
        Monodromy(integrator="euler")

    class Scaled(hbcore.StabilityMethod):
        name = "scaled"

        def multipliers(self, problem, a, omega):
            return 0.5 * Hill().multipliers(problem, a, omega)

    sol = hbcore.solve(duffing(), 1.0, hbcore.FourierBasis(5))
    r = floquet(sol.problem, sol.coefficients, 1.0, method=Scaled)
    ref = floquet(sol.problem, sol.coefficients, 1.0)
    assert np.allclose(r.multipliers, 0.5 * ref.multipliers) and r.method == "scaled" and r.stable


def test_classify_crossing():
    assert classify_crossing([0.9, 0.2], [1.1, 0.2])[0] == "fold"
    assert classify_crossing([-0.9, 0.2], [-1.1, 0.2])[0] == "period_doubling"
    assert classify_crossing([0.3 + 0.9j, 0.3 - 0.9j], [0.3 + 1.0j, 0.3 - 1.0j])[0] == "neimark_sacker"
    assert classify_crossing([1.2, 0.2], [1.3, 0.1])[0] is None


# --------------------------------------------------------------------------------------------
# Friction oscillator of the reference plugin (paper Fig. 4), regularised law
# --------------------------------------------------------------------------------------------

FRICTION_EPS = 0.05  # relative tanh regularisation: smooth enough for Nh ≈ 10 (docs/stability.md)


def friction_system(alpha, eps=FRICTION_EPS, friction="regularized"):
    from hbcore_coulomb_pwm.model import make_load, torsional_oscillator

    return torsional_oscillator(make_load("pwm", Q=0.6, alpha=alpha), friction=friction, eps=eps)


def friction_solution(alpha, omega, nh, eps=FRICTION_EPS):
    b = hbcore.FourierBasis(nh)
    return hbcore.solve(friction_system(alpha, eps), omega, b, x0=np.zeros(b.n_coef), throw=True)


@pytest.fixture(scope="module")
def friction_branches():
    out = {}
    for alpha in (0.4, 0.8, 1.0):
        b = hbcore.FourierBasis(10)
        s = friction_system(alpha)
        x0 = hbcore.solve(s, 0.2, b, x0=np.zeros(b.n_coef), throw=True).coefficients
        out[alpha] = hbcore.continue_response(s, (0.2, 2.0), b, x0=x0, stability="hill", throw=True,
                                              arclength=hbcore.PseudoArclength(ds_max=1.0))
    return out


def test_friction_fig4_curves_are_stable_and_hill_matches_monodromy_in_slip(friction_branches):
    for alpha, br in friction_branches.items():
        assert br.success and br.values.min() == pytest.approx(0.2) and br.values.max() == pytest.approx(2.0)
        mod = np.abs(br.multipliers).max(axis=1)
        assert np.all(br.stable) and mod.max() < 1.0, alpha
        # 1-DOF Liouville bound: det Φ = exp(−∫(2ζ + ∂f/∂θ') dτ) <= exp(−2ζT) since ∂f/∂θ' >= 0.
        T = 2 * np.pi / br.omega
        assert np.all(np.abs(np.prod(br.multipliers, axis=1)) <= np.exp(-0.14 * T) * (1 + 1e-6) + 1e-3)
        dev_peak, dev_all = [], []
        for i in range(0, br.n_points, 4):
            mono = floquet(br.problem(i), br.coefficients[i], br.omega[i], method="monodromy").max_modulus
            (dev_peak if 0.93 <= br.omega[i] <= 1.05 else dev_all).append(abs(mod[i] - mono))
        # Around the resonance peak the two methods agree to 3e-3 at Nh = 10 (measured ≤ 1e-3).
        assert max(dev_peak) < 3e-3, (alpha, max(dev_peak))
        # Elsewhere (stick-slip below, partial sticking above) both carry truncation errors at
        # Nh = 10 (measured up to 0.088, 0.079, 0.066 for α = 0.4, 0.8, 1.0). That gap is
        # truncation, not a disagreement: at the worst point it falls below 1e-2 at Nh = 20
        # (measured 5.4e-4, 3.2e-3, 3.1e-4), by a factor > 20.
        assert max(dev_all) < 0.1, (alpha, max(dev_all))
        i = [k for k in range(0, br.n_points, 4) if not 0.93 <= br.omega[k] <= 1.05][int(np.argmax(dev_all))]
        sol = hbcore.solve(friction_system(alpha), br.omega[i], hbcore.FourierBasis(20), x0=None)
        assert sol.success
        gap20 = abs(floquet(sol.problem, sol.coefficients, br.omega[i], method="hill").max_modulus
                    - floquet(sol.problem, sol.coefficients, br.omega[i], method="monodromy").max_modulus)
        assert gap20 < 1e-2 and gap20 < max(dev_all) / 20, (alpha, br.omega[i], gap20, max(dev_all))


@pytest.mark.parametrize("omega, nh_lo, nh_hi, tol", [(0.969, 6, 24, 1e-5), (0.4, 10, 40, 2e-4)])
def test_friction_multipliers_converge_to_the_time_domain_monodromy(omega, nh_lo, nh_hi, tol):
    """Hill and monodromy on the HB orbit both converge in Nh to the true orbit's monodromy."""
    ts = hbcore.simulate(friction_system(1.0), omega, monodromy=True)
    assert ts.success
    true = np.max(np.abs(np.linalg.eigvals(ts.monodromy)))
    errors = {}
    for nh in (nh_lo, nh_hi):
        sol = friction_solution(1.0, omega, nh)
        for m in ("hill", "monodromy"):
            errors[m, nh] = abs(floquet(sol.problem, sol.coefficients, omega, method=m).max_modulus - true)
    for m in ("hill", "monodromy"):
        assert errors[m, nh_hi] < tol, (m, errors)
        assert errors[m, nh_hi] < errors[m, nh_lo], (m, errors)


def test_hill_oversample_scales_velocity_partials():
    """Regression: oversampled ∂f/∂x' was normalised by the coarse K (a factor `oversample` too big)."""
    sol = friction_solution(1.0, 0.969, 24)
    h1 = floquet(sol.problem, sol.coefficients, 0.969, method="hill").multipliers
    h8 = floquet(sol.problem, sol.coefficients, 0.969, method=Hill(oversample=8)).multipliers
    m1, m8 = hbcore.stability.match_multipliers(h1, h8)
    assert np.max(np.abs(m1 - m8)) < 1e-4


class _OpaqueDLFT(hbcore.Element):
    """A balance-force law that declares no switching (no events()): no stability path exists."""

    uses_balance_force = True

    def evaluate(self, x, v, grid, balance=None):
        pred = balance + 10.0 * v
        inside = (np.abs(pred) < 0.8).astype(float)
        return hbcore.ElementForces(np.clip(pred, -0.8, 0.8), d_v=10.0 * inside, d_balance=inside)

    def time_domain(self):
        return None


def test_exact_dlft_friction_takes_the_saltation_path_and_opaque_laws_are_refused():
    s = friction_system(0.8, friction="exact")
    b = hbcore.FourierBasis(5)
    sol = hbcore.solve(s, 1.2, b, x0=np.zeros(b.n_coef))
    for method in ("hill", "monodromy"):  # issue 10: the exact element declares its switching
        fl = floquet(sol.problem, sol.coefficients, 1.2, method=method)
        assert fl.method == "saltation" and fl.multipliers.shape == (2,)
    opaque = s.replace(nonlinearities=[_OpaqueDLFT()])
    sol = hbcore.solve(opaque, 1.2, b, x0=np.zeros(b.n_coef))
    for method in ("hill", "monodromy"):
        with pytest.raises(hbcore.DeclarationError, match=r"balance force.*saltation.*regularised"):
            floquet(sol.problem, sol.coefficients, 1.2, method=method)
    with pytest.raises(hbcore.DeclarationError, match="nonlinearities\\[0\\]"):
        hbcore.continue_response(s, (1.0, 1.5), b, stability="hill")


@pytest.mark.parametrize("method", ["hill", "monodromy"])
def test_multipliers_on_the_unit_circle_are_stable(method):
    """The threshold |μ| = 1 itself: a conservative orbit (undamped Mathieu inside a stable region,
    a = 2.5, q = 0.5: μ = e^{±iθ}) is stable, and the method's test is ``|μ| <= 1 + tol``."""
    fl = mathieu_floquet(2.5, 0.5, c=0.0, method=method)
    mod = np.abs(fl.multipliers)
    assert np.max(np.abs(mod - 1.0)) < 1e-14, mod  # measured 0 (hill), 1.7e-15 (monodromy)
    assert np.max(np.abs(fl.multipliers.imag)) > 0.1  # a true pair on the circle, not ±1
    assert fl.stable and fl.n_unstable == 0
    m = get_stability_method(method)
    tol = m.tol
    on = np.array([1.0, -1.0, np.exp(0.3j)])
    assert m.is_stable(on) and m.n_unstable(on) == 0  # exactly on the circle
    assert m.is_stable([1.0 + 0.5 * tol, 0.2]) and m.n_unstable([1.0 + 0.5 * tol]) == 0
    assert m.is_stable([1.0 + tol]) and not m.is_stable([1.0 + 2 * tol])
    assert m.n_unstable([1.0 + 2 * tol, -(1.0 + 2 * tol), 1.0 - 2 * tol]) == 2
