"""Quasi-periodic responses on the torus: basis, Jacobian, rational limit, superposition, time domain."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore.torus import QuasiPeriodicProblem

W = (1.0, np.sqrt(2.0))


def duffing(F1=0.3, F2=0.3, alpha=0.1, c=0.2):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {(1, 0): F1, (0, 1): F2}},
                         nonlinearities=[hbcore.Nonlinearity(f"{alpha}*x**3")])


def test_basis_layout_and_aft():
    b = hbcore.TorusBasis((3, 2))
    assert b.n_freq == (2 * 3 + 1) * (2 * 2 + 1) // 2 and b.n_coef == 2 * b.n_freq + 1
    rng = np.random.default_rng(0)
    a = rng.standard_normal(b.n_coef)
    t1, t2 = b.phases()
    assert np.max(np.abs(b.to_time(a) - b.evaluate(a, t1, t2))) < 1e-13
    assert np.max(np.abs(b.to_frequency(b.to_time(a)) - a)) < 5e-15  # measured 4.4e-16
    g = rng.standard_normal(b.n_points)
    assert np.max(np.abs(b.product_matrix(g) @ a - b.to_frequency(g * b.to_time(a)))) < 3e-15  # measured 2.2e-16
    # sin((1, -1)·θ) is stored as −sin((−1, 1)·θ)
    p, sign = b.index(1, -1)
    assert tuple(b.k[p]) == (-1, 1) and sign == -1
    assert hbcore.TorusBasis(10).n_coef == 441


def test_jacobian_and_frequency_derivatives_match_finite_differences():
    law = hbcore.Nonlinearity("0.3*x**3 + 0.1*x**2*v + 0.2*tanh(v)*sin(phi)")
    pr = QuasiPeriodicProblem(duffing().replace(nonlinearities=[law]), hbcore.TorusBasis((3, 2)))
    a = 0.3 * np.random.default_rng(1).standard_normal(pr.n_unknowns)
    h = 1e-6
    J = pr.jacobian(a, W)
    Jfd = np.array([(pr.residual(a + h * e, W) - pr.residual(a - h * e, W)) / (2 * h) for e in np.eye(a.size)]).T
    assert np.max(np.abs(J - Jfd)) < 2e-8  # measured 1.5e-9 (finite differences)
    for i in (0, 1):
        dw = np.eye(2)[i] * h
        fd = (pr.residual(a, np.add(W, dw)) - pr.residual(a, np.subtract(W, dw))) / (2 * h)
        assert np.max(np.abs(pr.domega(a, W, i) - fd)) < 6e-8  # measured 5.7e-9 (finite differences)


def test_linear_system_is_exact_superposition():
    sys = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0,
                        forcing={"cos": {(1, 0): 1.0}, "sin": {(0, 1): 0.5, (1, -1): 0.2}})
    sol = hbcore.solve_quasiperiodic(sys, W, hbcore.TorusBasis((2, 2)))
    assert isinstance(sol, hbcore.TorusSolution) and sol.success

    def H(om):
        return 1.0 / (1.0 - om ** 2 + 0.1j * om)

    t = np.linspace(0.0, 80.0, 1001)
    w3 = W[0] - W[1]
    exact = ((H(W[0]) * np.exp(1j * W[0] * t)).real + 0.5 * (-1j * H(W[1]) * np.exp(1j * W[1] * t)).real
             + 0.2 * (-1j * H(w3) * np.exp(1j * w3 * t)).real)
    assert np.max(np.abs(sol.displacement(t) - exact)) < 6e-14  # measured 5.3e-15
    assert abs(sol.amplitude(1, 0) - abs(H(W[0]))) < 1e-14
    assert abs(sol.amplitude(0, 1) - 0.5 * abs(H(W[1]))) < 1e-14


def test_rational_ratio_equals_subharmonic_periodic_solution():
    """ω2/ω1 = 3/2: the torus solution along θ = ωτ is the 1-D solution with ν = 2 at Ω = ω1;
    the difference falls with the box size (measured 1.2e-4, 5.6e-6, 1.1e-7 at N = 4, 6, 8)."""
    torus = duffing()
    periodic = hbcore.System(mass=1.0, damping=0.2, stiffness=1.0, forcing={"cos": {1: 0.3, 1.5: 0.3}},
                             nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    ref = hbcore.solve(periodic, 1.0, hbcore.FourierBasis(30, subharmonic=2))
    assert ref.success
    t = np.linspace(0.0, 4.0 * np.pi, 501)
    errs = []
    for n in (4, 6, 8):
        sol = hbcore.solve_quasiperiodic(torus, (1.0, 1.5), hbcore.TorusBasis(n))
        assert sol.success
        errs.append(np.max(np.abs(sol.displacement(t) - ref.displacement(t))))
    assert errs[-1] < 5e-7
    assert errs[0] > errs[1] > errs[2]


def test_weakly_nonlinear_two_tone_against_long_time_integration():
    """Duffing, two incommensurate tones (ω2/ω1 = √2).  DOP853 from rest (rtol 1e-10) to t = 1300;
    the transient decays like e^{−0.1 t} (e^{−30} by t = 300).  Pointwise on [300, 400], and the
    rms as a Hann-window time average over [300, 300 + T]: T = 500 and 1000 agree to < 1e-6
    (measured 2.3e-7 and 5e-8 from the torus rms), so the average is converged."""
    sol = hbcore.solve_quasiperiodic(duffing(), W, hbcore.TorusBasis(8))
    assert sol.success

    def f(t, y):
        return [y[1], 0.3 * np.cos(W[0] * t) + 0.3 * np.cos(W[1] * t) - 0.2 * y[1] - y[0] - 0.1 * y[0] ** 3]

    r = solve_ivp(f, (0.0, 1300.0), [0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    tt = np.linspace(300.0, 400.0, 4001)
    assert np.max(np.abs(r.sol(tt)[0] - sol.displacement(tt))) < 1e-6
    rms = {}
    for T in (500.0, 1000.0):
        tt = np.linspace(300.0, 300.0 + T, int(40 * T) + 1)
        w = np.sin(np.pi * (tt - 300.0) / T) ** 2
        rms[T] = np.sqrt(np.sum(w * r.sol(tt)[0] ** 2) / np.sum(w))
    assert abs(rms[500.0] - rms[1000.0]) < 1e-6
    assert abs(rms[1000.0] - sol.rms) < 5e-7  # measured 5.2e-8
    # a nonlinear system mixes: the combination tone 2ω1 − ω2 is present, tiny but real
    assert 1e-4 < sol.amplitude(2, -1) < 1e-1


def test_phase_spellings_agree():
    """``phi`` in a Nonlinearity is θ2 on the torus; TorusNonlinearity spells both phases."""
    base = duffing()
    a = hbcore.Nonlinearity("0.1*x**3 + 0.2*x*cos(phi)")
    b = hbcore.TorusNonlinearity("0.1*x**3 + 0.2*x*cos(phi2)")
    sa = hbcore.solve_quasiperiodic(base.replace(nonlinearities=[a]), W, hbcore.TorusBasis(6))
    sb = hbcore.solve_quasiperiodic(base.replace(nonlinearities=[b]), W, hbcore.TorusBasis(6))
    assert sa.success and sb.success
    assert np.max(np.abs(sa.coefficients - sb.coefficients)) < 1e-12
    c = hbcore.TorusNonlinearity("0.1*x**3 + 0.2*x*cos(phi1)")
    sc = hbcore.solve_quasiperiodic(base.replace(nonlinearities=[c]), W, hbcore.TorusBasis(6))
    assert sc.success and abs(sc.rms - sa.rms) > 1e-3  # modulation at ω1 is another system


def test_sweep_matches_single_solves():
    omegas = np.linspace(0.6, 1.4, 9)
    fr = hbcore.quasiperiodic_response(duffing(), omegas, W[1], hbcore.TorusBasis(5))
    assert isinstance(fr, hbcore.TorusResponse)
    assert fr.success and fr.omega1.shape == (9,) and np.all(fr.omega2 == W[1])
    one = hbcore.solve_quasiperiodic(duffing(), (omegas[4], W[1]), hbcore.TorusBasis(5))
    assert abs(fr.rms[4] - one.rms) < 3e-14  # measured 2.8e-15
    # the response peaks near the linear resonance in the swept tone
    assert 0.9 < omegas[np.argmax(fr.amplitude(1, 0))] < 1.3


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="ω1 = ω2"):
        hbcore.solve_quasiperiodic(duffing(), (1.0, 1.0))
    with pytest.raises(ValueError, match="omegas"):
        hbcore.solve_quasiperiodic(duffing(), (1.0, -2.0))
    with pytest.raises(ValueError, match="outside the basis"):
        hbcore.solve_quasiperiodic(duffing().replace(forcing={"cos": {(7, 0): 1.0}}), W, hbcore.TorusBasis(3))
    with pytest.raises(hbcore.DeclarationError, match="solve_quasiperiodic"):
        hbcore.solve(duffing(), 1.0)
    with pytest.raises(hbcore.DeclarationError, match="pair of integers"):
        hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {(1.5, 0): 1.0}})
    with pytest.raises(ValueError, match="exactly one"):
        hbcore.quasiperiodic_response(duffing(), 1.0, 2.0)
