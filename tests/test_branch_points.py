"""Branch points on response branches: detection by the bordered determinant, switching at them.

The reference case is symmetric: two identical Duffing oscillators joined by a coupling spring
and forced alike.  The in-phase orbit ``x₁ = x₂ = x(t)`` solves the single Duffing equation (the
coupling spring is not stretched); an antisymmetric perturbation ``y = x₁ − x₂`` obeys the Hill
equation ``y'' + c y' + (k + 2k_c + 3γ x²) y = 0``, and the symmetric branch has a branch point
(a pitchfork) where that equation has a multiplier ``+1``.  The reference below finds it by
time-domain shooting with the variational equations (scipy, not harmonic balance).
"""

import types

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

import hbcore
from hbcore.analysis.branchpoint import branching_tangents
from hbcore.errors import ArgumentError, ArgumentTypeError

K_GROUND, DAMPING, GAMMA, K_COUPLE, FORCE = 1.0, 0.05, 0.5, 0.02, 0.1


def coupled_duffing():
    """``x_i'' + c x_i' + k x_i + γ x_i³ + k_c (x_i − x_j) = F cos Ωt``, i = 1, 2."""
    K = np.array([[K_GROUND + K_COUPLE, -K_COUPLE], [-K_COUPLE, K_GROUND + K_COUPLE]])
    laws = [hbcore.Nonlinearity("g*x**3", params={"g": GAMMA}, direction=w, name=f"cubic_{i}")
            for i, w in enumerate(([1.0, 0.0], [0.0, 1.0]))]
    return hbcore.System(np.eye(2), DAMPING * np.eye(2), K, forcing={"cos": {1: np.array([FORCE, FORCE])}},
                         nonlinearities=laws)


@pytest.fixture(scope="module")
def symmetric_branch():
    return hbcore.continue_response(coupled_duffing(), (0.8, 1.5), hbcore.FourierBasis(11), branch_points=True)


def _state0(basis, a, omega):
    """``(x(0), x'(0))`` of the HB coefficients ``a`` (n_dof, n_coef)."""
    zero = np.zeros(1)
    return basis.evaluate(a, zero)[..., 0], omega * basis.evaluate(basis.differentiate(a), zero)[..., 0]


def _in_phase_rhs(t, y, omega):
    x, v = y[0], y[1]
    stiff = K_GROUND + 3 * GAMMA * x * x
    A = np.array([[0.0, 1.0], [-stiff, -DAMPING]])
    A_anti = np.array([[0.0, 1.0], [-(stiff + 2 * K_COUPLE), -DAMPING]])
    acc = FORCE * np.cos(omega * t) - DAMPING * v - K_GROUND * x - GAMMA * x ** 3
    return np.concatenate([[v, acc], (A @ y[2:6].reshape(2, 2)).ravel(), (A_anti @ y[6:].reshape(2, 2)).ravel()])


def _antisymmetric_monodromy(omega, y0):
    """Shooting on the in-phase orbit from ``y0``, then the monodromy of the antisymmetric part."""
    period = 2 * np.pi / omega
    for _ in range(20):
        start = np.concatenate([y0, np.eye(2).ravel(), np.eye(2).ravel()])
        end = scipy.integrate.solve_ivp(_in_phase_rhs, (0, period), start, args=(omega,), method="DOP853",
                                        rtol=1e-12, atol=1e-13).y[:, -1]
        r = end[:2] - y0
        if np.linalg.norm(r) < 1e-12:
            return end[6:].reshape(2, 2)
        y0 = y0 - np.linalg.solve(end[2:6].reshape(2, 2) - np.eye(2), r)
    raise AssertionError("the reference shooting did not converge")


def test_branch_point_of_the_symmetric_branch_against_shooting(symmetric_branch):
    br = symmetric_branch
    kinds = [p.kind for p in br.special_points]
    # two folds of the in-phase resonance, a pitchfork on its middle branch and one near the lower fold
    assert kinds.count("fold") == 2 and kinds.count("branch_point") == 2
    bp = max(br.points("branch_point"), key=lambda p: p.value)
    x0, v0 = _state0(br.basis, bp.coefficients[0], bp.value)
    guess = np.array([x0, v0])

    def multiplier_one(omega):
        return np.linalg.det(_antisymmetric_monodromy(omega, guess) - np.eye(2))

    reference = scipy.optimize.brentq(multiplier_one, bp.value - 1e-3, bp.value + 1e-3, xtol=1e-13)
    # measured: |Ω_HB − Ω_ref| = 8e-14 (Nh = 11; 1.3e-13 at Nh = 7)
    assert abs(bp.value - reference) < 1e-11
    # the branch point sits on the symmetric branch: both DOFs move alike there
    assert np.max(np.abs(bp.coefficients[0] - bp.coefficients[1])) < 1e-8  # measured 3.6e-10


def test_switched_branch_is_asymmetric_in_the_time_domain(symmetric_branch):
    br = symmetric_branch
    bp = max(br.points("branch_point"), key=lambda p: p.value)
    new = hbcore.switch_branch(br, bp, max_points=40)
    assert new.n_points == 40 and abs(new.values[0] - bp.value) < 1e-2
    # the tangent of the new branch is antisymmetric (a pitchfork of the symmetry x1 <-> x2)
    fam = br.context.family
    i = bp.index
    t2, info = branching_tangents(fam, np.append(bp.coefficients.ravel(), bp.value),
                                  br.branch.tangent[i] + br.branch.tangent[i + 1])
    nc = br.basis.n_coef
    assert np.linalg.norm(t2[:nc] + t2[nc:2 * nc]) < 1e-8  # measured 4e-10
    assert abs(info["abe"][2]) < 1e-8 * abs(info["abe"][1])  # a22 = 0 by symmetry; measured 1.5e-10
    # one point of the new branch against a time integration of the full 2-DOF system
    j = 30
    a, omega = new.coefficients[j], float(new.omega[j])
    x0, v0 = _state0(new.basis, a, omega)
    K = np.array([[K_GROUND + K_COUPLE, -K_COUPLE], [-K_COUPLE, K_GROUND + K_COUPLE]])

    def rhs(t, y):
        x, v = y[:2], y[2:]
        return np.concatenate([v, FORCE * np.cos(omega * t) - DAMPING * v - K @ x - GAMMA * x ** 3])

    ts = np.linspace(0.0, 2 * np.pi / omega, 101)
    sol = scipy.integrate.solve_ivp(rhs, (0, ts[-1]), np.concatenate([x0, v0]), method="DOP853", rtol=1e-12,
                                    atol=1e-13, t_eval=ts)
    hb = new.basis.evaluate(a, omega * ts)
    assert np.max(np.abs(sol.y[:2] - hb)) < 1e-6  # measured 1.3e-10 (Nh = 11)
    assert np.max(np.abs(sol.y[0] - sol.y[1])) > 1.0  # measured 1.36: one oscillator carries the motion
    # the other side of the pitchfork is the mirror image x1 <-> x2
    mirror = hbcore.switch_branch(br, bp, perturbation=-1e-2, max_points=5)
    assert np.allclose(mirror.coefficients[1][::-1], new.coefficients[1], atol=1e-9)


def test_folds_are_not_branch_points():
    duffing = hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: 0.18}},
                            nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    br = hbcore.continue_response(duffing, (0.5, 2.5), hbcore.FourierBasis(5), branch_points=True)
    assert [p.kind for p in br.special_points] == ["fold", "fold"]
    # the multiplier test alone sees both folds (det J changes sign there); the bordered one does not
    assert np.all(np.sign(br.branch.test_values["_bordered"]) == np.sign(br.branch.test_values["_bordered"][0]))


def _algebraic(residual, jacobian, dlam):
    return types.SimpleNamespace(residual=residual, jacobian=jacobian, dlam=dlam)


@pytest.mark.parametrize("kind, expected", [("transcritical", (1.0, 1.0)), ("pitchfork", (1.0, 0.0))])
def test_branching_equation_on_normal_forms(kind, expected):
    """R = x(λ − x) (branches x = 0 and x = λ) and R = x(λ − x²) (x = 0 and λ = x²) at the origin,
    leaving the branch x = 0 (tangent along λ)."""
    if kind == "transcritical":
        fam = _algebraic(lambda x, lam: x * (lam - x), lambda x, lam: np.array([[lam - 2 * x[0]]]),
                         lambda x, lam: x.copy())
    else:
        fam = _algebraic(lambda x, lam: x * (lam - x ** 2), lambda x, lam: np.array([[lam - 3 * x[0] ** 2]]),
                         lambda x, lam: x.copy())
    t2, info = branching_tangents(fam, np.zeros(2), np.array([0.0, 1.0]))
    e = np.array(expected) / np.linalg.norm(expected)
    assert abs(abs(t2 @ e) - 1.0) < 1e-9  # measured 0 (the FD of a quadratic is exact)


def test_bad_input(symmetric_branch):
    br = symmetric_branch
    with pytest.raises(ArgumentError, match="`point` must be a ResponseSpecialPoint of kind"):
        hbcore.switch_branch(br, br.folds[0])
    bp = br.points("branch_point")[0]
    with pytest.raises(ArgumentError, match="`perturbation` must be non-zero"):
        hbcore.switch_branch(br, bp, perturbation=0.0)
    with pytest.raises(ArgumentError, match="`n_harmonics` applies to period doubling only"):
        hbcore.switch_branch(br, bp, n_harmonics=5)
    with pytest.raises(ArgumentTypeError, match="`branch_points` must be True or False"):
        hbcore.continue_response(coupled_duffing(), (0.8, 1.5), branch_points="yes")
    # a fold dressed up as a branch point: [J, R_λ] has a one-dimensional null space there
    fold = br.folds[0]
    fake = type(fold)(kind="branch_point", index=fold.index, value=fold.value, omega=fold.omega,
                      coefficients=fold.coefficients, located=True)
    with pytest.raises(ArgumentError, match="not a branch point of the problem"):
        hbcore.switch_branch(br, fake)


def test_bordered_test_is_the_determinant_of_the_stacked_matrix():
    """BorderedTest fills one kept (n+1)² array in place (issue 22): the value is the one of the
    matrix np.vstack([np.column_stack([J, R_λ]), t]) stacks, bit for bit, at points of other
    sizes too, and rescaled by the first point's |det|."""
    from hbcore.analysis.branchpoint import BorderedTest

    rng = np.random.default_rng(3)

    class Family:
        def __init__(self):
            self.r = None

        def dlam(self, x, lam):
            return self.r

    fam = Family()
    test = BorderedTest(fam)
    ref = None
    for n in (5, 5, 8, 5):
        J, fam.r, t = rng.normal(size=(n, n)), rng.normal(size=n), rng.normal(size=n + 1)
        sign, logdet = np.linalg.slogdet(np.vstack([np.column_stack([J, fam.r]), t]))
        ref = logdet if ref is None else ref
        assert test(None, 0.0, t, J) == float(sign * np.exp(logdet - ref))
