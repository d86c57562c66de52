"""Maxwell element (spring k in series with a dashpot c): a linear element with memory.

Closed forms: the settled force is the complex stiffness ``H(iω) = k·iωc/(k + iωc)`` times the
displacement; the Floquet multipliers are the eigenvalues of ``expm(A T)`` of the equivalent
augmented linear ODE in ``(q, q', f)`` with ``f' = k·wᵀq' − (k/c)·f``.  Hill's method gets them
exactly by linearising the element with its internal state; without the element's hybrid law it
uses the full velocity tangent ``tangent_v`` frozen at the harmonics (first order in the
exponent), whose selected exponents are those of the element's zero-frequency limit, a dashpot.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import hbcore
from hbcore_contact.maxwell import Maxwell

sys.path.insert(0, str(Path(__file__).parent))
from test_contact2d import _fd  # noqa: E402

K_EL, C_EL, OMEGA = 0.5, 0.3, 1.2


def _one_dof(element=None):
    el = element if element is not None else Maxwell(K_EL, C_EL)
    return hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.1}}, nonlinearities=[el])


def _two_dof():
    K = np.array([[40.0, -40.0], [-40.0, 640.0]])
    return hbcore.System(mass=np.diag([0.02, 1.0]), damping=0.002 * K, stiffness=K,
                         forcing={"cos": {1: np.array([0.0, 10.0])}},
                         nonlinearities=[Maxwell(200.0, 2.0, direction=[1.0, 0.0])])


def _augmented(system):
    """``A`` of ``(q, q', f)``: M q'' + C q' + K q + w f = p, f' = k wᵀq' − (k/c) f."""
    M = np.atleast_2d(system.mass)
    C = np.atleast_2d(system.damping)
    K = np.atleast_2d(system.stiffness)
    el = system.nonlinearities[0]
    n = K.shape[0]
    w = np.ones(1) if el.direction is None else el.direction
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n + 1, 2 * n + 1))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -Minv @ K
    A[n:2 * n, n:2 * n] = -Minv @ C
    A[n:2 * n, 2 * n] = -Minv @ w
    A[2 * n, n:2 * n] = el.stiffness * w
    A[2 * n, 2 * n] = -el.stiffness / el.damping
    return A


def _match(a, b):
    """Largest distance from a multiplier of ``a`` to its nearest in ``b`` (both ways)."""
    a, b = np.asarray(a), np.asarray(b)
    return max(max(np.min(np.abs(b - x)) for x in a), max(np.min(np.abs(a - x)) for x in b))


def test_settled_force_is_the_complex_stiffness():
    el = Maxwell(K_EL, C_EL)
    sol = hbcore.solve(_one_dof(el), OMEGA, hbcore.FourierBasis(3, n_samples=64))
    assert sol.success
    X = 0.1 / (1.0 - OMEGA**2 + 1j * OMEGA * 0.02 + el.complex_stiffness(OMEGA))
    # layout (a0, s1, c1, ...): x = Re(X e^{iΩτ}) = Re X cos − Im X sin
    assert abs(sol.coefficients[0, 2] - X.real) < 1e-14 and abs(sol.coefficients[0, 1] + X.imag) < 1e-14
    assert np.max(np.abs(sol.coefficients[0, 3:])) < 1e-14
    assert sol.n_iter <= 2  # linear: the consistent tangent makes it one Newton step


def test_jacobian_against_finite_differences():
    system = _two_dof()
    basis = hbcore.FourierBasis(4, n_samples=32)
    p = hbcore.HBProblem(system, basis)
    rng = np.random.default_rng(0)
    a = 0.01 * rng.standard_normal(p.n_dof * basis.n_coef)
    J = p.jacobian(a, 25.0)
    J = J.toarray() if hasattr(J, "toarray") else J
    fd = _fd(p, a, 25.0, h=1e-6)
    assert np.max(np.abs(J - fd)) < 5e-12 * np.max(np.abs(J))  # measured 4.5e-13 relative


@pytest.mark.parametrize("case", ["1dof", "2dof"])
def test_hill_with_the_internal_state_equals_the_augmented_monodromy(case):
    system, omega = (_one_dof(), OMEGA) if case == "1dof" else (_two_dof(), 25.0)
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(5, n_samples=64))
    fl = hbcore.floquet(sol.problem, sol.coefficients.ravel(), omega, method="hill")
    mu = np.linalg.eigvals(scipy.linalg.expm(_augmented(system) * 2 * np.pi / omega))
    assert fl.multipliers.size == mu.size  # 2 n_dof + 1: the element's state is a Floquet direction
    assert _match(fl.multipliers, mu) < 6e-14  # measured 4e-15 .. 5.8e-15


def test_hill_without_the_hybrid_law_uses_the_velocity_tangent():
    class TangentOnly(Maxwell):
        def events(self):
            return None

    sol = hbcore.solve(_one_dof(TangentOnly(K_EL, C_EL)), OMEGA, hbcore.FourierBasis(5, n_samples=64))
    fl = hbcore.floquet(sol.problem, sol.coefficients.ravel(), OMEGA, method="hill")
    # frozen at harmonic 0, G(0) = c: the exponents of x'' + (0.02 + c) x' + x = 0 (without the
    # tangent_v term they would be those of x'' + 0.02 x' + x = 0)
    lam = np.roots([1.0, 0.02 + C_EL, 1.0])
    assert _match(fl.multipliers, np.exp(lam * 2 * np.pi / OMEGA)) < 1e-14  # measured 0
    exact = np.linalg.eigvals(scipy.linalg.expm(_augmented(_one_dof()) * 2 * np.pi / OMEGA))
    assert _match(fl.multipliers, exact[np.abs(exact) > 1e-2]) > 1e-2  # first order only


def test_simulate_and_refine_meet_the_closed_form():
    system = _one_dof()
    el = system.nonlinearities[0]
    X = 0.1 / (1.0 - OMEGA**2 + 1j * OMEGA * 0.02 + el.complex_stiffness(OMEGA))
    mu = np.linalg.eigvals(scipy.linalg.expm(_augmented(system) * 2 * np.pi / OMEGA))
    ts = hbcore.simulate(system, OMEGA)
    assert ts.success and ts.state0.shape == (3,)
    sol = hbcore.solve(system, OMEGA, hbcore.FourierBasis(3, n_samples=64))
    r = hbcore.refine(sol)
    assert r.status == "CONVERGED"
    for res in (ts, r):
        assert abs(res.coefficients[0, 2] - X.real) < 2e-10 and abs(res.coefficients[0, 1] + X.imag) < 2e-10
        assert _match(res.multipliers, mu) < 2e-10  # measured 2.4e-11 (simulate), 6.8e-12 (refine)


def test_bad_input_and_the_monodromy_method():
    with pytest.raises(hbcore.DeclarationError, match="stiffness"):
        Maxwell(-1.0, 1.0)
    with pytest.raises(hbcore.DeclarationError, match="damping"):
        Maxwell(1.0, 0.0)
    sol = hbcore.solve(_one_dof(), OMEGA, hbcore.FourierBasis(3, n_samples=64))
    with pytest.raises(hbcore.EvaluationError, match="uniform.*hill"):
        hbcore.floquet(sol.problem, sol.coefficients.ravel(), OMEGA, method="monodromy")
