"""Elements with several inputs: 2-D friction contact with a varying normal load, radial rub."""

import numpy as np
import pytest

import hbcore
from hbcore_contact.contact2d import FrictionContact2D, RadialRub
from hbcore_contact.jenkins import Jenkins
from hbcore_contact.reference import rub_periodic

M1, C1, K1, F1 = 1.0, 0.05, 1.0, 0.6          # tangential oscillator
M2, C2, K2 = 1.0, 0.1, 4.0                    # normal DOF
KT, KN, MU = 5.0, 10.0, 0.3


def _contact_system(P0, P2):
    el = FrictionContact2D(np.eye(2), kt=KT, kn=KN, mu=MU, gap=0.0)
    return hbcore.System(mass=np.diag([M1, M2]), damping=np.diag([C1, C2]), stiffness=np.diag([K1, K2]),
                         forcing={"cos": {1: np.array([F1, P2])}, "const": np.array([0.0, P0])},
                         nonlinearities=[el])


def _fd(problem, a, omega, h=1e-7):
    J = np.empty((a.size, a.size))
    for j in range(a.size):
        e = np.zeros(a.size)
        e[j] = h
        J[:, j] = (problem.residual(a + e, omega) - problem.residual(a - e, omega)) / (2 * h)
    return J


@pytest.mark.parametrize("omega", [0.8, 1.0, 1.3])
def test_normal_load_from_the_contact_reproduces_the_prescribed_load_oscillator(omega):
    """Normal motion imposed (linear while in contact: closed form) -> the 1-D oscillator with N(τ)."""
    P0, P2 = 2.0, 1.5
    basis = hbcore.FourierBasis(15, n_samples=1024)
    sol2 = hbcore.solve(_contact_system(P0, P2), omega, basis)
    assert sol2.success
    Z = K2 + KN - M2 * omega**2 + 1j * C2 * omega
    X0, X1 = P0 / (K2 + KN), P2 / Z
    assert X0 > abs(X1)                         # never lifts off: N(τ) = kn·x_n(τ) exactly

    def N(phi):
        return KN * (X0 + np.real(X1 * np.exp(1j * phi)))

    one = hbcore.System(mass=M1, damping=C1, stiffness=K1, forcing={"cos": {1: F1}},
                        nonlinearities=[Jenkins(KT, MU, load=N)])
    sol1 = hbcore.solve(one, omega, basis)
    assert sol1.success
    assert np.max(np.abs(sol2.coefficients[1, :3] - [X0, -X1.imag, X1.real])) < 1e-15  # measured 1.4e-17
    assert np.max(np.abs(sol2.coefficients[0] - sol1.coefficients[0])) < 2e-14  # measured 1.6e-15
    # and the slider does slip somewhere: the load variation matters
    p = hbcore.HBProblem(one, sol1.basis)
    assert np.any(p.element_samples(sol1.coefficients.ravel(), omega)[0][2].d_x == 0)


def test_lift_off_and_the_consistent_tangent():
    P0, P2 = 0.5, 3.0                           # the normal coordinate leaves the contact
    system = _contact_system(P0, P2)
    basis = hbcore.FourierBasis(5, n_samples=256)
    sol = hbcore.solve(system, 1.0, basis)
    assert sol.success
    p = hbcore.HBProblem(system, basis)
    X, V, forces = p.element_samples(sol.coefficients.ravel(), 1.0)[0]
    open_ = X[1] < 0
    assert open_.any() and (~open_).any()
    assert np.all(forces.force[:, open_] == 0.0)           # no normal load, no friction
    assert np.all(np.abs(forces.force[0]) <= MU * forces.force[1] + 1e-12)
    a = sol.coefficients.ravel() + 1e-3 * np.random.default_rng(1).standard_normal(sol.coefficients.size)
    J = p.jacobian(a, 1.0)
    assert np.max(np.abs(J - _fd(p, a, 1.0))) < 7e-10 * np.max(np.abs(J))  # measured 6.8e-11 relative


def test_element_tangent_vs_finite_differences():
    el = FrictionContact2D(np.eye(2), kt=KT, kn=KN, mu=MU, gap=0.0)
    K = 64
    t = 2 * np.pi * np.arange(K) / K
    X = np.stack([0.4 * np.cos(t) + 0.1 * np.sin(2 * t), 0.3 + 0.5 * np.cos(t + 0.4)])
    G = el.evaluate_inputs(X, None, None).tangent_x.toarray()
    h = 1e-7
    fd = np.empty((2 * K, 2 * K))
    for j in range(2 * K):
        e = np.zeros(2 * K)
        e[j] = h
        fp = el.evaluate_inputs(X + e.reshape(2, K), None, None).force.ravel()
        fm = el.evaluate_inputs(X - e.reshape(2, K), None, None).force.ravel()
        fd[:, j] = (fp - fm) / (2 * h)
    assert np.max(np.abs(fd - G)) < 8e-9 * KN  # measured 7.5e-10 KN


def test_bad_directions_and_parameters_are_named():
    with pytest.raises(hbcore.DeclarationError, match=r"directions.*\(n_dof, 2\)"):
        FrictionContact2D(np.ones(3), kt=1, kn=1, mu=0.1)
    with pytest.raises(hbcore.DeclarationError, match="zero"):
        RadialRub(np.zeros((2, 2)), kn=1, gap=0.1)
    with pytest.raises(hbcore.DeclarationError, match="kn"):
        RadialRub(np.eye(2), kn=-1, gap=0.1)
    with pytest.raises(hbcore.DeclarationError, match="directions"):
        hbcore.System(mass=np.eye(3), damping=np.eye(3), stiffness=np.eye(3),
                      nonlinearities=[RadialRub(np.eye(2), kn=1, gap=0.1)])


def _rotor(mu=0.1):
    rub = RadialRub(np.eye(2), kn=20.0, gap=0.8, mu=mu, eps=0.05)
    system = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.diag([1.0, 1.4]),
                           forcing={"cos": {1: np.array([0.15, 0.0])}, "sin": {1: np.array([0.0, 0.15])}},
                           nonlinearities=[rub])
    return rub, system


def test_rub_jacobian_vs_finite_differences():
    rub, system = _rotor()
    basis = hbcore.FourierBasis(5, n_samples=256)
    p = hbcore.HBProblem(system, basis)
    sol = hbcore.frequency_response(system, np.linspace(0.8, 1.05, 6), basis).solution(5)
    assert sol.success
    a = sol.coefficients.ravel()
    J = p.jacobian(a, 1.05)
    assert np.max(np.abs(J - _fd(p, a, 1.05))) < 1.5e-9 * np.max(np.abs(J))  # measured 1.4e-10 relative
    h = 1e-6
    dO = (p.residual(a, 1.05 + h) - p.residual(a, 1.05 - h)) / (2 * h)
    assert np.max(np.abs(p.domega(a, 1.05) - dO)) < 6e-10 * np.max(np.abs(dO))  # measured 6.1e-11 relative


def test_rub_against_a_time_domain_run():
    rub, system = _rotor()
    omega = 1.05
    basis = hbcore.FourierBasis(25, n_samples=1024)
    fr = hbcore.frequency_response(system, np.linspace(0.8, omega, 6), basis)   # up to the rub
    sol = fr.solution(5)
    assert fr.converged.all()
    r = np.hypot(*sol.basis.to_time(sol.coefficients))
    assert r.max() > rub.gap > r.min()                        # intermittent rub
    q0 = sol.basis.to_time(sol.coefficients)[:, 0]
    v0 = omega * sol.basis.to_time(sol.basis.differentiate(sol.coefficients))[:, 0]
    ref = rub_periodic(system.mass, system.damping, system.stiffness, {"cos": {1: [0.15, 0.0]}, "sin": {1: [0.0, 0.15]}},
                       omega, rub.force_on_dofs, start=(q0, v0), transient_periods=5)
    assert ref.success
    err = np.max(np.abs(sol.rms - ref.rms()) / ref.rms())
    assert err < 3e-5  # measured 3.1e-6
