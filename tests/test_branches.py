"""Response branches: folds, stability along the branch, bifurcations, branch switching."""

import numpy as np
import pytest

import hbcore
from hbcore.stability import floquet

C = 0.05


def duffing(k3=0.1):
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing={"cos": {1: 0.18}},
                         nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": k3})])


@pytest.fixture(scope="module")
def duffing_branch():
    return hbcore.continue_response(duffing(), (0.5, 2.5), hbcore.FourierBasis(5), stability="hill")


def check_invariants(br, n_recompute=6):
    """BifurcationKit-style branch invariants."""
    method = hbcore.stability.get_stability_method(br.stability_method)
    idx = np.linspace(0, br.n_points - 1, n_recompute).astype(int)
    for i in idx:  # recomputed multipliers equal the stored ones
        mu = floquet(br.problem(i), br.coefficients[i], br.omega[i], method=method).multipliers
        assert np.allclose(mu, br.multipliers[i], atol=1e-9)
    n_unst = br.n_unstable
    assert np.array_equal(n_unst == 0, br.stable)
    z = np.column_stack([br.coefficients.reshape(br.n_points, -1), br.values])
    for p in br.special_points:  # each special point lies in its bracketing interval
        i, j = p.bracket
        zp = np.append(p.coefficients.ravel(), p.value)
        chord = np.linalg.norm(z[j] - z[i])
        assert np.linalg.norm(zp - z[i]) <= chord * (1 + 1e-6)
        assert np.linalg.norm(zp - z[j]) <= chord * (1 + 1e-6)
        if p.kind != "fold":
            assert min(br.values[i], br.values[j]) - 1e-12 <= p.value <= max(br.values[i], br.values[j]) + 1e-12


def test_duffing_passes_both_folds_and_stability_changes_there(duffing_branch):
    br = duffing_branch
    assert br.success and br.values[0] == 0.5 and br.values[-1] == 2.5
    folds = br.folds
    assert len(folds) == 2 and [p.kind for p in br.special_points] == ["fold", "fold"]
    assert folds[0].value > folds[1].value  # upper (jump-down) fold first along the branch
    changes = np.nonzero(br.stable[1:] != br.stable[:-1])[0]
    assert len(changes) == 2
    for p, k in zip(folds, changes):
        assert abs(p.index - k) <= 1 and p.stability_change
        assert abs(p.multiplier - 1.0) < 7e-14  # a multiplier crosses +1 at the fold (measured 6.9e-15)
    # The middle (folded-back) part is the unstable one.
    assert not br.stable[folds[0].index + 1] and br.stable[0] and br.stable[-1]
    check_invariants(br)


def test_duffing_branch_liouville_and_monodromy(duffing_branch):
    br = duffing_branch
    T = 2 * np.pi / br.omega
    assert np.max(np.abs(np.prod(br.multipliers, axis=1) - np.exp(-C * T))) < 2e-14  # measured 4.0e-15
    for i in np.linspace(0, br.n_points - 1, 5).astype(int):
        dev, _, _ = hbcore.compare_methods(br.problem(i), br.coefficients[i], br.omega[i])
        assert dev < 2e-6  # Hill truncated at H = 5 near resonance vs the orbit's exact monodromy


def test_auto_mode_finds_the_same_folds(duffing_branch):
    br = hbcore.continue_response(duffing(), (0.5, 2.5), hbcore.FourierBasis(5), stability="hill",
                                  mode="auto", n_grid=41)
    assert br.success
    assert np.allclose([p.value for p in br.folds], [p.value for p in duffing_branch.folds], atol=1e-7)
    assert "natural" in set(br.step_kind) and "arclength" in set(br.step_kind)


@pytest.mark.parametrize("parameter", ["k3", "forcing_scale", "damping_scale", "family"])
def test_parameter_derivative_matches_central_difference(parameter):
    basis = hbcore.FourierBasis(5)
    system = duffing()
    par = (lambda lam: duffing(k3=lam)) if parameter == "family" else parameter
    fam = hbcore.family.ResponseFamily(system, basis, par, 1.3)
    x = hbcore.solve(system, 1.3, basis).coefficients.ravel() * 1.1
    lam, h = 0.7, 1e-6
    fd = (fam.residual(x, lam + h) - fam.residual(x, lam - h)) / (2 * h)
    assert np.allclose(fam.dlam(x, lam), fd, atol=1e-7)


def test_named_parameter_and_family_give_the_same_branch():
    kw = dict(omega=1.3, stability="hill", arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.1))
    a = hbcore.continue_response(duffing(0.01), (0.01, 0.3), hbcore.FourierBasis(5), parameter="k3", **kw)
    b = hbcore.continue_response(duffing(0.01), (0.01, 0.3), hbcore.FourierBasis(5),
                                 parameter=lambda k: duffing(k), **kw)
    assert a.success and b.success and a.n_points == b.n_points
    assert np.allclose(a.coefficients, b.coefficients, atol=1e-6)
    ref = hbcore.solve(duffing(a.values[-1]), 1.3, hbcore.FourierBasis(5), x0=a.coefficients[-1])
    assert np.allclose(ref.coefficients, a.coefficients[-1], atol=1e-9)
    check_invariants(a, n_recompute=3)


def test_forcing_scale_of_a_linear_system_is_linear():
    lin = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 1.0}})
    br = hbcore.continue_response(lin, (0.5, 3.0), hbcore.FourierBasis(2), parameter="forcing_scale",
                                  omega=0.9)
    amp = np.hypot(br.coefficients[:, 0, 1], br.coefficients[:, 0, 2])
    assert np.allclose(amp, br.values / np.hypot(1 - 0.81, 0.09), rtol=1e-10)


# -- parametric Duffing: period doubling of the trivial solution and branch switching --------

CP, EPS, GAM = 0.02, 0.2, 0.5


def parametric(nh):
    nl = hbcore.Nonlinearity("eps*cos(phi)*x + gamma*x**3", params={"eps": EPS, "gamma": GAM})
    s = hbcore.System(mass=1.0, damping=CP, stiffness=1.0, forcing=None, nonlinearities=[nl])
    opts = hbcore.PseudoArclength(ds=0.02, ds_max=0.05)
    br = hbcore.continue_response(s, (1.7, 2.4), hbcore.FourierBasis(nh), x0=np.zeros(2 * nh + 1),
                                  stability="hill", arclength=opts)
    return br, opts


def first_order_amplitude(omega):
    # x = A cos(Ωt/2) + B sin(Ωt/2): (1 − w² + ¾γR²)² = ε²/4 − c²w², w = Ω/2 (stable '+' root).
    w = omega / 2
    return np.sqrt(4 / (3 * GAM) * (w**2 - 1 + np.sqrt(EPS**2 / 4 - CP**2 * w**2)))


def test_trivial_solution_loses_stability_by_period_doubling():
    br, _ = parametric(3)
    pd = br.points("period_doubling")
    assert len(pd) == 2 and all(abs(p.multiplier + 1) < 1e-8 and p.stability_change for p in pd)
    lo, hi = sorted(p.value for p in pd)
    # Tongue boundaries 1 − w² = ±sqrt(ε²/4 − c²w²) to first order, i.e. Ω ≈ 2 ∓ ε/2.
    w = np.array([lo, hi]) / 2
    assert np.allclose((1 - w**2) ** 2, EPS**2 / 4 - CP**2 * w**2, atol=EPS**3)
    assert abs(lo - (2 - EPS / 2)) < EPS**2 and abs(hi - (2 + EPS / 2)) < EPS**2
    inside = (br.values > lo) & (br.values < hi)
    assert inside.any() and not br.stable[inside].any() and br.stable[~inside].all()
    check_invariants(br, n_recompute=4)


@pytest.mark.parametrize("nh, tol", [(1, 1e-8), (3, 2e-2)])
def test_period_doubled_branch_follows_the_backbone(nh, tol):
    br, opts = parametric(3)
    pd = min(br.points("period_doubling"), key=lambda p: p.value)
    b2 = hbcore.switch_branch(br, pd, span=(1.7, 2.4), n_harmonics=nh, arclength=opts)
    assert b2.success and b2.basis.subharmonic == 2
    amp = np.hypot(b2.coefficients[:, 0, 1], b2.coefficients[:, 0, 2])  # harmonic Ω/2
    far = b2.omega > pd.value + 0.02  # away from the sqrt singularity at the PD point
    assert far.sum() > 5
    # With Nh = 1 the HB equations *are* the first-order ones: the backbone holds exactly.
    assert np.allclose(amp[far], first_order_amplitude(b2.omega[far]), rtol=tol)
    # Non-trivial on the side where the trivial solution is unstable, and stable there.
    hi = max(p.value for p in br.points("period_doubling"))
    inside = (b2.omega > pd.value + 0.02) & (b2.omega < hi)
    assert inside.any() and np.all(amp[inside] > 0.05) and b2.stable[inside].all()


def test_switch_branch_rejects_other_points(duffing_branch):
    with pytest.raises(ValueError, match="period_doubling"):
        hbcore.switch_branch(duffing_branch, duffing_branch.folds[0])


def test_bad_arguments():
    with pytest.raises(ValueError, match="`omega`"):
        hbcore.continue_response(duffing(), (0.1, 1.0), parameter="k3")
    with pytest.raises(ValueError, match="`parameter` must be one of"):
        hbcore.continue_response(duffing(), (0.1, 1.0), parameter="nope", omega=1.0)
    with pytest.raises(ValueError, match="`mode`"):
        hbcore.continue_response(duffing(), (0.5, 1.0), mode="fast")


# --------------------------------------------------------------------------------------------
# Neimark-Sacker (1 DOF): forced van der Pol
# --------------------------------------------------------------------------------------------

VDP_MU, VDP_F = 0.2, 1.0


def van_der_pol():
    """x'' − μ(1 − x²)x' + x = F cos Ωt: damping −μ plus the element μx²x'."""
    return hbcore.System(mass=1.0, damping=-VDP_MU, stiffness=1.0, forcing={"cos": {1: VDP_F}},
                         nonlinearities=[hbcore.Nonlinearity("m*x**2*v", params={"m": VDP_MU})])


def test_forced_van_der_pol_loses_entrainment_by_neimark_sacker():
    br = hbcore.continue_response(van_der_pol(), (0.5, 1.6), hbcore.FourierBasis(7), stability="hill")
    assert br.success
    ns = br.points("neimark_sacker")
    assert len(ns) == 2 and [p.kind for p in br.special_points] == ["neimark_sacker"] * 2
    changes = np.nonzero(br.stable[1:] != br.stable[:-1])[0]
    assert len(changes) == 2
    for p, k in zip(ns, changes):
        assert p.located and p.index == k and p.stability_change
        # Independent check by monodromy at the located point: a complex pair on the unit circle.
        mono = floquet(br.problem(p.index), p.coefficients, p.omega, method="monodromy").multipliers
        assert np.all(np.abs(np.abs(mono) - 1.0) < 1e-8)
        assert np.all(np.abs(mono.imag) > 0.1) and abs(mono[0] - np.conj(mono[1])) < 1e-8
        assert abs(abs(p.multiplier) - 1.0) < 2e-14  # measured 1.6e-15
        # Liouville: |μ|² = det Φ = exp(μ ∫(1 − x²) dτ) = 1  <=>  mean(x²) = rms² = 1 exactly.
        assert abs(br.basis.rms(p.coefficients)[0] - 1.0) < 1e-8
    # Entrained (stable) between the two points, quasi-periodic onset (unstable) outside.
    i, j = ns[0].index, ns[1].index
    assert np.all(br.stable[i + 1:j + 1]) and not np.any(br.stable[:i + 1]) and not np.any(br.stable[j + 1:])
    check_invariants(br)


def test_conservative_system_reports_no_neimark_sacker():
    """det Φ ≡ 1 without damping: the pair test is rounding noise and must not fire."""
    s = hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, forcing={"cos": {1: 0.1}},
                      nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    br = hbcore.continue_response(s, (0.3, 0.9), hbcore.FourierBasis(5), stability="hill")
    assert br.success and not br.points("neimark_sacker")


# --------------------------------------------------------------------------------------------
# User test functions
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["arclength", "auto"])
def test_user_test_functions_are_located_and_reported(mode):
    basis = hbcore.FourierBasis(5)
    level = 1.0
    seen = []

    def rms_level(x, lam, tangent, J):
        seen.append((x.shape, tangent.shape, J.shape))
        return float(basis.rms(x, include_mean=False)) - level

    br = hbcore.continue_response(duffing(), (0.5, 2.5), basis, stability="hill", mode=mode,
                                  test_functions={"rms_level": rms_level})
    n = basis.n_coef
    assert seen and all(s == ((n,), (n + 1,), (n, n)) for s in seen)
    pts = br.points("rms_level")
    crossings = int(np.sum(np.diff(np.sign(br.rms_ac - level)) != 0))
    assert crossings >= 2 and len(pts) == crossings
    for p in pts:
        assert p.located and abs(basis.rms(p.coefficients, include_mean=False)[0] - level) < 1e-8
        assert p.multiplier is not None
    assert len(br.folds) == 2  # the stability tests still run alongside
    check_invariants(br)
    # Without stability the user tests still run.
    br2 = hbcore.continue_response(duffing(), (0.5, 2.5), basis, mode=mode, test_functions={"rms_level": rms_level})
    assert len(br2.points("rms_level")) == crossings


def test_user_test_functions_are_validated():
    for bad, err in (({"fold": lambda *a: 0.0}, ValueError), ({"_mult_plus_one": lambda *a: 0.0}, ValueError),
                     ({"x": 1.0}, TypeError), ([lambda *a: 0.0], TypeError)):
        with pytest.raises(err, match="test_functions"):
            hbcore.continue_response(duffing(), (0.5, 2.5), hbcore.FourierBasis(3), test_functions=bad)


def quickstart_friction():
    """The README's friction system with ε = 1e-2 (issue 12: an empty branch before the fix)."""
    fric = hbcore.Nonlinearity.product(u="1", v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)", params={"eps": 1e-2})
    return hbcore.System(mass=1.0, damping=0.14, stiffness=1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])


def test_continue_response_starts_on_the_quickstart_friction_case():
    system, basis = quickstart_friction(), hbcore.FourierBasis(20)
    br = hbcore.continue_response(system, (0.2, 2.0), basis, stability="hill")
    assert br.success and br.values[0] == 0.2 and br.values[-1] == 2.0
    for i, om in ((0, 0.2), (-1, 2.0)):  # the ends equal independent fixed-frequency solves
        sol = hbcore.solve(system, om, basis)
        assert sol.success and abs(br.rms[i] - sol.rms) < 1e-9 * sol.rms
    # a Solution is accepted as the start (resampled from another basis), and `newton` reaches
    # the start correction: 2 iterations cannot correct the linear start, the default can
    start = hbcore.solve(system, 0.2, hbcore.FourierBasis(30))
    br2 = hbcore.continue_response(system, (0.2, 0.4), basis, x0=start)
    assert br2.success and abs(br2.rms[0] - br.rms[0]) < 1e-9
    short = hbcore.continue_response(system, (0.2, 0.4), basis, newton=hbcore.Newton(max_iter=2))
    assert not short.success and short.n_points == 0 and "start point" in short.message
    with pytest.raises(hbcore.ConvergenceError, match="start point"):
        hbcore.continue_response(system, (0.2, 0.4), basis, newton=hbcore.Newton(max_iter=2), throw=True)
