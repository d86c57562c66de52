"""Nonlinear modes by EPMC (issue 25): hbcore.nonlinear_mode, its curve and its points.

Closed forms: the conservative Duffing's period (complete elliptic integral), a linear
system's eigenfrequencies and modal damping ratios; the energy balance of a damped mode; the
analytic Jacobian against central differences; the bad inputs.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from scipy.special import ellipk

import hbcore
from hbcore.modal import NonlinearMode
from hbcore.results import ModeSolution
from hbcore.orbit.modal import harmonic_weights, modal_amplitude, mode_problem


def duffing(k3, c=0.0, c3=0.0):
    law = "k3*x**3" + (" + c3*x**2*v" if c3 else "")
    params = {"k3": k3, **({"c3": c3} if c3 else {})}
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity(law, params=params)])


def exact_duffing_omega(k3, X):
    """x'' + x + k3 x³ = 0 from x(0) = X, x'(0) = 0: ω = π√(1 + k3X²)/(2K(m)), m = k3X²/(2(1 + k3X²))."""
    m = k3 * X**2 / (2.0 * (1.0 + k3 * X**2))
    return np.pi * np.sqrt(1.0 + k3 * X**2) / (2.0 * ellipk(m))


@pytest.mark.parametrize("k3, a_max, nh", [(1.0, 1.5, 25), (-0.5, 0.8, 25)])
def test_the_conservative_duffing_backbone_is_the_elliptic_closed_form(k3, a_max, nh):
    amps = np.geomspace(0.01, a_max, 15)
    curve = hbcore.nonlinear_mode(duffing(k3), amps, hbcore.FourierBasis(nh))
    assert curve.success and isinstance(curve, NonlinearMode) and isinstance(curve, hbcore.Curve)
    # the phase condition puts τ = 0 at the peak of an orbit that is even in τ: x(0) is its peak X
    X = np.array([curve.solution(i).displacement(0.0) for i in range(len(curve))]).ravel()
    err = np.abs(curve.omega - exact_duffing_omega(k3, X))
    assert err.max() < 1e-12  # measured 1.9e-13 (k3 = 1), 2.9e-14 (k3 = -0.5)
    assert (np.diff(curve.omega) > 0).all() if k3 > 0 else (np.diff(curve.omega) < 0).all()
    # conservative: ξ is zero exactly, the unfolding parameter zero to rounding
    assert (curve.damping_ratio == 0.0).all() and np.abs(curve.unfolding).max() < 1e-16  # measured 1.3e-17
    # at small amplitude the linear mode, and a² = 'all' of the coefficients
    assert curve.linear == (1.0, 0.0) and abs(curve.omega[0] - 1.0) < 1e-4
    np.testing.assert_allclose(modal_amplitude(curve.coefficients, np.eye(1)), amps, rtol=1e-12)


def test_a_damped_mode_injects_exactly_what_damping_and_the_law_dissipate():
    """Energy per cycle: 2ξω∫q'ᵀMq' (the self-excitation) = ∫q'ᵀCq' + ∫f q' (a cubic damper here,
    a Jenkins friction element below), to rounding."""
    system = duffing(0.5, c=0.02, c3=0.1)
    curve = hbcore.nonlinear_mode(system, np.geomspace(0.01, 2.0, 12), hbcore.FourierBasis(15),
                                  newton=hbcore.Newton(ftol=1e-14))
    assert curve.success
    worst = 0.0
    for i in range(len(curve)):
        s = curve.solution(i)
        _, x, v = s.time_series(2048)
        e_in = 2.0 * s.damping_ratio * s.omega * np.mean(v * v)
        e_out = np.mean(0.02 * v * v + 0.1 * x * x * v * v)
        worst = max(worst, abs(e_in - e_out) / e_out)
    assert worst < 2e-13  # measured 2.9e-14
    # small amplitude: the one-harmonic balance 2ξω = c + c3a²/4 (error O(a⁴): measured 7.8e-12 at a = 0.01)
    a0, w0 = curve.amplitude[0], curve.omega[0]
    assert abs(curve.damping_ratio[0] - (0.02 + 0.1 * a0**2 / 4) / (2 * w0)) < 5e-11


def test_a_friction_mode_balances_the_energy_of_the_jenkins_element():
    from hbcore_contact.models import two_dof_jenkins

    system = two_dof_jenkins().replace(forcing=None)
    curve = hbcore.nonlinear_mode(system, np.geomspace(0.01, 3.0, 25), hbcore.FourierBasis(7))
    assert curve.success
    om0, xi0 = curve.linear
    # full stick: the linear mode with the Jenkins spring; macro-slip: towards the free-slider mode
    K = system.stiffness + np.array([[200.0, 0.0], [0.0, 0.0]])
    w2 = scipy.linalg.eigh(K, system.mass, eigvals_only=True)
    assert abs(om0 - np.sqrt(w2[0])) < 1e-10
    # C = 0.002 K is not proportional to the stuck system's stiffness: the start's ξ = φᵀCφ/(2ω)
    # and, at small amplitude, the linear EPMC: det(K_t − ω²M + iω(C − 2ξωM)) = 0
    phi = scipy.linalg.eigh(K, system.mass)[1][:, 0]
    assert abs(xi0 - phi @ system.damping @ phi / (2 * om0)) < 1e-14

    def det(z):
        w, xi = z
        d = np.linalg.det(K - w * w * system.mass + 1j * w * (system.damping - 2 * xi * w * system.mass))
        return [d.real, d.imag]

    w_lin, xi_lin = scipy.optimize.fsolve(det, [om0, xi0], xtol=1e-14)
    assert abs(curve.omega[0] - w_lin) < 1e-9 and abs(curve.damping_ratio[0] - xi_lin) < 1e-11
    assert curve.omega[-1] < curve.omega[0] - 0.5 and curve.damping_ratio.max() > 1.5 * xi0
    worst = 0.0
    for i in range(len(curve)):
        s = curve.solution(i)
        tau = np.arange(512) * s.period / 512
        v = s.velocity(tau)
        e_c = s.period * np.mean(np.einsum("it,ij,jt->t", v, system.damping, v))
        e_in = s.period * 2.0 * s.damping_ratio * s.omega * np.mean(np.einsum("it,ij,jt->t", v, system.mass, v))
        worst = max(worst, abs(e_c + s.dissipated_energy() - e_in) / e_in)
    assert worst < 5e-12  # measured 6.6e-13


def test_a_linear_system_has_its_eigenfrequencies_and_modal_damping_ratios_for_every_mode():
    M = np.diag([1.0, 2.0, 0.5])
    K = np.array([[3.0, -1.0, 0.0], [-1.0, 2.5, -0.7], [0.0, -0.7, 1.2]])
    alpha, beta = 0.01, 0.02
    system = hbcore.System(mass=M, damping=alpha * M + beta * K, stiffness=K)
    w = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))
    for k in range(3):
        curve = hbcore.nonlinear_mode(system, [0.1, 1.0, 10.0], hbcore.FourierBasis(3), mode=k)
        np.testing.assert_allclose(curve.omega, w[k], rtol=5e-15)  # measured 5.6e-16
        np.testing.assert_allclose(curve.damping_ratio, (alpha / w[k] + beta * w[k]) / 2, rtol=5e-15)  # 8.9e-16
        # the orbit is the mode shape on the first harmonic alone
        assert not curve.coefficients[:, :, 3:].any() and not curve.coefficients[:, :, 0].any()  # exactly


def test_the_analytic_jacobian_of_the_mode_problem_equals_central_differences():
    M = np.diag([1.0, 1.5])
    system = hbcore.System(mass=M, damping=0.03 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                           nonlinearities=[hbcore.Nonlinearity("0.7*x**3 + 0.2*x**2*v", direction=[1.0, -1.0])])
    hb = hbcore.HBProblem(system, hbcore.FourierBasis(4))
    for definition in ("all", "first"):
        ext = mode_problem(hb, phase_dof=1, definition=definition, scale=3.0)
        rng = np.random.default_rng(1)
        y = np.concatenate([rng.normal(size=hb.n_unknowns) * 0.3, [1.3, 0.04]])
        lam = np.log(0.8)
        J = ext.jacobian(y, lam)
        h = 1e-6
        fd = np.column_stack([(ext.residual(y + h * e, lam) - ext.residual(y - h * e, lam)) / (2 * h)
                              for e in np.eye(y.size)])
        assert np.abs(J - fd).max() < 2e-10 * np.abs(J).max()  # measured 2.1e-11 relative
        d_fd = (ext.residual(y, lam + h) - ext.residual(y, lam - h)) / (2 * h)
        assert np.abs(ext.dlam(y, lam) - d_fd).max() < 1e-8 * np.abs(d_fd).max()  # measured 1.7e-9


def test_a_mode_point_is_an_ordinary_orbit_of_the_self_excited_system_and_measures_its_amplitude():
    system = duffing(0.5, c=0.02, c3=0.1)
    amps = [0.1, 1.0, 2.0]
    for definition in ("all", "first"):
        curve = hbcore.nonlinear_mode(system, amps, hbcore.FourierBasis(9), definition=definition)
        for i, a in enumerate(amps):
            s = curve.solution(i)
            assert isinstance(s, ModeSolution) and isinstance(s, hbcore.Solution) and s.success
            assert s.free_system is system and s.mode == 0 and s.amplitude_definition == definition
            assert s.modal_amplitude == a and s.damping_ratio == curve.damping_ratio[i] and s.omega == curve.omega[i]
            assert modal_amplitude(s.coefficients, 1.0 * np.eye(1), definition) == pytest.approx(a, rel=1e-13)
            # its problem: C − 2ξωM, where the coefficients solve the ordinary HB equations
            assert isinstance(s.problem, hbcore.HBProblem)
            np.testing.assert_allclose(s.problem.system.damping, 0.02 - 2 * s.damping_ratio * s.omega)
            assert np.abs(s.problem.residual(s.coefficients.ravel(), s.omega)).max() < 1e-11
        # the other definition of the same orbit: smaller for 'first' (the higher harmonics left out)
        other = "first" if definition == "all" else "all"
        a_other = modal_amplitude(curve.coefficients, np.eye(1), other)
        assert (a_other < curve.amplitude).all() if other == "first" else (a_other > curve.amplitude).all()
    assert harmonic_weights(5, "first").tolist() == [0, 1, 1, 0, 0]


def test_a_fold_of_omega_is_located_where_domega_da_vanishes():
    """x'' + x − x³ + x⁵: softening then hardening, one minimum of ω(a) (one harmonic: near a² = 0.6)."""
    system = hbcore.System(mass=1.0, damping=0.0, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("-x**3 + x**5")])
    basis = hbcore.FourierBasis(15)
    curve = hbcore.nonlinear_mode(system, np.linspace(0.3, 1.2, 10), basis)
    (fold,) = curve.folds
    assert fold.located and 0.6 < fold.value < 0.9 and curve.amplitude[fold.index] <= fold.value
    near = hbcore.nonlinear_mode(system, fold.value * np.array([1 - 1e-4, 1.0, 1 + 1e-4]), basis)
    assert abs(near.omega[1] - fold.omega) < 1e-12 and near.omega[0] > fold.omega < near.omega[2]
    # a minimum: the first-order terms of ω(a_f ± δ) − ω(a_f) cancel; the ratio below is the cubic
    # term's (measured 1.2e-4, proportional to δ); a fold misplaced by Δa would add 2Δa/δ to it
    assert abs((near.omega[2] - near.omega[0]) / (near.omega[2] - 2 * near.omega[1] + near.omega[0])) < 5e-4


def test_the_curve_reads_as_every_curve_and_plots_two_axes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    curve = hbcore.nonlinear_mode(duffing(0.5, c=0.02), np.geomspace(0.05, 1.0, 6), hbcore.FourierBasis(5))
    rows = curve.table()
    assert list(rows[0])[:3] == ["amplitude", "omega", "rms"] and rows[2]["damping_ratio"] == curve.damping_ratio[2]
    assert curve.parameter == "amplitude" and curve.values is curve.amplitude and curve.status == "CONVERGED"
    ax_w, ax_x = curve.plot()
    assert ax_w.get_xscale() == "log" and ax_x.get_yaxis().get_label().get_text() == "modal damping ratio ξ"
    np.testing.assert_array_equal(ax_w.get_lines()[0].get_ydata(), curve.omega)
    np.testing.assert_array_equal(ax_x.get_lines()[0].get_ydata(), curve.damping_ratio)
    path = curve.to_csv(tmp_path / "mode.csv")
    assert path.read_text().splitlines()[0].startswith("amplitude,omega,rms")


def test_unconverged_points_are_nan_with_their_status():
    # x'' + x − x³: no periodic orbit beyond the separatrix (peak displacement 1, a ≈ 0.94)
    curve = hbcore.nonlinear_mode(duffing(-1.0, c=0.02), [0.1, 0.5, 1.5, 2.0], hbcore.FourierBasis(7))
    bad = ~curve.converged
    assert bad.any() and curve.converged[0] and curve.status == "PARTIAL" and not curve.success
    assert np.isnan(curve.omega[bad]).all() and np.isnan(curve.damping_ratio[bad]).all()
    assert np.isnan(curve.rms[bad]).all() and np.isfinite(curve.raw_coefficients[bad]).all()
    assert {str(s) for s in np.asarray(curve.point_status)[bad]} <= {"MAX_ITER", "STAGNATED", "LINE_SEARCH"}
    s = curve.solution(int(np.argmax(bad)))
    assert not s.success and s.problem is None and s.last_iterate is not None


@pytest.mark.parametrize("amplitudes, match", [
    ([0.1, 0.0, 1.0], r"`amplitudes` must be positive .*got min 0.0"),
    ([-1.0, 1.0], r"`amplitudes` must be positive"),
    ([0.1, 0.5, 0.5], r"`amplitudes` must be strictly increasing, got 0.5 followed by 0.5 at index 2"),
    ([1.0, 0.1], r"strictly increasing, got 1.0 followed by 0.1"),
    ([[0.1, 0.2]], r"`amplitudes` must be a non-empty 1-D array"),
    ([], r"`amplitudes` must be a non-empty 1-D array"),
    ([0.1, float("nan")], r"`amplitudes`"),
])
def test_bad_amplitudes_are_refused(amplitudes, match):
    with pytest.raises(hbcore.ArgumentError, match=match):
        hbcore.nonlinear_mode(duffing(1.0), amplitudes)


def test_bad_mode_system_and_options_are_refused():
    lin = hbcore.System(mass=np.eye(2), damping=np.zeros((2, 2)), stiffness=np.diag([1.0, 4.0]))
    for mode in (2, -1, True, 0.5):
        with pytest.raises(hbcore.ArgumentError, match=r"`mode` must be an integer in 0\.\.1 .*n_dof = 2"):
            hbcore.nonlinear_mode(lin, [0.1], mode=mode)
    forced = duffing(1.0).replace(forcing={"cos": {1: 0.3}, "const": 0.1})
    with pytest.raises(hbcore.ArgumentError, match=r"`system` is forced: .*cos \{1: \[0.3\]\}.*forcing=None"):
        hbcore.nonlinear_mode(forced, [0.1])
    with pytest.raises(hbcore.ArgumentError, match=r"`definition` must be one of \['all', 'first'\], got 'peak'"):
        hbcore.nonlinear_mode(duffing(1.0), [0.1], definition="peak")
    with pytest.raises(hbcore.ArgumentError, match=r"`basis.subharmonic` must be 1"):
        hbcore.nonlinear_mode(duffing(1.0), [0.1], hbcore.FourierBasis(3, 2))
    timed = hbcore.System(mass=1.0, damping=0.0, stiffness=1.0,
                          nonlinearities=[hbcore.Nonlinearity("x**3*cos(phi)")])
    with pytest.raises(hbcore.ArgumentError, match=r"depends on the load phase"):
        hbcore.nonlinear_mode(timed, [0.1])
    unstable = hbcore.System(mass=1.0, damping=0.0, stiffness=-1.0)
    with pytest.raises(hbcore.ArgumentError, match=r"no positive frequency"):
        hbcore.nonlinear_mode(unstable, [0.1])


def test_the_synthesis_of_a_linear_mode_is_the_linear_resonance_curve():
    """x'' + 2ζx' + x = f cos Ωτ: a = f/√((1 − Ω²)² + (2ζΩ)²) exactly, at any Ω and at the mode's
    amplitudes."""
    zeta, f = 0.05, 0.3
    linear = hbcore.System(mass=1.0, damping=2 * zeta, stiffness=1.0)
    mode = hbcore.nonlinear_mode(linear, np.geomspace(0.1, 4.0, 12), hbcore.FourierBasis(3))
    omegas = np.linspace(0.5, 1.5, 101)
    syn = mode.forced_response([f], omegas)
    exact = f / np.sqrt((1 - syn.omega**2) ** 2 + (2 * zeta * syn.omega) ** 2)
    inside = (exact > 0.1) & (exact < 4.0)  # the roots inside the mode's amplitude range, one per Ω
    assert syn.n_points == inside.sum() == (f / np.sqrt((1 - omegas**2) ** 2 + (2 * zeta * omegas) ** 2) > 0.1).sum()
    np.testing.assert_allclose(syn.amplitude, exact, rtol=2e-14)  # measured 3.1e-15
    assert (syn.branch == np.where(syn.omega < 1.0, -1, 1)).all() and (np.diff(syn.branch) >= 0).all()
    np.testing.assert_allclose(syn.phase, np.angle(1 - syn.omega**2 + 2j * zeta * syn.omega), rtol=1e-15)
    # at the mode's own amplitudes: Ω² = 1 − 2ζ² ± √((f/a)² − 4ζ²(1 − ζ²)), both sides of the peak
    pts = mode.forced_response(np.array([1j * f]))  # the phase of the force does not matter
    a = pts.amplitude
    root = np.sqrt((f / a) ** 2 - 4 * zeta**2 * (1 - zeta**2))
    np.testing.assert_allclose(pts.omega**2, 1 - 2 * zeta**2 + pts.branch * root, rtol=5e-15)  # 6.7e-16
    np.testing.assert_allclose(pts.rms, a / np.sqrt(2), rtol=2e-15)
    # solution(i): the mode's point at the response's amplitude; none between the mode's points
    k = int(np.flatnonzero(mode.amplitude == a[3])[0])
    assert pts.solution(3).modal_amplitude == mode.solution(k).modal_amplitude == a[3]
    with pytest.raises(ValueError, match="between the mode's amplitudes"):
        syn.solution(50)
    with pytest.raises(hbcore.ArgumentError, match=r"`force` must be 1 finite numbers"):
        mode.forced_response([1.0, 2.0])


def test_the_synthesis_of_a_hardening_mode_has_both_branches_between_its_folds():
    system = duffing(0.5, c=0.01)
    mode = hbcore.nonlinear_mode(system, np.geomspace(1e-3, 2.0, 80), hbcore.FourierBasis(9))
    syn = mode.forced_response([0.02], [0.9, 1.2, 1.6])
    counts = [int((syn.omega == om).sum()) for om in (0.9, 1.2, 1.6)]
    assert counts == [1, 3, 1]
    # along the curve: below the mode's frequency by increasing a, then above it by decreasing a
    low, high = syn.amplitude[syn.branch < 0], syn.amplitude[syn.branch > 0]
    assert (np.diff(low) > 0).all() and (np.diff(high) < 0).all()
    assert ((syn.omega < syn.modal_frequency) == (syn.branch < 0)).all()


def test_an_internal_resonance_is_crossed_by_arclength_and_its_turns_are_located():
    """Two DOFs, linear modes 1 and 3.3: the first mode hardens into 3:1 resonance with the second
    (3ω ≈ 3.3): its third harmonic grows, the amplitude turns back twice (a tongue) and the
    backbone goes on above it.  The natural steps cannot pass; the arclength crossing does."""
    th = np.pi / 6
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    K = R @ np.diag([1.0, 3.3**2]) @ R.T
    system = hbcore.System(mass=np.eye(2), damping=np.zeros((2, 2)), stiffness=K,
                           nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])
    amps, basis = np.geomspace(0.1, 3.0, 30), hbcore.FourierBasis(7)
    curve = hbcore.nonlinear_mode(system, amps, basis)
    assert curve.success and (np.diff(curve.omega) > 0).all()
    turns = [p for p in curve.special_points if p.kind == "internal_resonance"]
    assert len(turns) == 2 and all(p.located for p in turns) and not curve.folds
    third = curve.shares[:, 2]  # harmonic 3's share of a²
    before, after = turns[0].index, turns[0].index + 1
    assert third[before] > 0.3 and third[after] < 0.01 and third[:before - 5].max() < 1e-3
    assert turns[1].value < turns[0].value < curve.amplitude[after]  # up, back down, up again
    # each turn is a fold of the curve in a: the square EPMC Jacobian is singular there
    ext = mode_problem(hbcore.HBProblem(system, basis), phase_dof=int(np.argmax(np.abs(R[:, 0]))),
                       scale=float(np.max(np.diag(K))))
    for p in turns:
        y = np.concatenate([p.coefficients.ravel() / p.value, [p.omega, 0.0]])
        sv = np.linalg.svd(ext.jacobian(y, np.log(p.value)), compute_uv=False)
        assert sv[-1] / sv[0] < 5e-16  # measured 4.6e-17, 3.8e-17 (a regular point: 2.1e-2)
        assert np.abs(ext.residual(y, np.log(p.value))).max() < 5e-11  # measured 8.2e-12
        assert abs(3 * p.omega / 3.3 - 1) < 1e-2  # 3:1 with the (slightly hardened) second mode: 5e-3
    # without the crossing the march cannot pass the tongue: every point beyond it fails
    plain = hbcore.nonlinear_mode(system, amps, basis, arclength=False)
    assert plain.converged[:after].all() and not plain.converged[after:].any()


def test_points_newton_wrote_with_negative_frequency_are_reported_time_reversed():
    """(ω, ξ) and (−ω, −ξ) with the sine coefficients negated are one orbit; Newton converged onto
    the second writing on NLvib's friction chain (51 amplitudes: every point).  Reported with
    ω > 0, they equal the points of a grid on which Newton found the first writing (the shared
    end amplitude a = 10: measured equal to 1e-12).  Before, 50 of the 51 came out with ω < 0."""
    import pathlib
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "examples"))
    import nlvib_friction_mode as ex

    basis = hbcore.FourierBasis(21, n_samples=2**10)
    fine = hbcore.nonlinear_mode(ex.system("sign"), 10 ** np.linspace(-1.5, 1.0, 51), basis)
    coarse = hbcore.nonlinear_mode(ex.system("sign"), 10 ** np.linspace(-1.5, 1.0, 14), basis)
    ok = fine.converged
    assert ok.all() and np.all(fine.omega > 0) and np.all(fine.damping_ratio > 0)
    # the first amplitude, which the viscous start (tanh's linearisation) does not reach, is filled
    # in by sub-steps down from the first converged one: the same point down either grid
    # (measured 2e-13 apart), on the stuck mode's frequency (25.298, the next points' value)
    assert coarse.converged.all()
    assert fine.omega[0] == pytest.approx(coarse.omega[0], rel=1e-10)
    assert fine.damping_ratio[0] == pytest.approx(coarse.damping_ratio[0], rel=1e-7)
    assert abs(fine.omega[0] - fine.omega[1]) < 1e-3
    assert fine.omega[-1] == pytest.approx(coarse.omega[-1], rel=1e-10)
    assert fine.damping_ratio[-1] == pytest.approx(coarse.damping_ratio[-1], rel=1e-8)
    # the same orbit up to the half-period shift the phase condition leaves free (odd harmonics
    # negated): equal harmonic amplitudes
    np.testing.assert_allclose(fine.solution(50).amplitudes, coarse.solution(13).amplitudes, atol=1e-10)
