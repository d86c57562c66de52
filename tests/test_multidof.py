"""Multi-DOF harmonic balance: closed forms, path equivalence, sparse/condensed exactness, references."""

import math
import os
import sys

import numpy as np
import pytest
import scipy.sparse

import hbcore
from hbcore import models

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
for extra in (os.path.join(ROOT, "plugins", "coulomb_pwm"), os.path.join(ROOT, "examples", "fe_substructure_plugin")):
    if extra not in sys.path:
        sys.path.insert(0, extra)

TIGHT = hbcore.Newton(ftol=1e-13)


def _fourier(coef, phi):
    n = (len(coef) - 1) // 2
    k = np.arange(1, n + 1)
    arg = np.multiply.outer(phi, k)
    return coef[0] + np.sin(arg) @ np.asarray(coef[1::2]) + np.cos(arg) @ np.asarray(coef[2::2])


class Clutch(hbcore.Element):
    """Exact Coulomb contact by velocity-level DLFT: ``λ = clip(B + εp·v, −F, F)``."""

    uses_balance_force = True

    def __init__(self, limit, direction, kappa=1, penalty=10.0):
        self.limit = np.asarray(limit, dtype=float)
        self.direction = np.asarray(direction, dtype=float)
        self.kappa = kappa
        self.penalty = penalty

    def evaluate(self, x, v, grid, balance=None):
        F = _fourier(self.limit, grid.load_phase(self.kappa))
        pred = balance + self.penalty * v
        inside = (np.abs(pred) < F).astype(float)
        return hbcore.ElementForces(np.clip(pred, -F, F), d_v=self.penalty * inside, d_balance=inside)

    def time_domain(self):
        return None


class SmoothBalanceLaw(hbcore.Element):
    """A smooth law that uses the balance force (for finite-difference checks)."""

    uses_balance_force = True

    def __init__(self, direction, F=0.3, penalty=2.0):
        self.direction = np.asarray(direction, dtype=float)
        self.F, self.penalty = F, penalty

    def evaluate(self, x, v, grid, balance=None):
        z = (balance + self.penalty * v + 0.3 * x) / self.F
        d = 1.0 - np.tanh(z) ** 2
        return hbcore.ElementForces(self.F * np.tanh(z), d_x=0.3 * d, d_v=self.penalty * d, d_balance=d)


def _fd_jacobian(problem, a, omega, h=1e-6):
    cols = []
    for j in range(a.size):
        e = np.zeros_like(a)
        e[j] = h
        cols.append((problem.residual(a + e, omega) - problem.residual(a - e, omega)) / (2 * h))
    return np.column_stack(cols)


# ------------------------------------------------------------------------------- (a) closed form
@pytest.mark.parametrize("sparse", [False, True])
def test_linear_ndof_matches_matrix_frf(sparse):
    rng = np.random.default_rng(3)
    n = 6
    A = rng.standard_normal((n, n))
    K = A @ A.T + n * np.eye(n)
    M = np.diag(rng.uniform(0.5, 2.0, n)) + 0.1 * np.ones((n, n))
    C = 0.05 * K + 0.02 * M
    F1s, F1c, F2c = rng.standard_normal((3, n))
    F1s[3:] = 0.0  # forcing on some DOFs only
    if sparse:
        M, C, K = (scipy.sparse.csr_matrix(x) for x in (M, C, K))
    sys_ = hbcore.System(M, C, K, forcing={"sin": {1: F1s}, "cos": {1: F1c, 2: F2c}, "const": F1c})
    basis = hbcore.FourierBasis(3)
    omega = 0.83
    sol = hbcore.solve(sys_, omega, basis, newton=TIGHT)
    Md, Cd, Kd = (x.toarray() if scipy.sparse.issparse(x) else x for x in (M, C, K))
    for k, (Fc, Fs) in {1: (F1c, F1s), 2: (F2c, 0 * F1s)}.items():
        X = np.linalg.solve(Kd - (k * omega) ** 2 * Md + 1j * k * omega * Cd, Fc - 1j * Fs)
        got = sol.coefficients[:, 2 * k] - 1j * sol.coefficients[:, 2 * k - 1]
        assert np.max(np.abs(got - X)) <= 1e-12 * np.max(np.abs(X))
    x0 = np.linalg.solve(Kd, F1c)
    assert np.max(np.abs(sol.coefficients[:, 0] - x0)) <= 1e-12 * np.max(np.abs(x0))
    assert np.max(np.abs(sol.coefficients[:, 5:])) < 1e-14  # harmonic 3 is not excited


def test_sparse_system_stays_sparse_and_problem_is_sparse():
    s = models.linear_chain(n_dof=80)  # 80·21 unknowns > SPARSE_THRESHOLD
    assert s.is_sparse and scipy.sparse.issparse(s.stiffness)
    p = hbcore.HBProblem(s, hbcore.FourierBasis(10))
    assert p.sparse
    assert scipy.sparse.issparse(p.jacobian(p.linear_solution(1.0), 1.0))
    assert isinstance(p.dense_jacobian(np.zeros(p.n_unknowns), 1.0), np.ndarray)


# ------------------------------------------------------------------------------- path equivalence
def _one_dof_law():
    return hbcore.Nonlinearity.product(u="1 + 0.2*x**2", v="tanh(v/eps)", q="0.4 + 0.2*cos(phi) + 0.1*sin(2*phi)",
                                       params={"eps": 0.05})


def test_one_dof_through_ndof_path_is_identical():
    basis = hbcore.FourierBasis(12)
    omega = 0.9
    one = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[_one_dof_law()])
    ref = hbcore.solve(one, omega, basis, newton=TIGHT)
    assert ref.success
    law = _one_dof_law()
    law.direction = np.array([1.0, 0.0])
    two = hbcore.System(np.diag([1.0, 2.0]), np.diag([0.1, 0.3]), np.diag([1.0, 5.0]),
                        forcing={"sin": {1: np.array([1.0, 0.0])}}, nonlinearities=[law])
    for sparse in (False, True):
        p = hbcore.HBProblem(two, basis, sparse=sparse)
        r = hbcore.newton(lambda a: p.residual(a, omega), p.linear_solution(omega),
                          jac=lambda a: p.jacobian(a, omega), options=TIGHT)
        A = p.unpack(r.x)
        np.testing.assert_allclose(A[0], ref.coefficients[0], rtol=0, atol=1e-13)
        assert np.max(np.abs(A[1])) < 1e-14
    cond = hbcore.solve_condensed(two, omega, basis, newton=TIGHT)
    np.testing.assert_allclose(cond.coefficients[0], ref.coefficients[0], rtol=0, atol=1e-13)


# ------------------------------------------------------------------------------- Jacobians
def test_sparse_jacobian_matches_fd_and_dense():
    n = 7
    chain = models.duffing_chain(n_dof=n, cubic_springs=[2, 5], k3=0.5, force=0.4, sparse=True)
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q=[0.2, 0.05, 0.1], params={"eps": 0.1},
                                       direction=np.eye(n)[6] - np.eye(n)[5])
    s = chain.replace(nonlinearities=chain.nonlinearities + (fric, SmoothBalanceLaw(np.eye(n)[0])))
    basis = hbcore.FourierBasis(4)
    omega = 0.77
    ps = hbcore.HBProblem(s, basis, sparse=True)
    pd = hbcore.HBProblem(s, basis, sparse=False)
    a = ps.linear_solution(omega) + 0.05 * np.random.default_rng(1).standard_normal(ps.n_unknowns)
    Js = ps.jacobian(a, omega)
    assert scipy.sparse.issparse(Js)
    Jd = pd.jacobian(a, omega)
    assert np.max(np.abs(Js.toarray() - Jd)) < 1e-13 * np.max(np.abs(Jd))
    Jfd = _fd_jacobian(ps, a, omega)
    assert np.max(np.abs(Js.toarray() - Jfd)) < 7e-10 * np.max(np.abs(Jd))  # measured 7.1e-11 relative
    h = 1e-6
    dfd = (ps.residual(a, omega + h) - ps.residual(a, omega - h)) / (2 * h)
    assert np.max(np.abs(ps.domega(a, omega) - dfd)) < 2e-10 * np.max(np.abs(dfd))  # measured 1.7e-11 relative


def test_condensed_jacobian_and_domega_match_fd():
    n = 6
    chain = models.duffing_chain(n_dof=n, cubic_springs=[1, 4], k3=0.5, force=0.4)
    s = chain.replace(nonlinearities=chain.nonlinearities + (SmoothBalanceLaw(np.eye(n)[5]),))
    cp = hbcore.CondensedProblem(s, hbcore.FourierBasis(4))
    assert (cp.n_dof, cp.n_full_dof) == (3, n)
    omega = 1.1
    y = cp.linear_solution(omega) + 0.05 * np.random.default_rng(2).standard_normal(cp.n_unknowns)
    J = cp.jacobian(y, omega)
    assert np.max(np.abs(J - _fd_jacobian(cp, y, omega))) < 8e-10 * np.max(np.abs(J))  # measured 8.2e-11 relative
    h = 1e-6
    dfd = (cp.residual(y, omega + h) - cp.residual(y, omega - h)) / (2 * h)
    assert np.max(np.abs(cp.domega(y, omega) - dfd)) < 4e-10 * np.max(np.abs(dfd))  # measured 4.2e-11 relative


# ------------------------------------------------------------------------------- condensation
@pytest.mark.parametrize("sparse", [False, True])
def test_condensed_equals_uncondensed_duffing_chain(sparse):
    s = models.duffing_chain(n_dof=12, cubic_springs=[0, 7], k3=0.5, force=0.2, damping=0.1, sparse=sparse)
    basis = hbcore.FourierBasis(7)
    for omega in (0.3, 1.0):
        full = hbcore.solve(s, omega, basis, newton=TIGHT)
        cond = hbcore.solve_condensed(s, omega, basis, newton=TIGHT)
        assert full.success and cond.success
        scale = np.max(np.abs(full.coefficients))
        assert np.max(np.abs(full.coefficients - cond.coefficients)) < 1e-12 * scale
        # the recovered solution satisfies the full residual
        p = hbcore.HBProblem(s, basis)
        assert np.max(np.abs(p.residual(cond.coefficients.ravel(), omega))) < 1e-12


def _driveline(penalty=10.0, F0=0.3, beta=0.5):
    return models.driveline_2dof(F0=F0, beta=beta, friction=lambda lim, w, k: Clutch(lim, w, k, penalty))


def test_condensed_equals_uncondensed_driveline_dlft():
    s = _driveline()
    basis = hbcore.FourierBasis(15, n_samples=256)
    full = hbcore.solve(s, 0.5, basis, newton=TIGHT)
    cond = hbcore.solve_condensed(s, 0.5, basis, newton=TIGHT)
    assert full.success and cond.success
    assert np.max(np.abs(full.coefficients - cond.coefficients)) < 2e-14  # measured 1.8e-15


def test_condensation_rejects_systems_without_elements():
    with pytest.raises(hbcore.DeclarationError, match="nothing to condense"):
        hbcore.CondensedProblem(models.linear_chain(n_dof=3), hbcore.FourierBasis(2))


def test_nonorthogonal_balance_elements_are_rejected():
    s = hbcore.System(np.eye(2), 0.1 * np.eye(2), np.eye(2), forcing={"sin": {1: [1.0, 0.0]}},
                      nonlinearities=[SmoothBalanceLaw([1.0, -1.0]), SmoothBalanceLaw([1.0, 0.0])])
    with pytest.raises(hbcore.DeclarationError, match="non-orthogonal"):
        hbcore.HBProblem(s, hbcore.FourierBasis(2))


# ------------------------------------------------------------------------------- references
def test_ndof_reference_without_friction_is_linear_closed_form():
    from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof

    s = models.driveline_2dof()
    omega = 0.7
    ref = solve_periodic_ndof(s, omega, [1.0, -1.0], lambda t: 0.0 * t, n_harmonics=3, n_plain=3)
    assert ref.success
    M, C, K = s.mass, s.damping, s.stiffness
    X = np.linalg.solve(K - omega**2 * M + 1j * omega * C, -1j * np.array([1.0, 0.0]))
    got = ref.coefficients[:, 2] - 1j * ref.coefficients[:, 1]
    assert np.max(np.abs(got - X)) < 6e-10  # measured 5.5e-11


def test_ndof_reference_reduces_to_one_dof_reference():
    from hbcore_coulomb_pwm import reference as R1
    from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof

    zeta, omega, F = 0.07, 0.5, 0.6
    one = R1.solve_periodic(omega, F, zeta=zeta, tp=1.0, r_mu=1.0, n_harmonics=5)
    s = hbcore.System(1.0, 2 * zeta, 1.0, forcing={"sin": {1: 1.0}})
    ref = solve_periodic_ndof(s, omega, [1.0], lambda t: F + 0.0 * t, n_harmonics=5)
    assert one.success and ref.success and ref.stick_fraction > 0.1
    assert ref.rms[0] == pytest.approx(one.theta_rms, rel=5e-12)  # measured 5e-13
    assert ref.stick_fraction == pytest.approx(one.stick_fraction, abs=5e-14)  # measured 4.3e-15
    np.testing.assert_allclose(ref.coefficients[0], one.harmonics, rtol=0, atol=8e-12)  # measured 7.9e-13


@pytest.mark.parametrize("omega, sticks, tol", [(0.5, True, 1e-3), (1.2, False, 4e-3)])
def test_driveline_hbm_agrees_with_exact_reference(omega, sticks, tol):
    from hbcore_coulomb_pwm.reference_ndof import solve_periodic_ndof

    F0, beta = 0.3, 0.5
    s = _driveline(F0=F0, beta=beta)
    ref = solve_periodic_ndof(s, omega, [1.0, -1.0], lambda t: F0 * (1 + beta * np.cos(omega * t)),
                              n_harmonics=120)
    assert ref.success
    assert (ref.stick_fraction > 0.05) == sticks
    errs, Hs = [], (10, 20, 40, 80)
    for H in Hs:
        basis = hbcore.FourierBasis(H, n_samples=8 * 2 ** int(np.ceil(np.log2(H))))
        sol = hbcore.solve(s, omega, basis)
        assert sol.success
        c = hbcore.resample_coefficients(ref.coefficients, ref.basis, basis)
        errs.append(np.max(np.abs(sol.coefficients - c)))
        if H == Hs[-1]:
            # the HB solution sticks where the reference does: fraction of AFT samples in the cone
            x, v, forces = sol.problem.element_samples(sol.coefficients.ravel(), omega)[0]
            assert np.mean(forces.d_balance) == pytest.approx(ref.stick_fraction, abs=0.02)
            assert np.max(np.abs(basis.rms(sol.coefficients) - ref.rms)) < tol
    # Coulomb reversals make the force discontinuous: algebraic (not exponential) convergence
    slope = np.polyfit(np.log(Hs), np.log(errs), 1)[0]
    assert slope < -0.6, errs
    assert errs[-1] < tol, errs


def test_simulate_ndof_matches_hbm_duffing_chain():
    s = models.duffing_chain(n_dof=3, k3=0.5, force=0.3, damping=0.05, sparse=False)
    basis = hbcore.FourierBasis(9)
    omega = 1.3
    sol = hbcore.solve(s, omega, basis, newton=TIGHT)
    sim = hbcore.simulate(s, omega)
    assert sol.success and sim.success
    np.testing.assert_allclose(basis.rms(sol.coefficients), sim.rms, rtol=4e-11)  # measured 3.9e-12


# ------------------------------------------------------------------------------- models / plugins
def test_model_contract_and_registry():
    assert {"linear_chain", "duffing_chain", "driveline_2dof"} <= set(hbcore.get_registry("models"))
    s = hbcore.load_model("duffing_chain", n_dof=4, cubic_springs=[3])
    assert s.n_dof == 4 and len(s.nonlinearities) == 1
    np.testing.assert_array_equal(s.nonlinearities[0].direction, [0, 0, -1, 1])
    with pytest.raises(hbcore.DeclarationError, match="unknown parameter"):
        models.duffing_chain(n_dofs=3)
    with pytest.raises(hbcore.DeclarationError, match="n_dof"):
        models.duffing_chain(n_dof=0)
    with pytest.raises(hbcore.DeclarationError, match="registered models"):
        hbcore.load_model("no_such_model")

    class Broken(hbcore.Model):
        name = "broken"
        parameters = {}

        def _build(self):
            return 42

    with pytest.raises(TypeError, match="must return an hbcore.System"):
        Broken().build()


def test_fe_substructure_plugin_loads_from_file_and_condenses_exactly():
    import hbcore_fe_substructure as fe

    pm = hbcore.make_plugin_manager(load_entrypoints=False, plugins=[fe])
    s = hbcore.load_model("fe_substructure", pm=pm)
    assert s.n_dof == fe.FESubstructure().info()["n_dof"] and s.is_sparse
    basis = hbcore.FourierBasis(5)
    omega = 0.8 * fe.FESubstructure().first_frequency()
    opts = hbcore.Newton(ftol=1e-11)  # K ~ 1e4 here: round-off of the residual is ~1e-12
    full = hbcore.solve(s, omega, basis, newton=opts)
    cond = hbcore.solve_condensed(s, omega, basis, newton=opts)
    assert full.success and cond.success
    assert np.max(np.abs(full.coefficients - cond.coefficients)) < 2e-11 * np.max(np.abs(full.coefficients))  # measured 2.1e-12
